"""The training pipeline: every stage of the paper, resumable, one folder per stage.

``train_all`` trains, in order, driving in lane (left and right lane networks), the right and
the left lane change (handing over to the trained driving-in-lane networks), the master over the
frozen maneuvers, and the flat baseline; each stage then gets a short evaluation. A stage writes
``<run_dir>/<stage>/``:

- ``config.yaml`` (the stage's resolved settings, the profile, the seed and the ``--set`` overrides),
  ``command.txt``, ``git_revision.txt``;
- ``tensorboard/`` (the learners' losses, entropies, returns, the env's episode statistics, the selection's
  evaluations and the stage's settings; the keys are listed in :mod:`hrl_highway.stage_logs`);
- ``checkpoints/step_<n>/`` at the first rollout start past every multiple of ``checkpoint_freq`` env
  steps, and at the end: the model with exactly ``n`` steps learned from, ``checkpoint.json`` (the step,
  the weights' digest, the model selection's state) and the selection's ``best/`` (each written under
  a temporary name and renamed when complete);
- with model selection (``select_freq``), ``selection.json`` (every evaluation: step, weights' digest,
  statistics, named as in TensorBoard: :func:`~hrl_highway.stage_logs.canonical_statistics`) and ``best/``;
- the final models — ``lateral.zip`` and ``longitudinal.zip`` (plain SB3 ``A2C``) with ``.npz``
  exports for torch-free inference, ``policy.zip`` (SB3 ``PPO``, one network deciding both increments) with
  ``policy.npz``, or ``master.zip`` — and ``evaluation.json``;
- ``done.json``, written last: a stage with it is finished and skipped unless forced.

A stage interrupted (Ctrl-C, ``kill -9``) resumes from its last complete checkpoint, with the model
selection as it was at that checkpoint; Ctrl-C during a rollout also writes one on the way out. A forced
stage moves the previous folder aside, never deletes it. One process at a time writes a run folder
(:class:`~hrl_highway.run_folder.RunFolderLock`).

``learn_stage`` trains one stage the same way on an env config its caller gives, without prerequisites, model
selection or final evaluation: the runs of the training curves (:mod:`hrl_highway.curves`) train through it.

The envs take their frozen networks as policies, not as files (a lane change's ``handover_policy``, the options
env's ``maneuver_policies``): :func:`stage_env_config` loads the run folder's through the policy store before the
envs are built, and the records (``config.yaml``, ``command.txt``) keep the profile's settings, no policies.
"""

from __future__ import annotations

import argparse
import hashlib
import math
import os
import shlex
import shutil
import sys
import time
from pathlib import Path
from typing import Any

import yaml
from stable_baselines3.common.callbacks import (
    BaseCallback,
    CallbackList,
    EveryNTimesteps,
    ProgressBarCallback,
)
from tqdm.auto import tqdm

from hrl_highway.agents import ManeuverA2C, NumpyPolicy
from hrl_highway.agents.maneuver_a2c import paper_policy_kwargs
from hrl_highway.agents.policy_store import ManeuverNetworks, load_handover_policy, load_maneuver_policies
from hrl_highway.agents.saturated_inputs import SaturatedInputs
from hrl_highway.agents.schedules import LinearToZero
from hrl_highway.agents.vec_env import make_maneuver_vec_env
from hrl_highway.config import (
    SELECTION_BOUNDS,
    STAGES,
    PipelineConfig,
    StageConfig,
    learner_class,
    learner_defaults,
    linear_schedule_start,
    load_config,
)
from hrl_highway.envs import registry
from hrl_highway.envs.indicators import gap_input_positions
from hrl_highway.episodes import masked_model_actor, policy_actor, run_episodes, summarize
from hrl_highway.evaluation import terminal_width
from hrl_highway.run_folder import (
    DONE,
    RunFolderLock,
    check_run_dir,
    checkpoint_record,
    checkpoints,
    copy_folder,
    crash_point,
    git_revision,
    is_done,
    load_stage_policy,
    model_file,
    read_json,
    replace_folder,
    save_model,
    temporary_name,
    write_atomic,
    write_json,
)
from hrl_highway.stage_logs import (
    TASK_STAGES,
    StageHyperparameters,
    TaskStatisticsCallback,
    canonical_statistics,
    stage_hparams,
    stage_metrics,
)
from hrl_highway.stage_processes import run_when_ready
from hrl_highway.tables import layout_table

ROLES = registry.ROLES


class StageError(RuntimeError):
    """A stage cannot run (a prerequisite is missing, a folder is unusable)."""


# ---------------------------------------------------------------------- files
def check_prerequisites(run_dir: Path, stage: StageConfig) -> None:
    """Fail at once, naming the missing stage and the command that makes it."""
    for needed in stage.prerequisites:
        if not is_done(run_dir, needed):
            raise StageError(
                f"stage {stage.name!r} needs the finished stage {needed!r} ({run_dir / needed / DONE} is missing); "
                f"make it with: hrl-highway train {needed} --run-dir {run_dir}"
            )


