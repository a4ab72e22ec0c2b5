"""Hyperparameter search of one stage with Optuna, in the conventions of rl-baselines3-zoo.

``hrl-highway tune STAGE`` (the optional extra ``tune``: ``pip install "hrl-highway[tune]"``) trains the stage
``--trials`` times with hyperparameters drawn from the search space of its learner, and writes the best
trial's hyperparameters as a profile fragment that ``hrl-highway train --profile`` loads:

- **sampler** (``--sampler``): ``tpe`` (default; Optuna's ``TPESampler``, multivariate, after
  ``--startup-trials`` random trials) or ``random``;
- **pruner** (``--pruner``): ``median`` (default; ``MedianPruner``: a trial stops when its latest model-selection
  evaluation is below the median of the earlier trials' at the same evaluation, after ``--startup-trials``
  trials and a third of the evaluations), ``halving`` (``SuccessiveHalvingPruner``) or ``none``. It is fed by
  the stage's own model selection (:class:`~hrl_highway.pipeline.BestModelSelection`): every evaluation's
  mean return is reported as the intermediate value of its index (1, 2, ...), as rl-zoo's
  ``TrialEvalCallback`` reports its evaluations (:class:`PruningSelection`). A pruned trial stops training
  at that evaluation and still ends like a stage (selected model, evaluation, ``done.json``);
- **objective**: the mean return of the stage's short evaluation of its selected model (``eval_episodes``
  episodes on the evaluation seeds ``10000 + seed``, apart from the selection's ``20000 + seed``), maximised;
- **budget**: each trial trains the stage's ``total_timesteps`` of the profile (``--timesteps`` for another),
  evaluated every ``select_freq`` steps of the profile (``--evaluations N``: ``N`` evenly spaced; a stage without
  model selection gets 4), on the profile's seed (``--seed``);
- **files**: the study is ``<run>/tune/<stage>/study.db`` (SQLite), so a second invocation resumes it: it runs
  trials until the study holds ``--trials`` finished ones, and a trial that was running when its process died
  resumes from its last checkpoint with the same hyperparameters. Trial ``n`` is the run folder
  ``<run>/tune/<stage>/trial_<n>/`` (its stage folder as ``train`` writes it, plus ``trial.json``, and links to
  the finished stages of ``<run>`` that it needs, which must exist: the lane changes' driving in lane, the
  master's four maneuvers). The best trial is written as ``<run>/tune/<stage>/best.yaml``::

      base: default
      stages:
        lane_keeping_left:
          hyperparams: {learning_rate: ..., n_steps: ..., lateral_kwargs: {...}, longitudinal_kwargs: {...}}

  and ``hrl-highway train lane_keeping_left --profile <run>/tune/lane_keeping_left/best.yaml --run-dir NEW``
  trains with them (the profile's budgets, not the trials').

**Search spaces** (:data:`SEARCH_SPACES`, one per learner; ranges around the paper's values, rl-zoo's
``sample_a2c_params`` and ``sample_ppo_params`` narrowed to this problem's): the maneuver A2C pair
(``maneuver_a2c``: every maneuver and ``flat``) samples the shared ``learning_rate`` (1e-5 .. 1e-3, log) and
``n_steps`` (5, 10, 20, 40) and per network (``lateral_kwargs``, ``longitudinal_kwargs``) ``gamma`` (1 - 0.05 ..
1 - 0.001, log in ``1 - gamma``) and ``ent_coef`` (1e-4 .. 0.1, log); the master's ``MaskablePPO``
(``maskable_ppo``) samples ``learning_rate``, ``n_steps`` (16 .. 128 per env), ``batch_size`` (64 .. 512, at most
one rollout), ``n_epochs``, ``gamma`` (0.99 .. 1: its tasks end), ``gae_lambda``, ``clip_range`` and
``ent_coef``; the master's semi-MDP A2C (``maskable_a2c``) ``learning_rate``, ``n_steps``, ``gamma`` and
``ent_coef``.

**Ray.** Trials are independent runs: with ray installed (the extra ``cluster``) they train as Ray tasks,
as many at once as there are CPUs (:class:`~hrl_highway.cluster.RunExecutor`; ``--serial`` for one after
another in this process), each reporting to the study's SQLite file, which on a cluster must be on a file
system shared with the nodes.

**Time per trial** on the 2-core development machine (others' trainings beside it): at the ``smoke`` profile's
budgets (measured with ``--trials 2 --serial``; ``trial.json`` has each trial's seconds) a trial of driving in
lane (320 steps, two selection evaluations) takes 1-2 s, of a lane change 1-2 s, of the master (40 decisions)
1-5 s, the first of a process the longest (it loads the networks); the whole command 8-12 s for two trials with
its start. On a local Ray the two trials ran at once in 4 s each, 27 s with Ray's start and the workers'
imports. At the ``default`` profile's budgets a trial is one training of the stage, as long as ``train`` takes
for it (the shipped stages' ``done.json``: driving in lane 1.2M steps 4-10 min, the master 200k decisions
12 min, flat 2M steps 5 min; a lane change took 15-17 min for 1.5M steps, so about 6-7 min for the profile's
600k), so 20 trials of driving in lane take 2-3
hours less what pruning saves, and on Ray two trials run at once (each slower: the machine has two cores).
``--timesteps`` shortens trials (rl-zoo's ``-n``).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import shlex
import sys
import time
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import yaml

from hrl_highway.cluster import RunExecutor, absolute, add_cluster_arguments, executor_from_args
from hrl_highway.config import STAGES, PipelineConfig, StageConfig, load_config
from hrl_highway.envs import registry
from hrl_highway.extras import require
from hrl_highway.pipeline import BestModelSelection, check_prerequisites, train_stage
from hrl_highway.run_folder import RunFolderLock, display_path, write_atomic, write_json

SAMPLERS = ("tpe", "random")
PRUNERS = ("median", "halving", "none")
DEFAULT_TRIALS = 20
#: Trials sampled at random before TPE models the results, and before the median pruner prunes
DEFAULT_STARTUP_TRIALS = 5
#: Model-selection evaluations of a trial of a stage that has none in its profile
DEFAULT_EVALUATIONS = 4
STUDY_FILE = "study.db"
BEST_FILE = "best.yaml"
TRIAL_FILE = "trial.json"
#: What a study records of its trials' settings; a resumed study must have the same
STUDY_KEYS = ("profile", "stage", "seed")


def tune_folder(run_dir: str | os.PathLike, stage: str) -> Path:
    """
    :param run_dir: the run folder
    :param stage: the tuned stage
    :return: ``<run_dir>/tune/<stage>``: the study, the trials, the best fragment
    """
    return Path(run_dir) / "tune" / stage


def trial_folder(folder: Path, number: int) -> Path:
    """
    :param folder: the stage's tune folder
    :param number: the trial's number (0, 1, ...)
    :return: the trial's run folder ``<folder>/trial_<number>``
    """
    return folder / f"trial_{number}"


# ---------------------------------------------------------------------- search spaces
def _gamma(trial, name: str, low: float = 0.001, high: float = 0.05) -> float:
    """A discount drawn as ``1 - gamma`` on a log scale (rl-zoo's ``one_minus_gamma``), rounded to 5 digits."""
    return round(1.0 - trial.suggest_float(f"one_minus_{name}", low, high, log=True), 5)


def sample_maneuver_a2c(trial, stage: StageConfig) -> dict[str, Any]:
    """The maneuver A2C pair's hyperparameters (:class:`~hrl_highway.agents.maneuver_a2c.ManeuverA2C`).

    :param trial: the Optuna trial
    :param stage: the stage (unused: every pair has the same space)
    :return: ``hyperparams`` of a profile's stage: the shared ``learning_rate`` and ``n_steps``, and each
        network's ``gamma`` and ``ent_coef`` in ``lateral_kwargs`` / ``longitudinal_kwargs``
    """
    hyperparams: dict[str, Any] = {
        "learning_rate": trial.suggest_float("learning_rate", 1e-5, 1e-3, log=True),
        "n_steps": trial.suggest_categorical("n_steps", [5, 10, 20, 40]),
    }
    for role in registry.ROLES:
        hyperparams[f"{role}_kwargs"] = {
            "gamma": _gamma(trial, f"{role}_gamma"),
            "ent_coef": trial.suggest_float(f"{role}_ent_coef", 1e-4, 0.1, log=True),
        }
    return hyperparams


def sample_maskable_ppo(trial, stage: StageConfig) -> dict[str, Any]:
    """The master's ``MaskablePPO`` hyperparameters (rl-zoo's PPO space, narrowed).

    :param trial: the Optuna trial
    :param stage: the stage: its ``n_envs`` bounds ``batch_size`` by one rollout (``n_steps x n_envs``)
    :return: ``hyperparams`` of the master's stage
    """
    n_steps = trial.suggest_categorical("n_steps", [16, 32, 64, 128])
    batch_size = trial.suggest_categorical("batch_size", [64, 128, 256, 512])
    return {
        "learning_rate": trial.suggest_float("learning_rate", 1e-5, 1e-3, log=True),
        "n_steps": n_steps,
        "batch_size": min(batch_size, n_steps * stage.n_envs),
        "n_epochs": trial.suggest_categorical("n_epochs", [5, 10, 20]),
        "gamma": trial.suggest_categorical("gamma", [0.99, 0.995, 0.999, 1.0]),
        "gae_lambda": trial.suggest_categorical("gae_lambda", [0.9, 0.95, 0.98, 1.0]),
        "clip_range": trial.suggest_categorical("clip_range", [0.1, 0.2, 0.3]),
        "ent_coef": trial.suggest_float("ent_coef", 1e-4, 0.1, log=True),
    }


def sample_maskable_a2c(trial, stage: StageConfig) -> dict[str, Any]:
    """The master's semi-MDP ``MaskableA2C`` hyperparameters.

    :param trial: the Optuna trial
    :param stage: the stage (unused)
    :return: ``hyperparams`` of the master's stage
    """
    return {
        "learning_rate": trial.suggest_float("learning_rate", 1e-5, 1e-3, log=True),
        "n_steps": trial.suggest_categorical("n_steps", [5, 10, 20, 40]),
        "gamma": trial.suggest_categorical("gamma", [0.99, 0.995, 0.999, 1.0]),
        "ent_coef": trial.suggest_float("ent_coef", 1e-4, 0.1, log=True),
    }


#: The search space of each learner of a profile (``StageConfig.learner``)
SEARCH_SPACES: dict[str, Callable[[Any, StageConfig], dict[str, Any]]] = {
    "maneuver_a2c": sample_maneuver_a2c,
    "maskable_ppo": sample_maskable_ppo,
    "maskable_a2c": sample_maskable_a2c,
}


def merge_hyperparams(base: dict[str, Any], sampled: dict[str, Any]) -> dict[str, Any]:
    """The profile's hyperparameters with the sampled ones over them (per-network mappings merged key by key,
    as a profile's ``base`` is merged).

    :param base: the stage's ``hyperparams`` in the profile
    :param sampled: what the search space drew
    """
    merged = dict(base)
    for key, value in sampled.items():
        if isinstance(value, dict) and isinstance(merged.get(key), dict):
            merged[key] = {**merged[key], **value}
        else:
            merged[key] = value
    return merged


# ---------------------------------------------------------------------- optuna objects
def _optuna():
    # optuna is imported here, not at the top: it is the optional extra "tune"
    optuna = require("optuna", "tune", "hrl-highway tune")
    optuna.logging.set_verbosity(optuna.logging.WARNING)  # the command prints one line per trial itself
    return optuna


def make_sampler(name: str, seed: int, startup_trials: int = DEFAULT_STARTUP_TRIALS):
    """
    :param name: a value of :data:`SAMPLERS`
    :param seed: the sampler's seed
    :param startup_trials: random trials before TPE models the results
    :return: the Optuna sampler (TPE multivariate, as rl-zoo's)
    """
    optuna = _optuna()
    if name == "tpe":
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)  # multivariate TPE
            return optuna.samplers.TPESampler(n_startup_trials=startup_trials, seed=seed, multivariate=True)
    if name == "random":
        return optuna.samplers.RandomSampler(seed=seed)
    raise ValueError(f"unknown sampler {name!r}; allowed: {list(SAMPLERS)}")


