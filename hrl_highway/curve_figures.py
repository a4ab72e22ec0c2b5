"""The training curves read back from the runs' TensorBoard logs, aggregated, plotted and tabulated.

:mod:`hrl_highway.curves` trains the runs (``hrl-highway curves``); this module reads what they logged and shows
it, for that command and for the report (:mod:`hrl_highway.report`), with neither torch nor SB3:

- :func:`load_curves` reads every finished run of an experiment folder, ``<out>/<stage>/n<envs>_seed<seed>/``:
  its ``run.json`` (settings) merged with its ``done.json`` (timings) as :attr:`RunCurves.info`, and the
  ``lateral/ep_rew_mean`` and ``longitudinal/ep_rew_mean`` series (:data:`TAGS`) of every TensorBoard event file
  under the run's folder (:func:`read_scalars`), their step (env steps) converted to epochs;
- :func:`aggregate` puts each network's runs on one epoch grid and normalises them (:class:`NetworkCurves`),
  :func:`iqm_curves` takes their interquartile means (:class:`IQMCurve`);
- :func:`plot_curves` and :func:`final_table` show the mean and its t-interval over the seeds (``curves.png``),
  :func:`plot_iqm_curves` and :func:`final_iqm_table` the IQM (``curves_iqm.png``, :func:`iqm_figure_path`).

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
aggregate of the rliable paper's sample-efficiency curves.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hrl_highway.envs import registry
from hrl_highway.run_folder import DONE, read_json, temporary_name
from hrl_highway.stats import BOOTSTRAP_REPS, iqm_and_interval, mean_and_interval
from hrl_highway.tables import layout_table

#: Learner roles and the paper's names of their policy networks
ROLES: tuple[str, ...] = registry.ROLES
NETWORK_NAMES: dict[str, str] = {"lateral": "SP-Net", "longitudinal": "AP-Net"}
#: TensorBoard tag of each role's episode return (logged by ``ManeuverA2C.dump_logs``)
TAGS: dict[str, str] = {role: f"{role}/ep_rew_mean" for role in ROLES}
#: Stages this experiment can train (every ManeuverA2C stage); the master is left out (:mod:`hrl_highway.curves`)
CURVE_STAGES: Mapping[str, registry.Stage] = registry.Derived(lambda: {
    stage.name: stage for stage in (*registry.maneuver_stages(), *registry.STAGES.values())
    if stage.learner == registry.MANEUVER_LEARNER})
UPDATES_PER_EPOCH = 1000
RUN_FILE = "run.json"
#: Epoch grid points of the IQM curves (each point is one stratified bootstrap over the seeds)
IQM_POINTS = 51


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
        done = run_dir / DONE
        if not done.is_file() and not include_unfinished:
            continue
        info = read_json(settings_file)
        if done.is_file():
            info.update(read_json(done))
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


def iqm_figure_path(figure: str | os.PathLike) -> Path:
    """
    :param figure: the t-interval figure, e.g. ``runs/curves/curves.png``
    :return: the IQM figure beside it, ``runs/curves/curves_iqm.png``
    """
    figure = Path(figure)
    return figure.with_name(f"{figure.stem}_iqm{figure.suffix or '.png'}")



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
    tmp = temporary_name(path, ".png")  # matplotlib picks the format by the suffix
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