def weights_digest(*models: Any) -> str:
    """A short digest of network weights, which labels every checkpoint and selection entry.

    :param models: a stage's model (the :class:`ManeuverA2C` pair counts as its two learners, in the order
        of :data:`ROLES`), or SB3 models whose policies are digested in the order given; so
        ``weights_digest(pair) == weights_digest(A2C.load(lateral), A2C.load(longitudinal))``
    :return: 16 hex digits of the SHA-256 of every policy tensor's name and bytes
    """
    digest = hashlib.sha256()
    for model in models:
        learners = getattr(model, "learners", None)
        policies = [learners[role].policy for role in ROLES] if learners is not None else [model.policy]
        for policy in policies:
            for name, tensor in policy.state_dict().items():
                digest.update(name.encode())
                digest.update(tensor.detach().cpu().numpy().tobytes())
    return digest.hexdigest()[:16]


# ---------------------------------------------------------------------- callbacks
class StageProgress(ProgressBarCallback):
    """SB3's progress bar with the stage's name, counting from the step a resumed stage starts at, with steps/s
    and time left (a plain tqdm bar on stderr: ``tqdm.rich``'s does not show in a log file)."""

    def __init__(self, name: str, total: int, start: int = 0) -> None:
        super().__init__()
        self.name, self.total, self.start = name, total, start

    def _on_training_start(self) -> None:  # changed: the stage's total and start, not learn()'s
        self.pbar = tqdm(total=self.total, initial=self.start, desc=self.name, unit="step", unit_scale=True,
                         dynamic_ncols=True, file=sys.stderr)

    def _on_step(self) -> bool:  # changed: to the model's step count (a resumed stage starts past 0)
        self.pbar.update(self.model.num_timesteps - self.pbar.n)
        return True

    def _on_training_end(self) -> None:
        self.pbar.update(self.model.num_timesteps - self.pbar.n)
        super()._on_training_end()


class PeriodicCallback(EveryNTimesteps):
    """SB3's ``EveryNTimesteps`` that calls :meth:`fire` once per multiple of ``n_steps`` env steps, at the start
    of the first rollout that begins at or past it (SB3's fires inside a rollout, ``n_steps`` after its last call).

    At a rollout's start the weights are the ones learned from every step counted so far, so
    ``num_timesteps`` labels them exactly (inside a rollout, SB3 has counted steps that no update has used
    yet). The multiples are absolute step counts, so a run resumed from a checkpoint keeps the cadence of
    the run it continues.

    :param every: env steps between two calls
    """

    def __init__(self, every: int) -> None:
        super().__init__(n_steps=every, callback=None)

    @property
    def every(self) -> int:
        return self.n_steps

    def _on_training_start(self) -> None:
        self.last_time_trigger = self.model.num_timesteps  # what happened at the resume point is in its checkpoint

    def _on_rollout_start(self) -> None:
        if self.model.num_timesteps // self.n_steps > self.last_time_trigger // self.n_steps:
            self.last_time_trigger = self.model.num_timesteps
            self._on_event()

    def _on_step(self) -> bool:
        return True  # never inside a rollout

    def _on_event(self) -> bool:
        self.fire()
        return True

    def fire(self) -> Any:
        raise NotImplementedError


