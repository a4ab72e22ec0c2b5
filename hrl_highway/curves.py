"""Training curves of every maneuver network, 32 parallel learners against 1 learner (the paper's Fig. "reward").

``hrl-highway curves`` (``make curves``) trains the maneuver pair learners
(:class:`~hrl_highway.agents.maneuver_a2c.ManeuverA2C`: lateral SP-Net/SV-Net and longitudinal AP-Net/AV-Net)
of each chosen stage with the stage's env id, env config and hyperparameters from the ``default`` profile
(:func:`hrl_highway.config.load_config`), once with 32 envs and once with 1 env, for several seeds; reads
``lateral/ep_rew_mean`` and ``longitudinal/ep_rew_mean`` back from the TensorBoard logs; and plots the
normalised reward of every network against the epoch: mean and 95 % t-interval over the seeds
(``curves.png``), and beside it the interquartile mean with its 95 % stratified bootstrap interval
(``curves_iqm.png``, with rliable: the extra ``stats``).

**Epochs.** As in the paper, one epoch is 1000 updates of the shared networks. One update of this
synchronous stand-in is one SB3 ``A2C.train()`` of each learner on ``n_envs x n_steps`` samples
(``n_steps = 10``): 320 samples with 32 learners, 10 with 1 learner. So one epoch is 320,000 env steps with
32 envs and 10,000 with 1 env, and both settings get the same number of updates. (``configs/paper.yaml``
counts an epoch as 32,000 env steps, reading the paper's "updates after every 32 actions"; the curves here
count updates, so one of their epochs is ten of those with 32 envs.) The logs are written every
``updates_per_epoch / 50`` updates (20), i.e. 50 points per epoch.

**Reward.** ``<role>/ep_rew_mean`` is SB3's mean episode return of the learner's own reward over the last
100 finished episodes (``stats_window_size``), as the training logs it. With 1 env fewer episodes finish per
update, so that window spans more updates (its curve lags and is smoother). In the lane-change envs both
roles mostly get the same reward (+100 success, -100 failure, -0.5 per step), so their curves nearly
coincide.

**Normalisation.** For each network (stage x role) the mean curves over the seeds of both settings are put
on a common epoch grid (each run linearly interpolated, never extrapolated); the normalised reward is
``(r - lo) / (hi - lo)`` with ``lo`` and ``hi`` the smallest and largest mean over both settings and the
grid: 0 is the worst mean seen for that network, 1 the best. (Dividing by the largest absolute value would
not put the best at 1 when returns are negative, as a lane change's are at first.) Where a network barely
moves, ``hi - lo`` is small and the normalisation magnifies small differences: each subplot states the raw
``lo`` and ``hi``, and the final table the raw means. The interval is the
95 % t-interval of the mean over the seeds, ``mean +- t(0.975, n - 1) s / sqrt(n)`` (scipy), scaled alike.

**IQM.** With few seeds a mean and its t-interval lean on one run and on normality; the second figure shows
what Agarwal et al. (NeurIPS 2021) recommend, through rliable (:func:`hrl_highway.stats.iqm_and_interval`):
the interquartile mean over the seeds (the 25 % trimmed mean: with 3 seeds the mean, with 4 the mean of the
middle two) of the normalised reward on ``IQM_POINTS`` epochs, with the percentile interval of 2,000
stratified bootstrap resamples of the seeds, per network; and in a last row all networks of a role together
(each network one task of the stratified bootstrap, seeds resampled within each network), which is the
aggregate of the rliable paper's sample-efficiency curves. Without rliable installed the command says so at
its start and leaves the IQM figure and table out.

**Ray.** The runs are independent: with ray installed (the extra ``cluster``) they train as Ray tasks,
:class:`~hrl_highway.cluster.RunExecutor` (on a local Ray by default, ``--ray-address`` for a cluster,
``--serial`` for one after another in this process, which is also what happens without ray). Each run's
folder and files are the same either way.

**Hand-over.** The lane-change envs hand over to a driving-in-lane policy of the new lane after completion
(env config ``handover_policy``). ``--handover-policy RUN_DIR`` uses the trained ``lane_keeping_<lane>/``
networks of a run folder; by default the shipped networks of ``hrl_highway/pretrained/`` if installed, else
the hand-written :class:`~hrl_highway.envs.controllers.LaneKeepingController`. Which one each run used is
recorded in its ``run.json``, printed, and written on the lane-change subplots.

**Budget (the default: 4 stages x 2 roles = 8 networks, 3 seeds, 4 epochs, 24 runs).** Measured on the
2-core development machine with a ``make train-all`` running beside it (first 300 or 2000 updates of a run
of the default profile, ``ManeuverA2C(...).learn(updates * n_envs * 10, log_interval=50)``; env steps/s in
brackets; ``hrl-highway curves --epochs 0.3 --seeds 1 --stages lane_keeping_left lane_change_left`` gave
the same within 11 %):

=====================  =========================  =========================
stage                  32 envs ("multi" layout)   1 env ("dummy" layout)
=====================  =========================  =========================
lane keeping           16.5 updates/s (5,300)     72 updates/s (720)
lane change            15.1 updates/s (4,800)     70 updates/s (700)
flat (not by default)  11.9 updates/s (3,800)     64 updates/s (640)
=====================  =========================  =========================

One epoch of a driving-in-lane network thus takes about 61 s with 32 envs and 14 s with 1 env, of a lane
change about 66 s and 14 s; 4 epochs x 3 seeds of the four stages take about 62 min, plus about 3 s to
build each of the 24 runs. A lane change slows down as it learns (a success also drives the 200
hand-over steps inside one env step: with the stand-in policies the env steps at 6,300 instead of 9,500
steps/s), so count about 65 min. On an idle machine (not measured here; about 6,500 env steps/s for 32
LaneKeeping envs were reported earlier) an estimated 50 min. The 32-learner runs of 4 epochs (1.28M env
steps) are about the ``default`` profile's own budgets (1.2M driving in lane, 1.5M lane changes).

The master is left out: its env runs the frozen maneuver policies for whole options (one master step is
tens to hundreds of env steps; measured 165 decisions/s in one process with the stand-in policies), so one
epoch of the 32-learner setting (1000 updates of 32 x 10 = 320,000 decisions) would take about 20-30 min
with both cores, 3 seeds of a few epochs several hours; and it needs trained maneuver networks first.

**Files.** Each run writes ``<out>/<stage>/n<envs>_seed<seed>/``: ``run.json`` (the settings, written first),
``tensorboard_1/`` (the event file) and, written last and atomically, ``done.json`` (timings). A run with
``done.json`` and the same settings is skipped; one without it (interrupted) is deleted and trained again;
one with other settings (budget, profile values, hand-over) is an error, so that curves never mix settings.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hrl_highway.agents.policy_store import pretrained_folder
from hrl_highway.cluster import RunExecutor, absolute, add_cluster_arguments, executor_from_args
from hrl_highway.config import StageConfig, load_config
from hrl_highway.envs import registry
from hrl_highway.extras import available, install_hint
from hrl_highway.run_folder import RunFolderLock, write_atomic
from hrl_highway.stats import (  # noqa: F401  (t_critical: part of this API)
    BOOTSTRAP_REPS,
    iqm_and_interval,
    mean_and_interval,
    t_critical,
)
from hrl_highway.tables import layout_table

#: Learner roles and the paper's names of their policy networks
ROLES: tuple[str, ...] = registry.ROLES
NETWORK_NAMES: dict[str, str] = {"lateral": "SP-Net", "longitudinal": "AP-Net"}
#: TensorBoard tag of each role's episode return (logged by ``ManeuverA2C.dump_logs``)
TAGS: dict[str, str] = {role: f"{role}/ep_rew_mean" for role in ROLES}
#: Stages this experiment can train (every ManeuverA2C stage); the master is left out (module docstring)
CURVE_STAGES: Mapping[str, registry.Stage] = registry.Derived(lambda: {
    stage.name: stage for stage in (*registry.maneuver_stages(), *registry.STAGES.values())
    if stage.learner == registry.MANEUVER_LEARNER})
DEFAULT_STAGES: Mapping[str, registry.Stage] = registry.Derived(
    lambda: {stage.name: stage for stage in registry.maneuver_stages()})
#: Numbers of parallel learners (envs) compared
SETTINGS: tuple[int, ...] = (32, 1)
DEFAULT_SEEDS = 3
DEFAULT_EPOCHS = 4.0
UPDATES_PER_EPOCH = 1000
#: Log points per epoch
POINTS_PER_EPOCH = 50
RUN_FILE = "run.json"
DONE_FILE = "done.json"
TB_LOG_NAME = "tensorboard"
#: Settings of a run that must match for a finished run to be reused
RUN_KEYS: tuple[str, ...] = ("stage", "n_envs", "seed", "profile", "env_id", "env_config", "hyperparams", "vec_env",
                             "updates", "updates_per_epoch", "log_interval", "handover")
#: Updates per second measured on the 2-core machine under load (module docstring): (stage kind, n_envs)
MEASURED_UPDATES_PER_SECOND: dict[tuple[str, int], float] = {
    ("lane_keeping", 32): 16.5, ("lane_keeping", 1): 72.0,
    ("lane_change", 32): 15.1, ("lane_change", 1): 70.0,
    ("flat", 32): 11.9, ("flat", 1): 64.0,
}
#: Seconds to build one run's learners and envs (measured: 1 s with 1 env, 3.5 s with 32)
BUILD_SECONDS = 3.0
#: Epoch grid points of the IQM curves (each point is one stratified bootstrap over the seeds)
IQM_POINTS = 51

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
def resolve_handover(stage: str, handover_policy: str | os.PathLike | None) -> tuple[str | None, str | None]:
    """The ``handover_policy`` env config of a stage and what it means.

    :param stage: the stage
    :param handover_policy: a run folder with ``lane_keeping_<lane>/``, or ``None`` (shipped networks, else the
        stand-in controller, as the lane-change envs do)
    :return: the config value (an absolute path or ``None``) and its description; ``(None, None)`` for a stage
        without hand-over
    :raises FileNotFoundError: if the run folder has no ``lane_keeping_<lane>/``
    """
    if not registry.STAGES[stage].changes_lane:
        return None, None

    needed = registry.STAGES[stage].handover
    if handover_policy is not None:
        folder = Path(handover_policy).resolve()
        if not (folder / needed).is_dir():
            raise FileNotFoundError(f"hand-over run folder {folder} has no {needed}/ (the {stage} hand-over needs it)")
        return str(folder), f"trained networks {folder / needed}"
    shipped = pretrained_folder() / needed
    if shipped.is_dir():
        return None, f"shipped networks {shipped}"
    return None, "stand-in LaneKeepingController (no shipped networks)"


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
        "env_config": full_env_config, "hyperparams": config.hyperparams, "vec_env": layout,
        "n_steps": int(config.hyperparams.get("n_steps", 10)), "epochs": epochs, "updates": updates,
        "updates_per_epoch": updates_per_epoch, "log_interval": max(1, round(updates_per_epoch / POINTS_PER_EPOCH)),
        "handover": handover,
    }


def _comparable(settings: dict[str, Any]) -> dict[str, Any]:
    """The settings that must match for a finished run to be reused, as JSON would give them back."""
    return json.loads(json.dumps({key: settings.get(key) for key in RUN_KEYS}))


def train_run(settings: dict[str, Any], folder: str | os.PathLike, progress: bool = False) -> dict[str, Any]:
    """Train one run from scratch and write its files (``run.json`` first, ``done.json`` last); a Ray task of
    :func:`run_curves` on Ray.

    :param settings: the run's settings (see :func:`run_curves`)
    :param folder: the run's folder (a previous partial run in it is deleted)
    :param progress: SB3's progress bar
    :return: the content of ``done.json``
    """
    # deferred: torch and SB3 only where a run trains (reading curves, as the report does, needs neither)
    from hrl_highway.agents.maneuver_a2c import ManeuverA2C

    folder = Path(folder)
    if folder.exists():
        shutil.rmtree(folder)
    write_atomic(folder / RUN_FILE, json.dumps(settings, indent=2) + "\n")
    started = time.time()
    model = ManeuverA2C(settings["env_id"], n_envs=settings["n_envs"], vec_env=settings["vec_env"],
                        env_kwargs={"config": dict(settings["env_config"])}, seed=settings["seed"],
                        tensorboard_log=str(folder), **settings["hyperparams"])
    built = time.time()
    try:
        model.learn(settings["updates"] * settings["n_envs"] * model.n_steps, log_interval=settings["log_interval"],
                    tb_log_name=TB_LOG_NAME, progress_bar=progress)
    finally:
        model.get_env().close()
    finished = time.time()
    record = {
        "env_steps": int(model.num_timesteps),
        "updates": int(model.num_timesteps // (settings["n_envs"] * model.n_steps)),
        "build_seconds": round(built - started, 2),
        "train_seconds": round(finished - built, 2),
        "updates_per_second": round(settings["updates"] / max(finished - built, 1e-9), 2),
        "env_steps_per_second": round(model.num_timesteps / max(finished - built, 1e-9), 1),
    }
    write_atomic(folder / DONE_FILE, json.dumps(record, indent=2) + "\n")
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
    :param progress: SB3's progress bar during each run
    :param log: where to write one line per run (``None``: nowhere)
    :param executor: where the runs train, entered by the caller (``None``: serially, in this process); on Ray
        the progress bars are off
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
        if (folder / DONE_FILE).is_file():
            recorded = _comparable(json.loads((folder / RUN_FILE).read_text()))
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
        calls = [(run, absolute(folder) if on_ray else folder, progress and not on_ray) for run, folder in missing]
        dones = executor.map(train_run, calls, on_start=started, on_result=finished)
        trained_runs = {folder: done for (_, folder), done in zip(missing, dones, strict=True)}
        for run, folder in planned:
            trained = folder in trained_runs
            done = trained_runs[folder] if trained else json.loads((folder / DONE_FILE).read_text())
            records.append({**run, "folder": str(folder), "trained": trained, **done})
    return records


# ---------------------------------------------------------------------- loading
@dataclass(frozen=True)
class RunCurves:
    """The curves of one finished run.

    :param stage: the stage
    :param n_envs: the number of parallel learners
    :param seed: the seed
    :param series: role -> array of shape ``(points, 2)``: (epoch, ``<role>/ep_rew_mean``), by epoch
    :param info: the run's ``run.json`` (settings) merged with its ``done.json`` (timings)
    """

    stage: str
    n_envs: int
    seed: int
    series: dict[str, np.ndarray]
    info: dict[str, Any] = field(default_factory=dict)


def read_scalars(folder: Path, tag: str) -> np.ndarray:
    """Every value of a scalar tag in the TensorBoard event files under a folder.

    :param folder: searched recursively for ``events.out.tfevents.*``
    :param tag: the scalar tag
    :return: shape ``(points, 2)``: (step, value), sorted by step (the last value of a repeated step kept)
    """
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    points: dict[int, float] = {}
    for file in sorted(Path(folder).rglob("events.out.tfevents.*")):
        accumulator = EventAccumulator(str(file), size_guidance={"scalars": 0})
        accumulator.Reload()
        if tag in accumulator.Tags()["scalars"]:
            points.update({event.step: event.value for event in accumulator.Scalars(tag)})
    return np.array(sorted(points.items()), dtype=float).reshape(-1, 2)


def load_curves(folder: str | os.PathLike, include_unfinished: bool = False) -> list[RunCurves]:
    """Read the curves of the runs of an experiment folder from their TensorBoard logs.

    :param folder: the experiment folder (``<folder>/<stage>/n<envs>_seed<seed>/``)
    :param include_unfinished: also read runs without ``done.json`` (interrupted or still training)
    :return: one :class:`RunCurves` per run, ordered by stage, learners (most first) and seed; the TensorBoard step
        (env steps) is converted to epochs with the run's ``n_envs``, ``n_steps`` and ``updates_per_epoch``
    """
    runs = []
    for settings_file in Path(folder).glob(f"*/n*_seed*/{RUN_FILE}"):
        run_dir = settings_file.parent
        done = run_dir / DONE_FILE
        if not done.is_file() and not include_unfinished:
            continue
        info = json.loads(settings_file.read_text())
        if done.is_file():
            info.update(json.loads(done.read_text()))
        steps_per_epoch = info["n_envs"] * info["n_steps"] * info["updates_per_epoch"]
        series = {}
        for role, tag in TAGS.items():
            points = read_scalars(run_dir, tag)
            points[:, 0] /= steps_per_epoch
            series[role] = points
        runs.append(RunCurves(info["stage"], info["n_envs"], info["seed"], series, info))
    order = {stage: index for index, stage in enumerate(CURVE_STAGES)}
    return sorted(runs, key=lambda run: (order.get(run.stage, len(order)), run.stage, -run.n_envs, run.seed))


# ---------------------------------------------------------------------- aggregation
@dataclass
class NetworkCurves:
    """The curves of one network (stage x role), every setting on one epoch grid, normalised.

    :param stage: the stage
    :param role: ``"lateral"`` or ``"longitudinal"``
    :param grid: the epochs
    :param mean: n_envs -> mean over the seeds of the raw reward on the grid (NaN where no run has a value)
    :param half_width: n_envs -> 95 % t-interval half-width (NaN where fewer than two runs have a value)
    :param seeds: n_envs -> number of runs
    :param low: the smallest mean over both settings (normalised to 0)
    :param high: the largest (normalised to 1)
    :param handover: the lane-change hand-over the runs used (``None`` without one)
    """

    stage: str
    role: str
    grid: np.ndarray
    mean: dict[int, np.ndarray]
    half_width: dict[int, np.ndarray]
    seeds: dict[int, int]
    low: float
    high: float
    handover: str | None = None

    @property
    def span(self) -> float:
        """``high - low`` (1 when they coincide or there is no data)."""
        span = self.high - self.low
        return span if np.isfinite(span) and span > 1e-12 else 1.0

    def normalised(self, n_envs: int) -> tuple[np.ndarray, np.ndarray]:
        """
        :param n_envs: the setting
        :return: normalised mean and half-width on the grid
        """
        return (self.mean[n_envs] - self.low) / self.span, self.half_width[n_envs] / self.span

    def final(self, n_envs: int) -> tuple[float, float, float]:
        """
        :param n_envs: the setting
        :return: normalised mean and half-width at the last grid point that has a mean, and the raw mean there
        """
        mean, half = self.normalised(n_envs)
        valid = np.flatnonzero(~np.isnan(mean))
        if valid.size == 0:
            return math.nan, math.nan, math.nan
        last = valid[-1]
        return float(mean[last]), float(half[last]), float(self.mean[n_envs][last])


def on_grid(points: np.ndarray, grid: np.ndarray) -> np.ndarray:
    """A series linearly interpolated onto a grid, NaN outside its own epochs (no extrapolation).

    :param points: shape ``(k, 2)``: (epoch, value)
    :param grid: the epochs
    :return: the values on the grid
    """
    if len(points) == 0:
        return np.full(grid.shape, np.nan)
    values = np.interp(grid, points[:, 0], points[:, 1])
    tolerance = 1e-9 * max(1.0, float(grid[-1]))
    outside = (grid < points[0, 0] - tolerance) | (grid > points[-1, 0] + tolerance)
    return np.where(outside, np.nan, values)


def aggregate(curves: Sequence[RunCurves], points: int = 201) -> list[NetworkCurves]:
    """Group the runs by network and setting, interpolate onto a common grid, average and normalise.

    :param curves: runs, as :func:`load_curves` returns them
    :param points: grid points per network, from the earliest to the latest logged epoch of its runs
    :return: one :class:`NetworkCurves` per stage and role, in the order of the runs
    """
    networks = []
    stages = list(dict.fromkeys(run.stage for run in curves))
    for stage in stages:
        runs = [run for run in curves if run.stage == stage]
        settings = sorted({run.n_envs for run in runs}, reverse=True)
        handover = next((run.info.get("handover") for run in runs if run.info.get("handover")), None)
        for role in ROLES:
            series = [run.series[role] for run in runs if len(run.series[role])]
            if series:
                grid = np.linspace(min(s[0, 0] for s in series), max(s[-1, 0] for s in series), points)
            else:
                grid = np.zeros(1)
            mean, half_width, seeds = {}, {}, {}
            for n_envs in settings:
                group = [run for run in runs if run.n_envs == n_envs]
                values = np.array([on_grid(run.series[role], grid) for run in group])
                mean[n_envs], half_width[n_envs], _ = mean_and_interval(values, axis=0)
                seeds[n_envs] = len(group)
            every_mean = np.concatenate(list(mean.values()))
            has_data = bool(np.any(~np.isnan(every_mean)))
            low = float(np.nanmin(every_mean)) if has_data else 0.0
            high = float(np.nanmax(every_mean)) if has_data else 1.0
            networks.append(NetworkCurves(stage, role, grid, mean, half_width, seeds, low, high, handover))
    return networks


@dataclass
class IQMCurve:
    """The interquartile mean over seeds (and networks) of the normalised reward, with its 95 % stratified
    bootstrap interval (:func:`hrl_highway.stats.iqm_and_interval`), per setting.

    :param label: the network (``"lane_keeping_left lateral (SP-Net)"``) or the networks aggregated
        (``"all SP-Nets (lateral)"``)
    :param role: the role of the networks
    :param grid: the epochs
    :param iqm: n_envs -> IQM on the grid (NaN where a run has no value)
    :param low: n_envs -> lower end of the interval (NaN with fewer than two seeds)
    :param high: n_envs -> upper end
    :param seeds: n_envs -> seeds per network
    :param networks: networks aggregated (the bootstrap's tasks)
    """

    label: str
    role: str
    grid: np.ndarray
    iqm: dict[int, np.ndarray]
    low: dict[int, np.ndarray]
    high: dict[int, np.ndarray]
    seeds: dict[int, int]
    networks: int = 1


def network_label(stage: str, role: str) -> str:
    """
    :param stage: the stage
    :param role: the role
    :return: e.g. ``"lane_keeping_left lateral (SP-Net)"``
    """
    return f"{stage} {role} ({NETWORK_NAMES[role]})"


def iqm_curves(curves: Sequence[RunCurves], points: int = IQM_POINTS, reps: int = BOOTSTRAP_REPS,
               seed: int = 0) -> list[IQMCurve]:
    """The IQM curves of every network, and of all networks of each role together when there are several.

    Each network's runs are normalised as in :func:`aggregate` (0 and 1: the worst and best seed-mean of that
    network), put on ``points`` epochs from its earliest to its latest logged epoch, and the IQM over the seeds
    is taken at every epoch. The aggregate of a role takes every network of that role as one task of rliable's
    stratified bootstrap (seeds resampled within each network), on the epochs that all of them span, with the
    seeds that every one of them has.

    :param curves: runs, as :func:`load_curves` returns them
    :param points: epochs per curve
    :param reps: bootstrap replications
    :param seed: seed of the bootstrap
    :return: the networks' curves in the order of :func:`aggregate`, then one aggregate per role
    :raises hrl_highway.extras.MissingExtraError: without rliable (the ``stats`` extra)
    """
    networks = aggregate(curves)
    result: list[IQMCurve] = []
    normalised: dict[tuple[str, str, int], dict[int, np.ndarray]] = {}  # (stage, role, n_envs) -> seed -> series
    for network in networks:
        runs = [run for run in curves if run.stage == network.stage and len(run.series[network.role])]
        if not runs:
            continue
        grid = np.linspace(min(r.series[network.role][0, 0] for r in runs),
                           max(r.series[network.role][-1, 0] for r in runs), points)
        iqm, low, high, seeds = {}, {}, {}, {}
        for n_envs in network.mean:
            group = {run.seed: run.series[network.role] for run in runs if run.n_envs == n_envs}
            series = {s: np.column_stack([p[:, 0], (p[:, 1] - network.low) / network.span]) for s, p in group.items()}
            normalised[(network.stage, network.role, n_envs)] = series
            values = np.array([on_grid(points_, grid) for points_ in series.values()])[:, None, :]
            iqm[n_envs], low[n_envs], high[n_envs] = iqm_and_interval(values, reps=reps, seed=seed)
            seeds[n_envs] = len(series)
        result.append(IQMCurve(network_label(network.stage, network.role), network.role, grid, iqm, low, high, seeds))
    for role in ROLES:
        stages = list(dict.fromkeys(stage for stage, r, _ in normalised if r == role))
        if len(stages) < 2:
            continue
        members = {}  # n_envs -> (each network's series by seed, the seeds every network has)
        for n_envs in sorted({n for _, r, n in normalised if r == role}, reverse=True):
            groups = [normalised.get((stage, role, n_envs), {}) for stage in stages]
            common = sorted(set.intersection(*(set(group) for group in groups)))
            if common:
                members[n_envs] = (groups, common)
        spans = [(group[s][0, 0], group[s][-1, 0]) for groups, common in members.values() for group in groups
                 for s in common]
        if not spans or max(a for a, _ in spans) > min(b for _, b in spans):
            continue
        grid = np.linspace(max(a for a, _ in spans), min(b for _, b in spans), points)
        iqm, low, high, seeds = {}, {}, {}, {}
        for n_envs, (groups, common) in members.items():
            values = np.array([[on_grid(group[s], grid) for group in groups] for s in common])
            iqm[n_envs], low[n_envs], high[n_envs] = iqm_and_interval(values, reps=reps, seed=seed)
            seeds[n_envs] = len(common)
        result.append(IQMCurve(f"all {NETWORK_NAMES[role]}s ({role})", role, grid, iqm, low, high, seeds,
                               networks=len(stages)))
    return result


# ---------------------------------------------------------------------- plotting and table
def setting_label(n_envs: int) -> str:
    """
    :param n_envs: the number of parallel learners
    :return: e.g. ``"32 learners"``, ``"1 learner"``
    """
    return f"{n_envs} learner{'s' if n_envs != 1 else ''}"


def plot_curves(curves: Sequence[RunCurves], path: str | os.PathLike, dpi: int = 100):
    """Plot every network's normalised reward against the epoch, mean and 95 % interval per setting, as a PNG.

    One row per stage, one column per role (lateral SP-Net, longitudinal AP-Net); each subplot has one mean line
    and shaded interval per number of learners (the y axis shows at most [-0.5, 1.5]). The figure is ``10 x 2.8 * rows`` inches at ``dpi``; the file is
    written under a temporary name and renamed.

    :param curves: runs, as :func:`load_curves` returns them
    :param path: the PNG file
    :param dpi: resolution
    :return: the matplotlib ``Figure`` (with an Agg canvas; no pyplot state)
    """
    networks = aggregate(curves)
    stages = list(dict.fromkeys(network.stage for network in networks))
    figure, axes = _figure(max(len(stages), 1), dpi)
    colours, epoch_label = _colours(curves), _epoch_label(curves)
    for network in networks:
        ax = axes[stages.index(network.stage)][ROLES.index(network.role)]
        lows, highs = [0.0], [1.0]
        for n_envs in network.mean:
            mean, half = network.normalised(n_envs)
            _band(ax, network.grid, mean, mean - half, mean + half, colours[n_envs],
                  f"{setting_label(n_envs)} ({_seeds(network.seeds[n_envs])})", lows, highs)
        _decorate(ax, f"{network.stage.replace('_', ' ')}: {network.role} ({NETWORK_NAMES[network.role]})",
                  epoch_label, lows, highs)
        ax.text(0.01, 0.98, f"0 = {network.low:.3g}, 1 = {network.high:.3g}"
                + (f"\nhand-over: {network.handover.split(' (')[0]}" if network.handover else ""),
                transform=ax.transAxes, fontsize=7, va="top", ha="left", color="0.3")
    figure.suptitle("Training curves: normalised ep_rew_mean, mean and 95 % t-interval over seeds", fontsize=11)
    _save(figure, path, dpi)
    return figure


def plot_iqm_curves(curves: Sequence[RunCurves], path: str | os.PathLike, dpi: int = 100,
                    reps: int = BOOTSTRAP_REPS, seed: int = 0, iqms: Sequence[IQMCurve] | None = None):
    """Plot the IQM curves of :func:`iqm_curves` as a PNG, laid out as :func:`plot_curves` (one row per stage,
    one column per role) with a last row for all networks of each role together.

    :param curves: runs, as :func:`load_curves` returns them
    :param path: the PNG file
    :param dpi: resolution
    :param reps: bootstrap replications
    :param seed: seed of the bootstrap
    :param iqms: the IQM curves of ``curves`` if already computed (``None``: :func:`iqm_curves` with ``reps``
        and ``seed``)
    :return: the matplotlib ``Figure``
    :raises hrl_highway.extras.MissingExtraError: without rliable (the ``stats`` extra)
    """
    iqms = iqm_curves(curves, reps=reps, seed=seed) if iqms is None else iqms
    rows = list(dict.fromkeys(curve.label.rsplit(" ", 2)[0] if curve.networks == 1 else "all" for curve in iqms))
    figure, axes = _figure(max(len(rows), 1), dpi)
    colours, epoch_label = _colours(curves), _epoch_label(curves)
    for curve in iqms:
        row = rows.index(curve.label.rsplit(" ", 2)[0] if curve.networks == 1 else "all")
        ax = axes[row][ROLES.index(curve.role)]
        lows, highs = [0.0], [1.0]
        for n_envs, iqm in curve.iqm.items():
            _band(ax, curve.grid, iqm, curve.low[n_envs], curve.high[n_envs], colours[n_envs],
                  f"{setting_label(n_envs)} ({_seeds(curve.seeds[n_envs])})", lows, highs)
        title = curve.label.replace("_", " ") if curve.networks == 1 else f"{curve.label}, {curve.networks} networks"
        _decorate(ax, title, epoch_label, lows, highs)
    figure.suptitle("Training curves: normalised ep_rew_mean, IQM and 95 % stratified bootstrap CI over seeds "
                    "(rliable)", fontsize=11)
    _save(figure, path, dpi)
    return figure


def _figure(rows: int, dpi: int):
    """A ``10 x 2.8 * rows`` inch figure with an Agg canvas (no pyplot state) and its ``rows x 2`` axes."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    figure = Figure(figsize=(10.0, 2.8 * rows), dpi=dpi)
    FigureCanvasAgg(figure)
    return figure, figure.subplots(rows, len(ROLES), squeeze=False)


