"""Training curves of every maneuver network, 32 parallel learners against 1 learner (the paper's Fig. "reward"):
the runs.

``hrl-highway curves`` (``make curves``) trains the maneuver pair learners
(:class:`~hrl_highway.agents.maneuver_a2c.ManeuverA2C`: lateral SP-Net/SV-Net and longitudinal AP-Net/AV-Net)
of each chosen stage with the stage's env id, env config and hyperparameters from the ``default`` profile
(:func:`hrl_highway.config.load_config`), once with 32 envs and once with 1 env, for several seeds
(:func:`run_curves`); then :mod:`hrl_highway.curve_figures` reads ``lateral/ep_rew_mean`` and
``longitudinal/ep_rew_mean`` back from the TensorBoard logs and plots the normalised reward of every network
against the epoch: mean and 95 % t-interval over the seeds (``curves.png``), and beside it the interquartile
mean with its 95 % stratified bootstrap interval (``curves_iqm.png``, with rliable: the extra ``stats``; without
it the command says so at its start and leaves the IQM figure and table out).

**Epochs.** As in the paper, one epoch is 1000 updates of the shared networks. One update of this
synchronous stand-in is one SB3 ``A2C.train()`` of each learner on ``n_envs x n_steps`` samples
(``n_steps = 10``): 320 samples with 32 learners, 10 with 1 learner. So one epoch is 320,000 env steps with
32 envs and 10,000 with 1 env, and both settings get the same number of updates. (``configs/paper.yaml``
counts an epoch as 32,000 env steps, reading the paper's "updates after every 32 actions"; the curves here
count updates, so one of their epochs is ten of those with 32 envs.) The logs are written every
``updates_per_epoch / 50`` updates (20), i.e. 50 points per epoch.

**Ray.** The runs are independent: with ray installed (the extra ``cluster``) they train as Ray tasks,
:class:`~hrl_highway.cluster.RunExecutor` (on a local Ray by default, ``--ray-address`` for a cluster,
``--serial`` for one after another in this process, which is also what happens without ray). Each run's
folder and files are the same either way.

**Hand-over.** The lane-change envs hand over to a driving-in-lane policy of the new lane after completion
(env config ``handover_policy``). ``--handover-policy RUN_DIR`` uses the trained ``lane_keeping_<lane>/``
networks of a run folder; by default the shipped networks of ``hrl_highway/pretrained/`` if installed, else
the hand-written :class:`~hrl_highway.envs.controllers.LaneKeepingController`. Which one each run used is
recorded in its ``run.json`` (``env_config``'s ``handover_policy``: the run folder, or ``None`` for the default;
``handover``: what drove), printed, and written on the lane-change subplots; each run loads the networks itself
(:func:`run_env_config`), on Ray too.

**Budget.** The default is 4 stages x 2 roles = 8 networks, 3 seeds, 4 epochs: 24 runs, about an hour on the
2-core development machine with another training beside it (:func:`estimated_seconds`, from the speeds of
:data:`MEASURED_UPDATES_PER_SECOND`, says how long before they start). The 32-learner runs of 4 epochs (1.28M
env steps) are about the ``default`` profile's own budgets (1.2M driving in lane, 1.5M lane changes).

The master is left out: its env runs the frozen maneuver policies for whole options (one master step is
tens to hundreds of env steps; measured 165 decisions/s in one process with the stand-in policies), so one
epoch of the 32-learner setting (1000 updates of 32 x 10 = 320,000 decisions) would take about 20-30 min
with both cores, 3 seeds of a few epochs several hours; and it needs trained maneuver networks first.

**Runs.** Each run trains through the pipeline's stage runner, :func:`hrl_highway.pipeline.learn_stage`, on the
profile's stage with the run's settings (:func:`curve_stage`: its envs, layout, env config with the hand-over,
budget and log interval, a checkpoint every epoch, no model selection), the run's seed in place of the profile's,
and neither prerequisites nor the stage's final evaluation.

**Files.** Each run writes ``<out>/<stage>/n<envs>_seed<seed>/``: ``run.json`` (the settings, written first),
the pipeline's stage folder ``<stage>/`` (``config.yaml``, ``command.txt``, ``tensorboard/``, ``checkpoints/``,
the networks, its ``done.json``; locked while it trains) and, written last and atomically, ``done.json`` (steps
and timings). A run with ``done.json`` and the same settings is skipped; one without it (interrupted) resumes
from its stage's last checkpoint when its ``run.json`` records the same settings, and is deleted and trained
again otherwise (as is an unfinished run of the layout before the pipeline trained the curves, ``tensorboard_1/``
beside ``run.json``; a finished one is kept and read); a finished run with other settings (budget, profile
values, hand-over) is an error, so that curves never mix settings.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import shutil
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

from hrl_highway.agents.policy_store import load_handover_policy, pretrained_folder
from hrl_highway.cluster import RunExecutor, absolute, add_cluster_arguments, executor_from_args
from hrl_highway.config import PipelineConfig, StageConfig, load_config
from hrl_highway.curve_figures import (
    CURVE_STAGES,
    RUN_FILE,
    UPDATES_PER_EPOCH,
    final_iqm_table,
    final_table,
    iqm_curves,
    iqm_figure_path,
    load_curves,
    plot_curves,
    plot_iqm_curves,
)
from hrl_highway.envs import registry
from hrl_highway.extras import available, install_hint
from hrl_highway.pipeline import learn_stage
from hrl_highway.run_folder import DONE, RunFolderLock, read_json, write_atomic

DEFAULT_STAGES: Mapping[str, registry.Stage] = registry.Derived(
    lambda: {stage.name: stage for stage in registry.maneuver_stages()})
#: Numbers of parallel learners (envs) compared
SETTINGS: tuple[int, ...] = (32, 1)
DEFAULT_SEEDS = 3
DEFAULT_EPOCHS = 4.0
#: Log points per epoch
POINTS_PER_EPOCH = 50
#: Settings of a run that must match for a finished run to be reused
RUN_KEYS: tuple[str, ...] = ("stage", "n_envs", "seed", "profile", "env_id", "env_config", "hyperparams", "vec_env",
                             "updates", "updates_per_epoch", "log_interval", "handover", "gap_input_saturation")
#: Updates per second of a run, (stage kind, n_envs) -> speed, for :func:`estimated_seconds`. Measured on the
#: 2-core development machine with a ``make train-all`` running beside it: the first 300 or 2000 updates of a run
#: of the default profile, ``ManeuverA2C(...).learn(updates * n_envs * 10, log_interval=50)``, 32 envs on the
#: "multi" layout, 1 env on "dummy"; ``hrl-highway curves --epochs 0.3 --seeds 1 --stages lane_keeping_left
#: lane_change_left`` took the same within 11 %. In env steps/s:
#:
#: ============  ========  =====
#: stage kind    32 envs   1 env
#: ============  ========  =====
#: lane keeping  5,300     720
#: lane change   4,800     700
#: flat          3,800     640
#: ============  ========  =====
#:
#: So one epoch takes about 61 s (32 envs) and 14 s (1 env) driving in lane, 66 s and 14 s changing lanes, and
#: the default's 24 runs about 62 min plus :data:`BUILD_SECONDS` each. A lane change slows down as it learns (a
#: success also drives the 200 hand-over steps inside one env step: with the stand-in policies the env steps at
#: 6,300 instead of 9,500 steps/s), so count about 65 min; on an idle machine (not measured; about 6,500 env
#: steps/s for 32 LaneKeeping envs were reported earlier) an estimated 50 min.
MEASURED_UPDATES_PER_SECOND: dict[tuple[str, int], float] = {
    ("lane_keeping", 32): 16.5, ("lane_keeping", 1): 72.0,
    ("lane_change", 32): 15.1, ("lane_change", 1): 70.0,
    ("flat", 32): 11.9, ("flat", 1): 64.0,
}
#: Seconds to build one run's learners and envs (measured: 1 s with 1 env, 3.5 s with 32)
BUILD_SECONDS = 3.0

# ---------------------------------------------------------------------- files
def run_folder(out: Path, stage: str, n_envs: int, seed: int) -> Path:
    """
    :param out: the experiment folder
    :param stage: the stage
    :param n_envs: the number of learners
    :param seed: the seed
    :return: the run's folder ``<out>/<stage>/n<envs>_seed<seed>``
    """
    return Path(out) / stage / f"n{n_envs}_seed{seed}"


# ---------------------------------------------------------------------- training
def _handover_folder(stage: str, handover_policy: str | os.PathLike | None) -> Path | None:
    """The folder whose hand-over stage (``lane_keeping_<lane>/``) a lane change hands over to: the run folder
    given, else the shipped policies' where installed; ``None``: neither (the env's stand-in controller).

    :raises FileNotFoundError: if the run folder given has no such sub-folder
    """
    needed = registry.STAGES[stage].handover
    if handover_policy is not None:
        folder = Path(handover_policy).resolve()
        if not (folder / needed).is_dir():
            raise FileNotFoundError(f"hand-over run folder {folder} has no {needed}/ (the {stage} hand-over needs it)")
        return folder
    return pretrained_folder() if (pretrained_folder() / needed).is_dir() else None


def resolve_handover(stage: str, handover_policy: str | os.PathLike | None) -> tuple[str | None, str | None]:
    """The ``handover_policy`` a run of a stage records and what it means (:func:`run_env_config` loads it).

    :param stage: the stage
    :param handover_policy: a run folder with ``lane_keeping_<lane>/``, or ``None`` (shipped networks, else the
        stand-in controller)
    :return: the recorded value (an absolute path or ``None``) and its description; ``(None, None)`` for a stage
        without hand-over
    :raises FileNotFoundError: if the run folder has no ``lane_keeping_<lane>/``
    """
    if not registry.STAGES[stage].changes_lane:
        return None, None
    folder = _handover_folder(stage, handover_policy)
    if folder is None:
        return None, "stand-in LaneKeepingController (no shipped networks)"
    networks = folder / registry.STAGES[stage].handover
    if handover_policy is not None:
        return str(folder), f"trained networks {networks}"
    return None, f"shipped networks {networks}"


def run_env_config(settings: dict[str, Any]) -> dict[str, Any]:
    """The env config a run trains with: its recorded ``env_config`` (:func:`resolve_handover`'s value for a lane
    change), the hand-over's networks loaded by the policy store (``None``, the env's stand-in controller, where
    there are none).

    :param settings: the run's settings
    """
    config = dict(settings["env_config"])
    stage = settings["stage"]
    if registry.STAGES[stage].changes_lane:
        folder = _handover_folder(stage, config["handover_policy"])
        config["handover_policy"] = None if folder is None else load_handover_policy(stage, folder)
    return config


def _settings(config: StageConfig, n_envs: int, seed: int, profile: str, epochs: float, updates_per_epoch: int,
              handover_policy: str | os.PathLike | None, vec_env: str | None,
              env_config: dict[str, Any] | None) -> dict[str, Any]:
    """The settings of one run (what ``run.json`` records), from the profile's stage."""
    stage = config.name
    updates = round(epochs * updates_per_epoch)
    if updates < 1:
        raise ValueError(f"epochs x updates_per_epoch must be at least one update, got {epochs} x {updates_per_epoch}")
    handover_value, handover = resolve_handover(stage, handover_policy)
    full_env_config = {**config.env_config, **(env_config or {})}
    if handover is not None:
        full_env_config["handover_policy"] = handover_value
    layout = vec_env or (config.vec_env if n_envs > 1 else "dummy")
    return {
        "stage": stage, "n_envs": n_envs, "seed": seed, "profile": profile, "env_id": config.env_id,
        "env_config": full_env_config, "hyperparams": config.hyperparams, "gap_input_saturation":
        config.gap_input_saturation, "vec_env": layout,
        "n_steps": int(config.hyperparams.get("n_steps", 10)), "epochs": epochs, "updates": updates,
        "updates_per_epoch": updates_per_epoch, "log_interval": max(1, round(updates_per_epoch / POINTS_PER_EPOCH)),
        "handover": handover,
    }