class BestModelSelection(PeriodicCallback):
    """Model selection: every ``every`` env steps, drive ``episodes`` deterministic episodes of the stage's env
    on fixed seeds and keep the model with the highest mean return in ``folder/best`` (as SB3's
    ``EvalCallback`` keeps ``best_model.zip``); ``folder/selection.json`` records every evaluation with the
    step and the :func:`weights_digest` of the weights it evaluated. A stage with ``select_max_offset`` keeps
    the highest mean return among the clean evaluations (no collision, no departure) that drove within that mean
    offset from the lane centre (:meth:`better`), with ``select_min_speed`` at least that mean speed, and with
    ``select_max_over_limit`` at most that share of steps over the lane's speed limit, with ``select_max_speed_up``
    never faster than that over the limit and the episode's start speed: the return alone hardly
    sees the offset, a network that stops keeps to the centre, and one that speeds now and then still earns most; while none does, the best
    clean one, and while none is clean, the best return (docs/decisions.md#d24).

    A2C with a constant learning rate does not converge to a fixed policy: the deterministic policy of a
    maneuver can be clean at one million steps and depart from its lane a few hundred thousand steps
    later (measured on driving in lane, docs/decisions.md#d2). The selection seeds (``20000 + seed``
    onwards) differ from the training envs' and from the final evaluation's (``10000 + seed``), so the
    final evaluation of the selected model is not the one that selected it.

    Every checkpoint carries the selection's state as it was when the checkpoint was written (its history,
    its best entry and a copy of ``best/``); :meth:`restore` takes the selection back to it, so a resumed
    run keeps nothing of the branch that the kill threw away.

    Every statistic of an evaluation is logged as ``eval/<statistic>`` (``eval/mean_return``, ``eval/crash_rate``,
    ...; as SB3's ``EvalCallback``) and dumped at once, at the step whose weights were evaluated.

    Why not a subclass of SB3's ``EvalCallback``, which also evaluates periodically and keeps the best model:
    a subclass would replace its ``__init__``, ``_init_callback`` and ``_on_step`` whole and keep nothing of it.
    ``EvalCallback.__init__`` takes one ``eval_env`` for the whole run, and ``_on_step`` runs ``evaluate_policy``
    on it, so each evaluation continues that env's episodes and random stream; here each evaluation builds the
    stage's evaluation env anew from the run folder (:func:`stage_env_config`: a lane change's hand-over networks,
    the master's maneuvers) and drives the same seeded episodes (:func:`~hrl_highway.episodes.run_episodes`).
    ``_on_step`` fires every ``eval_freq`` calls, inside a rollout, on steps not learned from yet; this fires at a
    rollout's start on absolute multiples of ``every`` (:class:`PeriodicCallback`), so the step labels the weights
    and a resumed run keeps the cadence. ``evaluate_policy`` acts through ``model.predict`` (torch, no action
    masks); this drives the numpy exports that ``eval`` and ``video`` drive (a :class:`ManeuverA2C` pair, the
    master masked). ``EvalCallback`` keeps ``best_mean_reward`` and ``evaluations_*`` in memory and
    ``evaluations.npz`` and saves ``best_model.zip`` in place, with no way back; this keeps the history with the
    weights' digests in ``selection.json``, replaces ``best/`` (a pair is two models) whole, hands its state to
    each checkpoint, which :meth:`restore` takes it back to, and does not evaluate a step again that it has
    evaluated with the same weights.

    :param stage: the stage's settings
    :param run_dir: the run folder (earlier stages' networks for the stage's env)
    :param folder: where the best model and ``selection.json`` go
    :param every: env steps between evaluations
    :param episodes: episodes per evaluation
    :param seed: the profile's seed
    """

    def __init__(self, stage: StageConfig, run_dir: Path, folder: Path, every: int, episodes: int, seed: int) -> None:
        super().__init__(every)
        self.stage, self.run_dir, self.folder = stage, run_dir, folder
        self.episodes, self.seed = episodes, seed
        self.history: list[dict[str, Any]] = []
        self.best: dict[str, Any] | None = None

    @property
    def best_folder(self) -> Path:
        return self.folder / "best"

    def state(self) -> dict[str, Any]:
        return {"history": self.history, "best": self.best}

    def restore(self, checkpoint: Path | None) -> None:
        """Take the selection back to its state at ``checkpoint`` (empty for a run started from scratch).

        Evaluations made after the checkpoint belong to a discarded branch and are dropped, and ``best/``
        is rebuilt from the checkpoint's copy; a ``best/`` or ``selection.json`` left broken by a kill is
        never read. A checkpoint written before checkpoints carried the selection restarts the selection.
        """
        state = checkpoint_record(checkpoint).get("selection") if checkpoint is not None else None
        if state and state["best"] is not None and not (checkpoint / "best").is_dir():
            state = None
        # entries of checkpoints written before the renaming of statistics get the names of today's
        self.history = [canonical_statistics(entry) for entry in state["history"]] if state else []
        self.best = canonical_statistics(state["best"]) if state and state["best"] is not None else None
        if self.best is not None:
            copy_folder(checkpoint / "best", self.best_folder)
        else:
            shutil.rmtree(self.best_folder, ignore_errors=True)
        write_json(self.folder / "selection.json", self.state())

    def fire(self) -> dict[str, Any]:
        """Evaluate the current model; keep it if it is the best so far. Returns the evaluation's record."""
        step, weights = int(self.model.num_timesteps), weights_digest(self.model)
        for entry in self.history:
            if entry["step"] == step:
                if entry["weights"] != weights:  # restore() drops every entry of a discarded branch
                    raise StageError(f"{self.folder / 'selection.json'}: step {step} was evaluated with other weights")
                return entry
        if isinstance(self.model, ManeuverA2C):
            actor = policy_actor(ManeuverNetworks(*(NumpyPolicy.from_model(self.model.learners[r]) for r in ROLES)))
        elif self.stage.entry.option_policy:
            actor = masked_model_actor(NumpyPolicy.from_model(self.model))
        else:  # one network deciding both increments
            actor = policy_actor(NumpyPolicy.from_model(self.model))
        config = stage_env_config(self.stage, self.run_dir, evaluation=True)
        records = run_episodes(self.stage.env_id, config, actor, self.episodes, seed=20_000 + self.seed)
        entry = {"step": step, "weights": weights, **canonical_statistics(summarize(records))}
        self.history.append(entry)
        if self.better(entry):
            tmp = temporary_name(self.best_folder)
            shutil.rmtree(tmp, ignore_errors=True)
            save_model(self.model, tmp)
            replace_folder(tmp, self.best_folder, crash_label=f"best_{step}")
            self.best = entry
        write_json(self.folder / "selection.json", self.state())
        crash_point("evaluation", step)
        self.log(entry)
        return entry

    def admissible(self, entry: dict[str, Any]) -> bool:
        """Whether an evaluation meets the stage's ``select_max_offset``, ``select_min_speed``,
        ``select_max_over_limit`` and ``select_max_speed_up`` (always, without them)."""
        stage = self.stage
        checks = ((stage.select_max_offset, lambda bound: entry.get("mean_abs_offset_m", math.inf) <= bound),
                  (stage.select_min_speed, lambda bound: entry.get("mean_speed_kmh", 0.0) >= bound),
                  (stage.select_max_over_limit, lambda bound: entry.get("over_speed_limit_share", 1.0) <= bound),
                  (stage.select_max_speed_up, lambda bound: entry.get("max_speed_up_over_limit_kmh", math.inf) <= bound))
        return all(bound is None or meets(bound) for bound, meets in checks)

    def rank(self, entry: dict[str, Any]) -> int:
        """An evaluation's tier: with any of the bounds of :meth:`admissible`, 2 for one whose episodes were all
        clean (no collision, no lane departure) and that meets them, 1 for a clean one that does not, 0 for one
        that crashed or departed; a bound must not make a network that crashes beat one that does not
        (docs/decisions.md#d24). Without a bound every evaluation is in tier 0: the return alone decides."""
        if all(getattr(self.stage, bound) is None for bound in SELECTION_BOUNDS):
            return 0
        clean = entry.get("crash_rate", 1.0) == 0.0 and entry.get("lane_departure_rate", 1.0) == 0.0
        return (1 + self.admissible(entry)) if clean else 0

    def within_bounds(self) -> bool:
        """Whether the best evaluation so far is clean and meets the stage's bounds (:meth:`rank` 2): what training
        past ``total_timesteps`` waits for (``StageConfig.max_timesteps``)."""
        return self.best is not None and self.rank(self.best) == 2

    def better(self, entry: dict[str, Any]) -> bool:
        """Whether an evaluation beats the best so far: a higher tier (:meth:`rank`) wins, then the higher mean
        return, the later on a tie: the same evidence for a model trained longer (`docs/decisions.md#d12`)."""
        if self.best is None:
            return True
        if self.rank(entry) != self.rank(self.best):
            return self.rank(entry) > self.rank(self.best)
        return entry["mean_return"] >= self.best["mean_return"]

    def log(self, entry: dict[str, Any]) -> None:
        """Log an evaluation's statistics under ``eval/`` and dump them at its step (nothing for a model that has
        not been set up for learning: it has no logger)."""
        logger = getattr(self.model, "_logger", None)
        if logger is None:
            return
        for name, value in entry.items():
            if name not in ("step", "weights", "episodes"):
                logger.record(f"eval/{name}", value)
        logger.dump(entry["step"])