def make_pruner(name: str, evaluations: int, startup_trials: int = DEFAULT_STARTUP_TRIALS):
    """
    :param name: a value of :data:`PRUNERS`
    :param evaluations: model-selection evaluations of a trial
    :param startup_trials: trials that finish before the median pruner prunes
    :return: the Optuna pruner (the median one waits for a third of the evaluations, as rl-zoo's)
    """
    optuna = _optuna()
    if name == "median":
        return optuna.pruners.MedianPruner(n_startup_trials=startup_trials, n_warmup_steps=evaluations // 3)
    if name == "halving":
        return optuna.pruners.SuccessiveHalvingPruner(min_resource=1, reduction_factor=4, min_early_stopping_rate=0)
    if name == "none":
        return optuna.pruners.NopPruner()
    raise ValueError(f"unknown pruner {name!r}; allowed: {list(PRUNERS)}")


def study_storage(folder: Path):
    """The study's SQLite storage ``<folder>/study.db`` (waiting up to 60 s for a write lock: trials running at
    once on Ray report to the same file)."""
    optuna = _optuna()
    return optuna.storages.RDBStorage(f"sqlite:///{absolute(folder / STUDY_FILE)}",
                                      engine_kwargs={"connect_args": {"timeout": 60}})


# ---------------------------------------------------------------------- the pruner's feed
class PruningSelection:
    """What a trial adds to the stage's model selection (:class:`~hrl_highway.pipeline.BestModelSelection`, whose
    subclass :func:`reporting_to` makes with it): each evaluation's mean return is reported to the Optuna trial
    as the intermediate value of its index (1 for the first evaluation, ...), and the training stops when the
    trial's pruner says so (as rl-zoo's ``TrialEvalCallback``); the final model's evaluation is reported too.

    It is a mixin rather than a subclass defined here so that importing this module (the command line does, for
    its help) does not import the pipeline and torch.

    :param args: those of :class:`~hrl_highway.pipeline.BestModelSelection`
    """

    #: the ``optuna.Trial`` reported to (``None``: nothing is reported)
    trial: Any = None
    #: every selection made with the class (``train_stage`` makes one per stage)
    instances: list[PruningSelection] = []

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        #: the index of the evaluation at which the trial was pruned (``None``: not pruned)
        self.pruned_at: int | None = None
        self.instances.append(self)

    def fire(self) -> dict[str, Any]:
        entry = super().fire()
        if self.trial is not None and self.pruned_at is None:
            index = self.history.index(entry) + 1
            if math.isfinite(entry["mean_return"]):
                self.trial.report(float(entry["mean_return"]), index)
                if self.trial.should_prune():
                    self.pruned_at = index
        return entry

    def _on_step(self) -> bool:
        return self.pruned_at is None


def reporting_to(trial) -> type:
    """The model selection's class for :func:`hrl_highway.pipeline.train_stage`'s ``selection_class``: a
    :class:`~hrl_highway.pipeline.BestModelSelection` that is a :class:`PruningSelection` reporting to ``trial``.

    :param trial: the ``optuna.Trial``
    :return: the class (its ``instances`` record ``pruned_at``)
    """
    return type("TrialSelection", (PruningSelection, BestModelSelection), {"trial": trial, "instances": []})


# ---------------------------------------------------------------------- one trial
@dataclasses.dataclass(frozen=True)
class TrialSpec:
    """What a trial's process needs (a Ray task's argument: plain, picklable values).

    :param number: the trial's number in the study
    :param trial_id: its id in the storage
    :param folder: the stage's tune folder (absolute)
    :param run_dir: the run folder with the stages it needs (absolute)
    :param profile: the profile (name or path)
    :param stage: the tuned stage
    :param hyperparams: the stage's hyperparameters for this trial (the profile's merged with the sampled)
    :param timesteps: the trial's training budget
    :param select_freq: env steps between model-selection evaluations
    :param seed: the training seed
    :param pruner: a value of :data:`PRUNERS`
    :param evaluations: evaluations per trial (the pruner's warm-up)
    :param startup_trials: the pruner's startup trials
    :param command: the command line, recorded in the trial's stage folder
    :param progress: a progress bar
    """

    number: int
    trial_id: int
    folder: str
    run_dir: str
    profile: str
    stage: str
    hyperparams: dict[str, Any]
    timesteps: int
    select_freq: int
    seed: int
    pruner: str
    evaluations: int
    startup_trials: int
    command: str
    progress: bool = False


def trial_config(config: PipelineConfig, stage: str, hyperparams: dict[str, Any], timesteps: int,
                 select_freq: int, seed: int) -> tuple[StageConfig, PipelineConfig]:
    """The stage and profile a trial trains: the profile's, with the trial's hyperparameters, budget and seed.

    :return: the stage's settings and the whole profile holding them
    """
    stage_config = dataclasses.replace(config.stages[stage], hyperparams=hyperparams, total_timesteps=timesteps,
                                       select_freq=select_freq,
                                       checkpoint_freq=min(config.stages[stage].checkpoint_freq, timesteps))
    return stage_config, dataclasses.replace(config, seed=seed, stages={**config.stages, stage: stage_config})


def link_prerequisites(run_dir: Path, folder: Path, stage: StageConfig) -> None:
    """Link the finished stages that ``stage`` needs from the run folder into a trial's run folder (relative
    links, so that the tree can move).

    :raises hrl_highway.pipeline.StageError: a needed stage is not finished in ``run_dir``, naming the command
        that makes it
    """
    check_prerequisites(run_dir, stage)
    folder.mkdir(parents=True, exist_ok=True)
    for needed in stage.prerequisites:
        link = folder / needed
        if not link.is_symlink():
            link.symlink_to(os.path.relpath(run_dir / needed, folder), target_is_directory=True)


def run_trial(spec: TrialSpec) -> dict[str, Any]:
    """Train one trial in its own run folder, reporting its evaluations to the study; a Ray task on Ray.

    A trial whose stage is already finished in its folder is not trained again; one interrupted earlier resumes
    from its last checkpoint (``train_stage``).

    :param spec: the trial
    :return: ``number``, ``state`` (``"complete"``, ``"pruned"`` or ``"fail"``), ``value`` (the objective),
        ``pruned_at`` (the evaluation index), ``seconds``, ``error`` (for a failure) and the stage's ``done.json``
    """
    optuna = _optuna()
    started = time.time()
    folder = trial_folder(Path(spec.folder), spec.number)
    result: dict[str, Any] = {"number": spec.number, "hyperparams": spec.hyperparams, "pruned_at": None,
                              "value": None, "error": None}
    try:
        storage = study_storage(Path(spec.folder))
        study = optuna.load_study(study_name=spec.stage, storage=storage,
                                  pruner=make_pruner(spec.pruner, spec.evaluations, spec.startup_trials))
        trial = optuna.trial.Trial(study, spec.trial_id)
        stage, config = trial_config(load_config(spec.profile), spec.stage, spec.hyperparams, spec.timesteps,
                                     spec.select_freq, spec.seed)
        link_prerequisites(Path(spec.run_dir), folder, stage)
        selection = reporting_to(trial)
        record = train_stage(stage, config, folder, progress=spec.progress, command=spec.command,
                             selection_class=selection)
        pruned_at = next((s.pruned_at for s in selection.instances if s.pruned_at is not None), None)
        value = float(record["evaluation"].get("mean_return", math.nan))
        result.update(done=record, value=value, pruned_at=pruned_at,
                      state="pruned" if pruned_at is not None else "complete" if math.isfinite(value) else "fail")
        if result["state"] == "fail":
            result["error"] = f"the evaluation's mean return is {value}"
    except Exception as error:  # noqa: BLE001 - a failed trial is recorded and the study goes on (as rl-zoo's)
        result.update(state="fail", error=f"{type(error).__name__}: {error}")
    result["seconds"] = round(time.time() - started, 1)
    if folder.is_dir():
        write_json(folder / TRIAL_FILE, {k: v for k, v in result.items() if k != "done"})
    return result


# ---------------------------------------------------------------------- the study
@dataclasses.dataclass
class TuneResult:
    """What :func:`tune` did.

    :param folder: the stage's tune folder
    :param trials: the study's finished trials: ``number``, ``state``, ``value``, ``hyperparams``
    :param ran: the results of the trials this invocation trained (:func:`run_trial`)
    :param best: the best complete trial (``None`` if none completed)
    :param fragment: the best trial's profile fragment (``None`` if none completed)
    """

    folder: Path
    trials: list[dict[str, Any]]
    ran: list[dict[str, Any]]
    best: dict[str, Any] | None
    fragment: Path | None


def _settings(config: PipelineConfig, stage: StageConfig, seed: int) -> dict[str, Any]:
    """What a study records of its trials' settings (the profile's stage with the trials' budget), as JSON."""
    return json.loads(json.dumps({"profile": config.source, "stage": stage.__dict__, "seed": seed}))


def _finished(trial) -> dict[str, Any]:
    return {"number": trial.number, "state": trial.state.name.lower(), "value": trial.value,
            "hyperparams": trial.user_attrs.get("hyperparams"), "evaluations": len(trial.intermediate_values)}


def fragment_text(profile: str, stage: str, hyperparams: dict[str, Any], comment: str) -> str:
    """A profile fragment: ``base: <profile>`` and the stage's hyperparameters.

    :param profile: the base profile (a name of ``configs/``, or a path as given)
    :param stage: the stage
    :param hyperparams: its hyperparameters
    :param comment: the header comment (lines without ``#``)
    """
    header = "".join(f"# {line}\n" for line in comment.splitlines())
    return header + yaml.safe_dump({"base": profile, "stages": {stage: {"hyperparams": hyperparams}}},
                                   sort_keys=False, default_flow_style=False)


def tune(stage: str, profile: str = "default", run_dir: str | os.PathLike = "runs", trials: int = DEFAULT_TRIALS,
         sampler: str = "tpe", pruner: str = "median", timesteps: int | None = None, evaluations: int | None = None,
         seed: int | None = None, startup_trials: int = DEFAULT_STARTUP_TRIALS, executor: RunExecutor | None = None,
         progress: bool = False, command: str | None = None,
         log: Callable[[str], None] | None = print) -> TuneResult:
    """Run (or resume) the study of a stage until it holds ``trials`` finished trials; write the best fragment.

    :param stage: a stage of :data:`~hrl_highway.config.STAGES`
    :param profile: the profile whose stage is tuned (a name or a YAML path)
    :param run_dir: the run folder: the stages the tuned one needs, and ``tune/<stage>/``
    :param trials: finished trials the study should hold (complete, pruned or failed)
    :param sampler: a value of :data:`SAMPLERS`
    :param pruner: a value of :data:`PRUNERS`
    :param timesteps: each trial's budget (``None``: the profile's ``total_timesteps``)
    :param evaluations: model-selection evaluations per trial (``None``: the profile's ``select_freq``, or
        :data:`DEFAULT_EVALUATIONS` if it has none)
    :param seed: the trials' training seed (``None``: the profile's); the sampler's is it plus the number of trials
        the study holds
    :param startup_trials: random trials before TPE, and finished trials before the median pruner prunes
    :param executor: where the trials train, entered by the caller (``None``: serially, in this process)
    :param progress: progress bars (only serially)
    :param command: the command line to record
    :param log: where to write one line per trial (``None``: nowhere)
    :raises ValueError: for a bad option (naming it and what is allowed), or a study made with other settings
    :raises hrl_highway.pipeline.StageError: a stage the tuned one needs is not finished in ``run_dir``
    :raises hrl_highway.extras.MissingExtraError: without optuna (the ``tune`` extra)
    """
    if stage not in STAGES:
        raise ValueError(f"unknown stage {stage!r}; allowed: {list(STAGES)}")
    for name, value, allowed in (("sampler", sampler, SAMPLERS), ("pruner", pruner, PRUNERS)):
        if value not in allowed:
            raise ValueError(f"--{name}: got {value!r}, allowed: {', '.join(allowed)}")
    for name, value, minimum in (("trials", trials, 1), ("timesteps", timesteps, 1), ("evaluations", evaluations, 1),
                                 ("startup-trials", startup_trials, 0), ("seed", seed, 0)):
        if value is not None and (not isinstance(value, int) or value < minimum):
            raise ValueError(f"--{name}: got {value!r}, allowed: an integer of at least {minimum}")
    optuna = _optuna()
    say = log or (lambda text: None)
    config = load_config(profile)
    seed = config.seed if seed is None else seed
    budget = timesteps or config.stages[stage].total_timesteps
    own_freq = config.stages[stage].select_freq
    if evaluations is None:
        select_freq = own_freq or max(1, budget // DEFAULT_EVALUATIONS)
    else:
        select_freq = max(1, budget // evaluations)
    evaluations = max(1, budget // select_freq)
    learner = config.stages[stage].learner
    run_dir = Path(run_dir)
    folder = tune_folder(run_dir, stage)
    trial_stage, _ = trial_config(config, stage, config.stages[stage].hyperparams, budget, select_freq, seed)
    check_prerequisites(run_dir, trial_stage)
    executor = executor or RunExecutor(serial=True, log=None)
    command = command or shlex.join(sys.argv)
    settings = _settings(config, trial_stage, seed)
    ran: list[dict[str, Any]] = []
    with RunFolderLock(folder, command):  # one study writer; each trial locks its own run folder too
        study = optuna.create_study(study_name=stage, storage=study_storage(folder), direction="maximize",
                                    pruner=make_pruner(pruner, evaluations, startup_trials), load_if_exists=True)
        # seeded with the trials the study holds, so a resumed study does not draw the first trials' values again
        study.sampler = make_sampler(sampler, seed + len(study.get_trials(deepcopy=False)), startup_trials)
        recorded = study.user_attrs.get("settings")
        if recorded is None:
            study.set_user_attr("settings", settings)
        elif recorded != settings:
            changed = [key for key in STUDY_KEYS if recorded.get(key) != settings.get(key)]
            changed += sorted(k for k in settings["stage"] if recorded["stage"].get(k) != settings["stage"][k])
            raise ValueError(f"the study {folder / STUDY_FILE} was made with other settings ({', '.join(changed)} "
                             "differ): use another --run-dir, or delete that folder to start a new study")
        states = optuna.trial.TrialState
        done_states = (states.COMPLETE, states.PRUNED, states.FAIL)
        resumed = []
        for trial in study.get_trials(deepcopy=False, states=(states.RUNNING, states.WAITING)):
            if "hyperparams" in trial.user_attrs:  # its process died: the trial resumes
                resumed.append(trial)
            else:  # its process died before it was given its hyperparameters
                study.tell(trial.number, state=states.FAIL, skip_if_finished=True)
        finished = len(study.get_trials(deepcopy=False, states=done_states))
        new = max(0, trials - finished - len(resumed))
        say(f"tune {stage} ({learner}, profile {config.profile}): study {display_path(folder / STUDY_FILE)}, "
            f"{finished} finished, {len(resumed)} to resume, {new} new trial(s) of {budget:,} steps with "
            f"{evaluations} evaluation(s); sampler {sampler}, pruner {pruner}; {executor.describe()}")

        def spec_of(trial_number: int, trial_id: int, hyperparams: dict[str, Any]) -> TrialSpec:
            return TrialSpec(trial_number, trial_id, absolute(folder), absolute(run_dir), profile, stage, hyperparams,
                             budget, select_freq, seed, pruner, evaluations, startup_trials, command,
                             progress and executor.mode == "serial")

        queue = [spec_of(t.number, t._trial_id, t.user_attrs["hyperparams"]) for t in resumed]  # noqa: SLF001
        asked = 0
        in_flight: dict[int, TrialSpec] = {}
        while queue or asked < new or in_flight:
            while len(in_flight) < executor.slots and (queue or asked < new):
                if queue:
                    spec = queue.pop(0)
                else:
                    trial = study.ask()
                    hyperparams = merge_hyperparams(config.stages[stage].hyperparams,
                                                    SEARCH_SPACES[learner](trial, trial_stage))
                    trial.set_user_attr("hyperparams", hyperparams)
                    # optuna.Trial keeps its storage id private; a trial's process reports under it
                    spec = spec_of(trial.number, trial._trial_id, hyperparams)  # noqa: SLF001
                    asked += 1
                in_flight[executor.submit(run_trial, spec)] = spec
            ticket, result = executor.next_done()
            spec = in_flight.pop(ticket)
            state = {"complete": states.COMPLETE, "pruned": states.PRUNED, "fail": states.FAIL}[result["state"]]
            study.tell(spec.number, result["value"] if state == states.COMPLETE else None, state=state,
                       skip_if_finished=True)
            ran.append(result)
            outcome = {"complete": f"mean return {result['value']:.2f}",
                       "pruned": f"pruned at evaluation {result['pruned_at']} (mean return {result['value']:.2f})"
                       if result["value"] is not None else "pruned",
                       "fail": f"failed: {result['error']}"}[result["state"]]
            say(f"trial {spec.number}: {outcome} in {result['seconds']:.0f} s; {json.dumps(spec.hyperparams)}")
        study_trials = [_finished(t) for t in study.get_trials(deepcopy=False, states=done_states)]
        complete = [t for t in study_trials if t["state"] == "complete"]
        best = max(complete, key=lambda t: t["value"]) if complete else None
        fragment = None
        if best is not None:
            fragment = folder / BEST_FILE
            base = profile if Path(profile).suffix not in (".yaml", ".yml") else display_path(profile)
            comment = (f"hrl-highway tune {stage}: trial {best['number']} of {len(study_trials)} finished "
                       f"({len(complete)} complete), the best mean return {best['value']:.2f}\n"
                       f"trials of {budget} steps, seed {seed}; train with: hrl-highway train {stage} --profile "
                       f"{display_path(fragment)}")
            write_atomic(fragment, fragment_text(base, stage, best["hyperparams"], comment))
    return TuneResult(folder, study_trials, ran, best, fragment)


# ---------------------------------------------------------------------- command line
def _tune_command(args: argparse.Namespace) -> int:
    with executor_from_args(args) as executor:
        result = tune(args.stage, profile=args.profile, run_dir=args.run_dir, trials=args.trials, sampler=args.sampler,
                      pruner=args.pruner, timesteps=args.timesteps, evaluations=args.evaluations, seed=args.seed,
                      startup_trials=args.startup_trials, executor=executor, progress=not args.no_progress,
                      command=args.command_line)
    counts = {state: sum(t["state"] == state for t in result.trials) for state in ("complete", "pruned", "fail")}
    print(f"study {result.folder / STUDY_FILE}: {len(result.trials)} trials ({counts['complete']} complete, "
          f"{counts['pruned']} pruned, {counts['fail']} failed)")
    if result.best is None:
        print("no trial completed: no profile fragment written")
        return 1
    print(f"best: trial {result.best['number']}, mean return {result.best['value']:.2f}")
    print(result.fragment)
    print(f"train with: hrl-highway train {args.stage} --profile {result.fragment} --run-dir NEW_RUN_DIR")
    return 0


def add_tune_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Register the ``tune`` sub-command on the CLI's sub-parsers.

    :param subparsers: what ``parser.add_subparsers()`` returned
    :return: the sub-command's parser
    """
    parser = subparsers.add_parser(
        "tune", help="hyperparameter search of one stage with Optuna (the extra 'tune')",
        description="Train a stage --trials times with hyperparameters drawn by Optuna (TPE by default) from its "
                    "learner's search space, pruning trials whose model-selection evaluations fall below the "
                    "median (default), and write the best as a profile fragment <run-dir>/tune/<stage>/best.yaml "
                    "for train --profile. The study is <run-dir>/tune/<stage>/study.db: running the command again "
                    "resumes it. Each trial trains the profile's budget of the stage (1-5 s at the smoke "
                    "profile's; as long as `train` of the stage at the default profile's: 4-12 min).")
    parser.add_argument("stage", choices=list(STAGES))
    parser.add_argument("--profile", default="default", help="profile whose stage is tuned (name or YAML path)")
    parser.add_argument("--run-dir", type=Path, default=Path("runs"),
                        help="run folder with the stages the tuned one needs; the study goes to <run-dir>/tune/<stage>")
    parser.add_argument("--trials", type=int, default=DEFAULT_TRIALS,
                        help=f"finished trials the study should hold (default {DEFAULT_TRIALS}; more than it holds: "
                             "the missing ones are run)")
    parser.add_argument("--sampler", choices=SAMPLERS, default="tpe", help="Optuna sampler (default tpe)")
    parser.add_argument("--pruner", choices=PRUNERS, default="median", help="Optuna pruner (default median)")
    parser.add_argument("--startup-trials", type=int, default=DEFAULT_STARTUP_TRIALS,
                        help=f"random trials before TPE and before the median pruner prunes (default "
                             f"{DEFAULT_STARTUP_TRIALS})")
    parser.add_argument("--timesteps", type=int, default=None,
                        help="each trial's training budget (default: the profile's total_timesteps of the stage)")
    parser.add_argument("--evaluations", type=int, default=None,
                        help="model-selection evaluations per trial, fed to the pruner (default: the profile's "
                             f"select_freq, or {DEFAULT_EVALUATIONS} for a stage without)")
    parser.add_argument("--seed", type=int, default=None, help="training and sampler seed (default: the profile's)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bars")
    add_cluster_arguments(parser)
    parser.set_defaults(func=_tune_command)
    return parser