def _comparable(settings: dict[str, Any]) -> dict[str, Any]:
    """The settings that must match for a finished run to be reused, as JSON would give them back."""
    return json.loads(json.dumps({key: settings.get(key) for key in RUN_KEYS}))


def curve_stage(config: StageConfig, settings: dict[str, Any]) -> StageConfig:
    """The profile's stage as one run trains it through the pipeline (:func:`hrl_highway.pipeline.learn_stage`).

    The run's number of envs, env layout, whole env config (with its hand-over), budget and log interval replace
    the profile's; a checkpoint every :data:`POINTS_PER_EPOCH` log points (one epoch at 1000 updates per epoch),
    so that a run resumed from one logs at the steps the interrupted one did; no model selection.

    :param config: the profile's stage
    :param settings: the run's settings (:func:`run_curves`)
    :return: the stage's settings for the run
    """
    rollout = settings["n_envs"] * settings["n_steps"]
    return dataclasses.replace(
        config, n_envs=settings["n_envs"], vec_env=settings["vec_env"], env_config=dict(settings["env_config"]),
        total_timesteps=settings["updates"] * rollout, log_interval=settings["log_interval"],
        checkpoint_freq=settings["log_interval"] * POINTS_PER_EPOCH * rollout, select_freq=0)


def _resumable(folder: Path, settings: dict[str, Any]) -> bool:
    """Whether an unfinished run's folder holds a stage folder that was trained with the same settings."""
    recorded = folder / RUN_FILE
    return (recorded.is_file() and (folder / settings["stage"]).is_dir()
            and _comparable(read_json(recorded)) == _comparable(settings))