class AtomicCheckpoint(PeriodicCallback):
    """Save the model every ``every`` env steps into ``folder/step_<n>`` (see :func:`save_checkpoint`).

    :param folder: the stage's checkpoint folder
    :param every: env steps between checkpoints
    :param selection: the stage's model selection, whose state each checkpoint carries
    :param keep: checkpoints kept (older ones are removed)
    """

    def __init__(self, folder: Path, every: int, selection: BestModelSelection | None = None, keep: int = 2) -> None:
        super().__init__(every)
        self.folder, self.selection, self.keep = folder, selection, keep
        self.collecting = False
        self._rollout_start = 0

    def _on_rollout_start(self) -> None:
        self._rollout_start = self.model.num_timesteps
        self.collecting = True
        super()._on_rollout_start()

    def _on_rollout_end(self) -> None:
        self.collecting = False

    def fire(self) -> Path:
        return save_checkpoint(self.model, self.folder, self.selection, self.keep)

    def save_interrupted(self) -> Path | None:
        """After Ctrl-C: a checkpoint of the weights as they were at the interrupted rollout's start (its steps,
        not yet learned from, are not counted), or nothing when the interrupt came during an update."""
        if not self.collecting:
            return None
        self.model.num_timesteps = self._rollout_start
        for learner in getattr(self.model, "learners", {}).values():
            learner.num_timesteps = self._rollout_start
        return self.fire()