def _colours(curves: Sequence[RunCurves]) -> dict[int, str]:
    settings = sorted({run.n_envs for run in curves}, reverse=True)
    return {n_envs: f"C{index}" for index, n_envs in enumerate(settings)}


def _epoch_label(curves: Sequence[RunCurves]) -> str:
    updates = sorted({run.info.get("updates_per_epoch", UPDATES_PER_EPOCH) for run in curves}) or [UPDATES_PER_EPOCH]
    return f"epoch ({'/'.join(str(n) for n in updates)} updates)"


def _seeds(count: int) -> str:
    return f"{count} seed{'s' if count != 1 else ''}"


def _band(ax, grid: np.ndarray, centre: np.ndarray, low: np.ndarray, high: np.ndarray, colour: str, label: str,
          lows: list[float], highs: list[float]) -> None:
    """One setting's line and shaded interval; the interval's finite ends are added to ``lows`` and ``highs``."""
    ax.plot(grid, centre, color=colour, linewidth=1.5, label=label)
    ax.fill_between(grid, low, high, color=colour, alpha=0.25, linewidth=0)
    shown = ~np.isnan(centre)
    lows.extend(np.where(np.isnan(low), centre, low)[shown])
    highs.extend(np.where(np.isnan(high), centre, high)[shown])