def train_run(settings: dict[str, Any], pipeline: PipelineConfig, folder: str | os.PathLike, progress: bool = False,
              command: str | None = None) -> dict[str, Any]:
    """Train one run through the pipeline's stage runner and write its files (``run.json`` first, ``done.json``
    last); a Ray task of :func:`run_curves` on Ray.

    :param settings: the run's settings (see :func:`run_curves`)
    :param pipeline: the profile (its stage, :func:`curve_stage`; the run's seed replaces the profile's)
    :param folder: the run's folder: an unfinished run in it with the same settings resumes from its last
        checkpoint, anything else in it is deleted
    :param progress: the stage's progress bar
    :param command: the command line each run records (``None``: this process's)
    :return: the content of ``done.json``
    """
    folder = Path(folder)
    if folder.exists() and not _resumable(folder, settings):
        shutil.rmtree(folder)
    write_atomic(folder / RUN_FILE, json.dumps(settings, indent=2) + "\n")
    stage = curve_stage(pipeline.stages[settings["stage"]], settings)
    done = learn_stage(stage, dataclasses.replace(pipeline, seed=settings["seed"]), folder, progress=progress,
                       command=command, env_config=run_env_config(settings))
    rollout = settings["n_envs"] * settings["n_steps"]
    resumed_at = int(done["resumed_from"].rpartition("_")[2]) if done["resumed_from"] else 0
    seconds = max(done["train_seconds"], 1e-9)
    record = {
        "env_steps": done["timesteps"],
        "updates": done["timesteps"] // rollout,
        "resumed_from": done["resumed_from"],
        "train_seconds": done["train_seconds"],
        "updates_per_second": round((done["timesteps"] - resumed_at) / rollout / seconds, 2),
        "env_steps_per_second": round((done["timesteps"] - resumed_at) / seconds, 1),
    }
    write_atomic(folder / DONE, json.dumps(record, indent=2) + "\n")
    return record