def save_checkpoint(model, folder: Path, selection: BestModelSelection | None = None, keep: int = 2) -> Path:
    """Save ``model`` into ``folder/step_<num_timesteps>``, complete before it is renamed in.

    The checkpoint holds the model, ``checkpoint.json`` (the step, the :func:`weights_digest` and the
    selection's state) and a copy of the selection's ``best/``. A checkpoint of the same step and weights
    is kept as it is.
    """
    folder.mkdir(parents=True, exist_ok=True)
    step, weights = int(model.num_timesteps), weights_digest(model)
    final = folder / f"step_{step}"
    if final.is_dir() and checkpoint_record(final).get("weights") == weights:
        return final
    tmp = temporary_name(final)
    shutil.rmtree(tmp, ignore_errors=True)
    save_model(model, tmp)
    if selection is not None and selection.best is not None:
        shutil.copytree(selection.best_folder, tmp / "best")
    write_json(tmp / "checkpoint.json",
               {"step": step, "weights": weights, "selection": selection.state() if selection else None})
    replace_folder(tmp, final)
    for old in checkpoints(folder)[:-keep]:
        shutil.rmtree(old, ignore_errors=True)
    crash_point("checkpoint", step)
    return final


def stage_env_config(stage: StageConfig, run_dir: Path, evaluation: bool = False) -> dict[str, Any]:
    """The env config of a stage, with the policies its env needs from earlier stages: the run folder's networks
    (a lane change's hand-over, the master's maneuvers), loaded by the policy store.

    :param evaluation: the config the stage is evaluated with: ``env_config`` updated by ``eval_env_config``
    """
    config = {**stage.env_config, **stage.eval_env_config} if evaluation else dict(stage.env_config)
    if stage.entry.changes_lane:
        config["handover_policy"] = load_handover_policy(stage.name, run_dir)
    if stage.entry.option_policy:
        config["maneuver_policies"] = load_maneuver_policies(run_dir)
        config.setdefault("gamma", stage.hyperparams.get("gamma", 0.99))
    return config


def learner_kwargs(stage: StageConfig) -> dict[str, Any]:
    """The constructor arguments the pipeline gives a new learner of the stage besides env, seed and logging: the
    profile's ``hyperparams``, and the paper's network (:func:`~hrl_highway.agents.maneuver_a2c.paper_policy_kwargs`)
    where the profile does not name ``policy_kwargs`` (``ManeuverA2C``'s own default; the masters' would be SB3's)."""
    hyperparams = _with_schedules(stage.hyperparams)
    hyperparams.setdefault("policy_kwargs", paper_policy_kwargs())
    if stage.gap_input_saturation is not None:
        for role, network in zip(registry.ROLES, stage.entry.networks, strict=True):
            positions = gap_input_positions(network)
            if positions:
                own = hyperparams.setdefault(f"{role}_kwargs", {})
                own["policy_kwargs"] = {
                    **(own.get("policy_kwargs") or hyperparams["policy_kwargs"]),
                    "features_extractor_class": SaturatedInputs,
                    "features_extractor_kwargs": {"saturated_inputs": positions,
                                                  "saturation": stage.gap_input_saturation},
                }
    return hyperparams


def _with_schedules(arguments: dict[str, Any]) -> dict[str, Any]:
    """``arguments`` with every ``lin_<value>`` learning rate or entropy weight
    (:data:`~hrl_highway.config.LINEAR_SCHEDULE_PREFIX`) as :class:`~hrl_highway.agents.schedules.LinearToZero` from
    the value (the per-learner ``*_kwargs`` of a pair too)."""
    resolved = {}
    for key, value in arguments.items():
        if isinstance(value, dict):
            value = _with_schedules(value)
        elif key in ("learning_rate", "ent_coef") and linear_schedule_start(value) is not None:
            value = LinearToZero(linear_schedule_start(value))
        resolved[key] = value
    return resolved


def stage_callbacks(stage: StageConfig, pipeline: PipelineConfig) -> list[BaseCallback]:
    """What the stage logs besides its learner's own keys (:mod:`hrl_highway.stage_logs`): its settings as
    ``HParam`` and, for the driving tasks, the task statistics."""
    arguments = {**learner_defaults(stage.learner), **learner_kwargs(stage)}
    callbacks: list[BaseCallback] = [
        StageHyperparameters(stage_hparams(stage, pipeline.profile, pipeline.seed, arguments), stage_metrics(stage))]
    if stage.name in TASK_STAGES:
        callbacks.append(TaskStatisticsCallback())
    return callbacks


def build_model(stage: StageConfig, run_dir: Path, seed: int, resume_from: Path | None = None,
                env_config: dict[str, Any] | None = None):
    """The stage's learner on its vectorised env, new or loaded from a checkpoint.

    :param env_config: the env's config (``None``: :func:`stage_env_config`, with the run folder's networks)
    """
    tensorboard = str(run_dir / stage.name / "tensorboard")
    env_kwargs = {"config": stage_env_config(stage, run_dir) if env_config is None else env_config}
    if stage.learner == "maneuver_a2c":
        common = dict(n_envs=stage.n_envs, vec_env=stage.vec_env, env_kwargs=env_kwargs)
        if resume_from is not None:
            return ManeuverA2C.load(resume_from, env=stage.env_id, tensorboard_log=tensorboard, **common)
        return ManeuverA2C(stage.env_id, tensorboard_log=tensorboard, seed=seed, **common, **learner_kwargs(stage))
    # one torch thread, as ManeuverA2C's (torch_threads=1) for the maneuvers: with torch's default of one per core
    # the master's forward passes and updates competed with the env worker for the 2 cores (MaskablePPO, 32 envs,
    # another training on the machine: 56 decisions/s against 172 on multi, 72 against 224 on batched), and a master
    # trained in a process of its own (`hrl-highway train master`) would compute with other threads than one trained
    # after the maneuvers in the same process
    import torch

    torch.set_num_threads(1)
    venv = make_maneuver_vec_env(stage.env_id, n_envs=stage.n_envs, vec_env=stage.vec_env, env_kwargs=env_kwargs,
                                 seed=seed)
    cls = learner_class(stage.learner)
    if resume_from is not None:
        return cls.load(resume_from / model_file(stage.entry), env=venv, tensorboard_log=tensorboard)
    return cls("MlpPolicy", venv, tensorboard_log=tensorboard, seed=seed, **learner_kwargs(stage))