def _decorate(ax, title: str, epoch_label: str, lows: list[float], highs: list[float]) -> None:
    # the centres lie in [0, 1]; intervals of a few seeds can be far wider, so the axis stops at [-0.5, 1.5]
    ax.set_ylim(max(-0.5, min(lows)) - 0.05, min(1.5, max(highs)) + 0.05)
    ax.set_title(title, fontsize=10)
    ax.set_xlabel(epoch_label, fontsize=9)
    ax.set_ylabel("normalised reward", fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="best")


def _save(figure, path: str | os.PathLike, dpi: int) -> None:
    """Lay the figure out and write it as a PNG, under a temporary name renamed when complete."""
    figure.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.{os.getpid()}.tmp.png")
    figure.savefig(tmp, dpi=dpi)
    os.replace(tmp, path)


def final_table(curves: Sequence[RunCurves]) -> str:
    """A fixed-width table of every network's final normalised reward per setting (mean +- half-width).

    :param curves: runs, as :func:`load_curves` returns them
    :return: the table; a column per setting, the raw final mean in brackets
    """
    networks = aggregate(curves)
    settings = sorted({run.n_envs for run in curves}, reverse=True)
    rows = []
    for network in networks:
        cells = [network_label(network.stage, network.role), f"{network.grid[-1]:.2f}"]
        for n_envs in settings:
            if n_envs not in network.mean:
                cells.append("-")
                continue
            mean, half, raw = network.final(n_envs)
            if math.isnan(mean):
                cells.append("-")
            elif math.isnan(half):  # a single seed: no interval
                cells.append(f"{mean:.2f} [{raw:.1f}]")
            else:
                cells.append(f"{mean:.2f} ± {half:.2f} [{raw:.1f}]")
        rows.append(cells)
    return _table(settings, rows)