def estimated_seconds(settings: Iterable[dict[str, Any]]) -> float | None:
    """Wall time of runs at the measured speeds (:data:`MEASURED_UPDATES_PER_SECOND`).

    :param settings: the runs' settings
    :return: seconds, or ``None`` if a run's stage kind or number of envs was not measured
    """
    total = 0.0
    for run in settings:
        kind = registry.STAGES[run["stage"]].kind
        speed = MEASURED_UPDATES_PER_SECOND.get((kind, run["n_envs"]))
        if speed is None:
            return None
        total += run["updates"] / speed + BUILD_SECONDS
    return total


def run_curves(
    out: str | os.PathLike,
    stages: Sequence[str] = DEFAULT_STAGES,
    seeds: int | Sequence[int] = DEFAULT_SEEDS,
    epochs: float = DEFAULT_EPOCHS,
    settings: Sequence[int] = SETTINGS,
    profile: str = "default",
    updates_per_epoch: int = UPDATES_PER_EPOCH,
    handover_policy: str | os.PathLike | None = None,
    vec_env: str | None = None,
    env_config: dict[str, Any] | None = None,
    progress: bool = False,
    log: Callable[[str], None] | None = print,
    executor: RunExecutor | None = None,
    command: str | None = None,
) -> list[dict[str, Any]]:
    """Train every missing run of the experiment (stages x settings x seeds); skip the finished ones.

    The missing runs are independent: with an ``executor`` on Ray they train as Ray tasks, as many at once as
    it has slots (:class:`~hrl_highway.cluster.RunExecutor`); without one, one after another in this process.

    :param out: the experiment folder; run ``<out>/<stage>/n<envs>_seed<seed>/``
    :param stages: ManeuverA2C stages (of :data:`CURVE_STAGES`)
    :param seeds: a number ``n`` of seeds (``0 .. n - 1``) or the seeds themselves
    :param epochs: training length of every run [epochs of ``updates_per_epoch`` updates]
    :param settings: numbers of parallel learners (envs) to compare
    :param profile: the profile giving each stage's env id, env config and hyperparameters
    :param updates_per_epoch: updates per epoch: 1000 as in the paper; smaller only to try things out
    :param handover_policy: the lane changes' hand-over: a run folder with the ``lane_keeping_<lane>/``
        networks, or ``None`` (shipped networks, else the stand-in controller)
    :param vec_env: env layout; ``None``: the stage's (``"multi"``) with several envs, ``"dummy"`` with one
    :param env_config: env config values over the profile's (e.g. a short ``duration`` for tests)
    :param progress: the stage's progress bar during each run
    :param log: where to write one line per run (``None``: nowhere)
    :param executor: where the runs train, entered by the caller (``None``: serially, in this process); on Ray
        the progress bars are off
    :param command: the command line each run records in its stage's ``command.txt`` (``None``: this process's)
    :return: one record per run: its settings, ``folder``, ``trained`` (False if skipped) and ``done.json``
    :raises ValueError: for an unknown stage, or a finished run made with other settings
    """
    unknown = [stage for stage in stages if stage not in CURVE_STAGES]
    if unknown:
        raise ValueError(f"unknown curve stage(s) {unknown}; allowed: {list(CURVE_STAGES)} (the master is not trained here)")
    seed_list = list(range(seeds)) if isinstance(seeds, int) else list(seeds)
    out = Path(out)
    pipeline = load_config(profile)
    planned = []
    for stage in stages:
        for n_envs in settings:
            for seed in seed_list:
                run = _settings(pipeline.stages[stage], n_envs, seed, profile, epochs, updates_per_epoch,
                                handover_policy, vec_env, env_config)
                planned.append((run, run_folder(out, stage, n_envs, seed)))
    missing: list[tuple[dict[str, Any], Path]] = []
    for run, folder in planned:
        if (folder / DONE).is_file():
            recorded = _comparable(read_json(folder / RUN_FILE))
            if recorded != _comparable(run):
                changed = sorted(key for key in RUN_KEYS if recorded.get(key) != _comparable(run).get(key))
                raise ValueError(
                    f"finished run {folder} was made with other settings ({', '.join(changed)} differ): "
                    f"use another --out, or delete that folder to train it again"
                )
        else:
            missing.append((run, folder))
    say = log or (lambda text: None)
    estimate = estimated_seconds(run for run, _ in missing)
    say(f"curves: {len(planned)} runs in {out}, {len(planned) - len(missing)} finished, {len(missing)} to train"
        + (f" (about {estimate / 60:.0f} min at the measured speeds)" if estimate and missing else ""))
    for stage in stages:
        _, handover = resolve_handover(stage, handover_policy)
        if handover is not None:
            say(f"curves: {stage} hands over to the {handover}")
    executor = executor or RunExecutor(serial=True, log=None)
    on_ray = executor.mode == "ray"
    if missing and on_ray:
        say(f"curves: {executor.describe()}")

    def started(index: int) -> None:
        run = missing[index][0]
        say(f"[{index + 1}/{len(missing)}] {run['stage']} n{run['n_envs']} seed{run['seed']}: {run['epochs']:g} epochs = "
            f"{run['updates']:,} updates = {run['updates'] * run['n_envs'] * run['n_steps']:,} env steps")

    def finished(index: int, done: dict[str, Any]) -> None:
        run = missing[index][0]
        say(f"[{index + 1}/{len(missing)}] {run['stage']} n{run['n_envs']} seed{run['seed']} done in "
            f"{done['train_seconds']:.0f} s ({done['updates_per_second']:.1f} updates/s, "
            f"{done['env_steps_per_second']:,.0f} env steps/s)")

    records = []
    with RunFolderLock(out, "hrl-highway curves"):  # one writer per experiment folder
        calls = [(run, pipeline, absolute(folder) if on_ray else folder, progress and not on_ray, command)
                 for run, folder in missing]
        dones = executor.map(train_run, calls, on_start=started, on_result=finished)
        trained_runs = {folder: done for (_, folder), done in zip(missing, dones, strict=True)}
        for run, folder in planned:
            trained = folder in trained_runs
            done = trained_runs[folder] if trained else read_json(folder / DONE)
            records.append({**run, "folder": str(folder), "trained": trained, **done})
    return records