def evaluate_stage(stage: StageConfig, run_dir: Path, seed: int) -> dict[str, float]:
    """The stage's short evaluation on its own env (seeds apart from training's)."""
    policy = load_stage_policy(run_dir, stage.name)
    config = stage_env_config(stage, run_dir, evaluation=True)
    actor = masked_model_actor(policy) if stage.entry.option_policy else policy_actor(policy)
    records = run_episodes(stage.env_id, config, actor, stage.eval_episodes, seed=10_000 + seed)
    return canonical_statistics(summarize(records))


# ---------------------------------------------------------------------- stages
def train_stage(stage: StageConfig, pipeline: PipelineConfig, run_dir: Path, force: bool = False,
                progress: bool = True, command: str | None = None,
                selection_class: type[BestModelSelection] | None = None) -> dict[str, Any]:
    """Train (or resume, or skip) one stage and evaluate it; return its ``done.json`` content.

    The run folder is locked for the stage's duration (:class:`~hrl_highway.run_folder.RunFolderLock`):
    a second writer refuses at once.

    :param stage: the stage's settings
    :param pipeline: the whole profile (written beside the stage for the record)
    :param run_dir: the run folder
    :param force: retrain a finished stage (its old folder is moved aside)
    :param progress: show a progress bar
    :param command: the command line to record
    :param selection_class: the model selection's class (``None``: :class:`BestModelSelection`); a subclass
        can watch the evaluations, as :mod:`hrl_highway.tune`'s pruning does
    """
    command = command or shlex.join(sys.argv)
    with RunFolderLock(run_dir, command):
        return _train_stage(stage, pipeline, run_dir, force, progress, command, selection_class or BestModelSelection)


def learn_stage(stage: StageConfig, pipeline: PipelineConfig, run_dir: Path, progress: bool = True,
                command: str | None = None, env_config: dict[str, Any] | None = None) -> dict[str, Any]:
    """Train (or resume, or skip) one stage on the env config given, without prerequisites or final evaluation;
    return its ``done.json`` content.

    This is :func:`train_stage` for a stage whose env does not take its policies from the run folder (a lane
    change handing over to another run's or the shipped networks), as the runs of :mod:`hrl_highway.curves` do:
    ``<run_dir>/<stage>/`` gets the same files (``config.yaml``, ``command.txt``, ``tensorboard/``,
    ``checkpoints/``, the models, ``done.json`` last), under the same lock, and resumes alike, but no
    ``evaluation.json``, and ``done.json`` has no ``evaluation``.

    :param stage: the stage's settings (its ``config.yaml`` records them)
    :param pipeline: the whole profile (written beside the stage for the record)
    :param run_dir: the run folder
    :param progress: show a progress bar
    :param command: the command line to record
    :param env_config: the env's whole config, its policies given (``None``: the stage's ``env_config``)
    :raises ValueError: for a stage with model selection (``select_freq``), which evaluates with the run folder's
        networks
    """
    if stage.select_freq:
        raise ValueError(f"learn_stage trains without model selection: {stage.name} has select_freq "
                         f"{stage.select_freq} (use train_stage)")
    command = command or shlex.join(sys.argv)
    with RunFolderLock(run_dir, command):
        if is_done(run_dir, stage.name):
            return read_json(run_dir / stage.name / DONE)
        record = _learn(stage, pipeline, run_dir, progress, command, BestModelSelection,
                        dict(stage.env_config if env_config is None else env_config))
        write_json(run_dir / stage.name / DONE, record)
        return record


def _train_stage(stage: StageConfig, pipeline: PipelineConfig, run_dir: Path, force: bool, progress: bool,
                 command: str, selection_class: type[BestModelSelection]) -> dict[str, Any]:
    folder = run_dir / stage.name
    if is_done(run_dir, stage.name):
        if not force:
            return read_json(folder / DONE)
        aside = folder.with_name(f"{stage.name}.replaced-{time.strftime('%Y%m%d-%H%M%S')}")
        os.replace(folder, aside)
    check_prerequisites(run_dir, stage)
    record = _learn(stage, pipeline, run_dir, progress, command, selection_class, stage_env_config(stage, run_dir))
    evaluation = evaluate_stage(stage, run_dir, pipeline.seed)
    write_json(folder / "evaluation.json", evaluation)
    record["evaluation"] = evaluation
    write_json(folder / DONE, record)
    return record