def final_iqm_table(curves: Sequence[RunCurves], reps: int = BOOTSTRAP_REPS, seed: int = 0,
                    iqms: Sequence[IQMCurve] | None = None) -> str:
    """A fixed-width table of every network's final normalised IQM per setting, with its 95 % stratified
    bootstrap interval, and of all networks of each role together.

    :param curves: runs, as :func:`load_curves` returns them
    :param reps: bootstrap replications
    :param seed: seed of the bootstrap
    :param iqms: the IQM curves of ``curves`` if already computed (``None``: :func:`iqm_curves`)
    :return: the table; a column per setting, ``IQM [low, high]`` at the last epoch with a value
    :raises hrl_highway.extras.MissingExtraError: without rliable (the ``stats`` extra)
    """
    settings = sorted({run.n_envs for run in curves}, reverse=True)
    rows = []
    for curve in iqm_curves(curves, reps=reps, seed=seed) if iqms is None else iqms:
        cells = [curve.label, f"{curve.grid[-1]:.2f}"]
        for n_envs in settings:
            iqm = curve.iqm.get(n_envs)
            valid = np.flatnonzero(~np.isnan(iqm)) if iqm is not None else np.zeros(0, int)
            if valid.size == 0:
                cells.append("-")
                continue
            last = valid[-1]
            low, high = curve.low[n_envs][last], curve.high[n_envs][last]
            cells.append(f"{iqm[last]:.2f}" if math.isnan(low) else f"{iqm[last]:.2f} [{low:.2f}, {high:.2f}]")
        rows.append(cells)
    return _table(settings, rows)