# ---------------------------------------------------------------------- command line
def _curves_command(args: argparse.Namespace) -> int:
    seeds = list(range(args.seeds))
    with_iqm = available("rliable.library")
    if not with_iqm:  # told before the hour of training, not after it
        print(f"curves: rliable is not installed ({install_hint('stats')}): the IQM figure and table are left out")
    with executor_from_args(args) as executor:
        run_curves(args.out, stages=args.stages, seeds=seeds, epochs=args.epochs, settings=args.learners,
                   profile=args.profile, updates_per_epoch=args.updates_per_epoch,
                   handover_policy=args.handover_policy, progress=not args.no_progress, executor=executor,
                   command=args.command_line)
    curves = [run for run in load_curves(args.out)
              if run.stage in args.stages and run.n_envs in args.learners and run.seed in seeds]
    figure_path = args.figure or Path(args.out) / "curves.png"
    plot_curves(curves, figure_path)
    print(figure_path)
    print("final normalised reward (mean ± 95 % half-width [raw ep_rew_mean]):")
    print(final_table(curves))
    if with_iqm:
        iqms = iqm_curves(curves)  # one bootstrap per network and setting, for the figure and the table
        plot_iqm_curves(curves, iqm_figure_path(figure_path), iqms=iqms)
        print(iqm_figure_path(figure_path))
        print("final normalised reward, IQM over the seeds [95 % stratified bootstrap CI]:")
        print(final_iqm_table(curves, iqms=iqms))
    return 0