def _learn(stage: StageConfig, pipeline: PipelineConfig, run_dir: Path, progress: bool, command: str,
           selection_class: type[BestModelSelection], env_config: dict[str, Any]) -> dict[str, Any]:
    """Train a stage that is not done into its folder, from its last checkpoint if any, on ``env_config``; write
    its records and final models and return what its ``done.json`` records of the training."""
    folder = run_dir / stage.name
    folder.mkdir(parents=True, exist_ok=True)
    write_atomic(folder / "config.yaml", yaml.safe_dump(
        {"profile": pipeline.profile, "source": pipeline.source, "seed": pipeline.seed,
         "overrides": list(pipeline.overrides), "stage": {k: v for k, v in stage.__dict__.items()}}, sort_keys=False))
    write_atomic(folder / "command.txt", command + "\n")
    write_atomic(folder / "git_revision.txt", git_revision() + "\n")
    found = checkpoints(folder / "checkpoints")
    resume_from = found[-1] if found else None
    started = time.time()
    model = build_model(stage, run_dir, pipeline.seed, resume_from, env_config)
    done_steps = model.num_timesteps
    remaining = max(stage.total_timesteps - done_steps, 0)
    selection = None
    if stage.select_freq:
        selection = selection_class(stage, run_dir, folder, stage.select_freq, stage.select_episodes, pipeline.seed)
        selection.restore(resume_from)
    checkpoint = AtomicCheckpoint(folder / "checkpoints", stage.checkpoint_freq, selection)
    # the selection first: a checkpoint at the same step carries that step's evaluation
    callbacks: list[BaseCallback] = [c for c in (selection, checkpoint) if c is not None]
    callbacks += stage_callbacks(stage, pipeline)
    if progress:
        callbacks.append(StageProgress(stage.name, stage.total_timesteps, done_steps))
    try:
        if remaining:
            model.learn(remaining, callback=CallbackList(callbacks), reset_num_timesteps=False,
                        tb_log_name=stage.name, log_interval=stage.log_interval)
        # the final model, evaluated and checkpointed like the others
        if selection is not None:
            selection.init_callback(model)
            selection.fire()
            # past the budget while no evaluation met the bounds, to the next multiple of the evaluations'
            # interval at a time: learn() continues the rollouts where they stopped, so the steps, and the
            # evaluations (at the first rollout at or past each multiple), are those of one longer learn() call
            while (stage.max_timesteps is not None and not selection.within_bounds()
                   and model.num_timesteps < stage.max_timesteps):
                following = (model.num_timesteps // stage.select_freq + 1) * stage.select_freq
                model.learn(min(following, stage.max_timesteps) - model.num_timesteps,
                            callback=CallbackList(callbacks), reset_num_timesteps=False, tb_log_name=stage.name,
                            log_interval=stage.log_interval)
                selection.init_callback(model)
                selection.fire()
    except KeyboardInterrupt:
        checkpoint.save_interrupted()
        model.get_env().close()
        raise
    save_checkpoint(model, folder / "checkpoints", selection)
    if selection is None:
        save_model(model, folder)
    else:  # the last model stays in checkpoints/, the selected one becomes the stage's model
        for path in selection.best_folder.iterdir():
            tmp = temporary_name(folder / path.name)
            shutil.copy2(path, tmp)
            os.replace(tmp, folder / path.name)
    model.get_env().close()
    trained = time.time() - started
    return {
        "stage": stage.name,
        "timesteps": int(model.num_timesteps),
        "resumed_from": str(resume_from.relative_to(folder)) if resume_from else None,
        "selected_step": selection.best["step"] if selection else int(model.num_timesteps),
        "weights": selection.best["weights"] if selection else weights_digest(model),
        "train_seconds": round(trained, 1),
    }


def train_all(pipeline: PipelineConfig, run_dir: Path, force: bool = False, progress: bool = True,
              stages: list[str] | None = None, command: str | None = None,
              workers: int = 1) -> dict[str, dict[str, Any]]:
    """Train every stage (skipping finished ones) and print the summary table.

    The run folder stays locked from the first stage to the last.

    :param pipeline: the profile
    :param run_dir: the run folder
    :param force: retrain finished stages (their old folders are moved aside)
    :param progress: show a progress bar (one stage at a time only; with ``workers`` above 1 a line per stage's
        start and end instead)
    :param stages: the stages to train (default: all, in the registry's order)
    :param command: the command line to record
    :param workers: how many stages train at once, each in a process of its own, as soon as its prerequisites
        have finished (:mod:`hrl_highway.stage_processes`; the same weights as one after another); 1: one after
        another in this process
    :raises hrl_highway.stage_processes.JobFailed: with ``workers`` above 1, a stage's process failed (the
        stages already finished keep their folders; the same command resumes)
    """
    check_run_dir(run_dir)
    command = command or shlex.join(sys.argv)
    names = stages or list(STAGES)
    with RunFolderLock(run_dir, command):
        if workers == 1:
            for name in names:
                train_stage(pipeline.stages[name], pipeline, run_dir, force=force, progress=progress, command=command)
        else:
            def train(name: str) -> None:  # runs in a forked process: the closure needs no pickling
                train_stage(pipeline.stages[name], pipeline, run_dir, force=force, progress=False, command=command)

            to_train = [name for name in names if force or not is_done(run_dir, name)]
            run_when_ready(to_train, {name: pipeline.stages[name].prerequisites for name in to_train}, train,
                           workers, log=lambda line: print(f"{time.strftime('%H:%M:%S')} {line}", flush=True))
        results = {name: read_json(run_dir / name / DONE) for name in names}
    print(summary_table(results, terminal_width()))
    return results


SUMMARY_COLUMNS = (
    ("steps", lambda r: f"{r['timesteps']:,}"),
    ("train s", lambda r: f"{r['train_seconds']:.0f}"),
    ("episodes", lambda r: f"{r['evaluation'].get('episodes', 0):.0f}"),
    ("return", lambda r: f"{r['evaluation'].get('mean_return', float('nan')):.1f}"),
    ("crash", lambda r: _rate(r, "crash_rate")),
    ("departure", lambda r: _rate(r, "lane_departure_rate")),
    ("success", lambda r: _rate(r, "success_rate")),
    ("reached", lambda r: _rate(r, "reached_destination_rate")),
    ("km/h", lambda r: f"{r['evaluation'].get('mean_speed_kmh', float('nan')):.1f}"),
    ("drive s", lambda r: f"{r['evaluation'].get('mean_duration_s', float('nan')):.1f}"),
)


def _rate(record: dict[str, Any], key: str) -> str:
    value = canonical_statistics(record["evaluation"]).get(key)  # done.json files of before the renaming too
    return "-" if value is None else f"{100 * value:.0f}%"


def summary_table(results: dict[str, dict[str, Any]], width: int | None = None) -> str:
    """A fixed-width table of every stage's training and evaluation figures (split to ``width`` columns)."""
    header = ["stage"] + [name for name, _ in SUMMARY_COLUMNS]
    rows = [[stage] + [fmt(record) for _, fmt in SUMMARY_COLUMNS] for stage, record in results.items()]
    return layout_table([header] + rows, width)


# ---------------------------------------------------------------------- command line
def _pipeline_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--profile", default="default",
                        help="profile name in configs/ (default, paper, smoke) or a path to a YAML file")
    parser.add_argument("--run-dir", type=Path, default=Path("runs"), help="run folder (default: runs)")
    parser.add_argument("--force", action="store_true", help="retrain finished stages (old folders are kept aside)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bars")
    parser.add_argument("--seed", type=int, default=None, metavar="N", help="seed of the run (default: the profile's)")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="STAGE.KEY=VALUE",
                        help="override a setting of the profile, VALUE read as YAML and checked like the profile "
                             "(e.g. master.total_timesteps=1000, master.env_config.mask=lanes, "
                             "flat.hyperparams.gamma=0.995); repeatable; recorded in each stage's config.yaml")