def _table(settings: Sequence[int], rows: list[list[str]]) -> str:
    """Rows of ``network, epoch, one cell per setting`` under their header, the first column left-aligned."""
    return layout_table([["network", "epoch"] + [setting_label(n_envs) for n_envs in settings]] + rows)


# ---------------------------------------------------------------------- command line
def iqm_figure_path(figure: str | os.PathLike) -> Path:
    """
    :param figure: the t-interval figure, e.g. ``runs/curves/curves.png``
    :return: the IQM figure beside it, ``runs/curves/curves_iqm.png``
    """
    figure = Path(figure)
    return figure.with_name(f"{figure.stem}_iqm{figure.suffix or '.png'}")


def _curves_command(args: argparse.Namespace) -> int:
    seeds = list(range(args.seeds))
    with_iqm = available("rliable.library")
    if not with_iqm:  # told before the hour of training, not after it
        print(f"curves: rliable is not installed ({install_hint('stats')}): the IQM figure and table are left out")
    with executor_from_args(args) as executor:
        run_curves(args.out, stages=args.stages, seeds=seeds, epochs=args.epochs, settings=args.learners,
                   profile=args.profile, updates_per_epoch=args.updates_per_epoch,
                   handover_policy=args.handover_policy, progress=not args.no_progress, executor=executor)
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