def add_curves_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Register the ``curves`` sub-command on the CLI's sub-parsers.

    :param subparsers: what ``parser.add_subparsers()`` returned
    :return: the sub-command's parser
    """
    parser = subparsers.add_parser(
        "curves", help="training curves of every maneuver network, 32 learners vs 1 learner (about an hour)",
        description="Train the maneuver networks with 32 parallel learners and with 1 learner for several seeds "
                    "(what is missing in --out; finished runs are skipped), then plot the normalised "
                    "lateral/longitudinal ep_rew_mean per epoch (1000 updates; 320k env steps with 32 envs, 10k "
                    "with 1), mean and 95 % t-interval over the seeds (<figure>), and IQM with rliable's 95 % "
                    "stratified bootstrap CI (<figure stem>_iqm.png, with the extra 'stats'), and print the final "
                    "values. The runs train as Ray tasks when ray is installed (see the Ray options). Default: "
                    "the four maneuver stages x 2 roles, 3 seeds, 4 epochs = 24 runs, measured at about "
                    "60-65 min on the 2-core machine with another training beside it (an estimated 50 min idle). "
                    "The master is not trained here (one 32-learner epoch of it alone: about 20-30 min).")
    parser.add_argument("--out", type=Path, default=Path("runs/curves"), help="experiment folder (default: runs/curves)")
    parser.add_argument("--seeds", type=int, default=DEFAULT_SEEDS,
                        help=f"seeds 0 .. N-1 per stage and setting (default {DEFAULT_SEEDS})")
    parser.add_argument("--epochs", type=float, default=DEFAULT_EPOCHS,
                        help=f"epochs per run, 1000 updates each (default {DEFAULT_EPOCHS:g}; one epoch of the four "
                             "stages and both settings takes about 5 min)")
    parser.add_argument("--stages", nargs="+", choices=list(CURVE_STAGES), default=list(DEFAULT_STAGES),
                        help="stages to train (default: the four maneuvers; flat is the non-hierarchical baseline)")
    parser.add_argument("--learners", nargs="+", type=int, default=list(SETTINGS),
                        help="numbers of parallel learners compared (default: 32 1)")
    parser.add_argument("--figure", type=Path, default=None, help="the PNG (default: <out>/curves.png)")
    parser.add_argument("--handover-policy", type=Path, default=None, metavar="RUN_DIR",
                        help="lane changes hand over to RUN_DIR/lane_keeping_<lane>/ (default: the shipped networks "
                             "if installed, else the stand-in controller)")
    parser.add_argument("--profile", default="default", help="profile giving env configs and hyperparameters (default)")
    parser.add_argument("--updates-per-epoch", type=int, default=UPDATES_PER_EPOCH,
                        help="updates per epoch (default 1000 as in the paper; smaller only to try the command)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bars")
    add_cluster_arguments(parser)
    parser.set_defaults(func=_curves_command)
    return parser