def _profile(args: argparse.Namespace):
    return load_config(args.profile, overrides=args.overrides, seed=args.seed)


def _train_all(args: argparse.Namespace) -> int:
    if args.workers < 1:
        raise ValueError(f"--workers must be at least 1, got {args.workers}")
    train_all(_profile(args), args.run_dir, force=args.force, progress=not args.no_progress,
              command=args.command_line, workers=args.workers)
    return 0


def _train(args: argparse.Namespace) -> int:
    config = _profile(args)
    record = train_stage(config.stages[args.stage], config, args.run_dir, force=args.force,
                         progress=not args.no_progress, command=args.command_line)
    print(summary_table({args.stage: record}, terminal_width()))
    return 0


def add_train_parsers(subparsers: argparse._SubParsersAction) -> None:
    """The commands ``train-all`` and ``train``."""
    train_all_parser = subparsers.add_parser("train-all", help="train every stage in order, evaluate, print a summary")
    _pipeline_arguments(train_all_parser)
    train_all_parser.add_argument(
        "--workers", type=int, default=1, metavar="N",
        help="stages trained at once, each in its own process as soon as its prerequisites are finished; the same "
             "weights as one after another (default: 1, one after another; make train-all uses every core)")
    train_all_parser.set_defaults(func=_train_all)
    train = subparsers.add_parser("train", help="train one stage (its prerequisites must be finished)")
    train.add_argument("stage", choices=list(STAGES))
    _pipeline_arguments(train)
    train.set_defaults(func=_train)
