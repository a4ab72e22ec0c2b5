"""The figures of the reproduction (PNG, matplotlib), drawn from the evaluator's files.

- :func:`plot_timeline`: one driving task against time: the master's choice, the front-wheel angle, the
  speed with the lane's limits, and the gaps to and speeds of the four surrounding cars (``traces.csv``);
- :func:`plot_hrl_vs_flat`: box plots of the total reward and the driving time of H-RL and the flat baseline
  over the same tasks (``tasks.csv``), and a typical trajectory of each (``traces.csv``);
- :func:`plot_noise`: normalised reward of each maneuver and of H-RL against the noise scale M (``noise.csv``).

The training curves (32 learners vs 1) are drawn by :mod:`hrl_highway.curve_figures`.
"""

from __future__ import annotations

import csv
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from hrl_highway.envs import registry
from hrl_highway.envs.highway import TwoLaneHighwayEnv

#: the maneuver a trace row's driving stage belongs to (the master's choice)
MANEUVER_OF_STAGE = registry.Derived(
    lambda: {stage.name: stage.maneuver for stage in registry.maneuver_stages()})
MANEUVER_NAMES = registry.MANEUVER_LABELS
#: the lane limits [km/h] drawn behind the speed: the world's defaults (the paper's)
LANE_LIMITS_KMH = {lane: tuple(limits) for lane, limits in TwoLaneHighwayEnv.default_config()["speed_limits"].items()}
#: the figures' name of each network of the noise sensitivity: the maneuvers and the master
NETWORK_LABELS = registry.Derived(
    lambda: {stage.name: stage.label for stage in (*registry.maneuver_stages(), registry.option_stage())})
#: the paper's two driving-task policies, H-RL and the flat baseline, and how the figures show them
COMPARED = (registry.HIERARCHY_POLICY, registry.BASELINE_POLICY)
POLICY_COLORS = dict(zip(COMPARED, ("tab:blue", "tab:orange"), strict=True))


def read_csv(path: str | Path) -> list[dict[str, Any]]:
    """Rows of an evaluator CSV file, numbers as floats, ``True``/``False`` as bools, the rest as strings."""

    def convert(value: str) -> Any:
        if value in ("True", "False"):
            return value == "True"
        try:
            return float(value)
        except ValueError:
            return value

    with open(path, newline="") as file:
        return [{key: convert(value) for key, value in row.items()} for row in csv.DictReader(file)]


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.tmp.png")
    fig.savefig(tmp, dpi=110, bbox_inches="tight")
    tmp.replace(path)
    return path


def select_trace(traces: list[dict[str, Any]], policy: str, protocol: str, task: float = 0) -> list[dict[str, Any]]:
    """The rows of one task's trace, in time order.

    :raises ValueError: the trace is not in ``traces``
    """
    rows = [r for r in traces if r["policy"] == policy and r["protocol"] == protocol and r["task"] == task]
    if not rows:
        raise ValueError(f"no trace of {policy} task {task:g} under the {protocol} protocol in the traces "
                         "(hrl-highway eval keeps the first task of each policy and protocol)")
    return sorted(rows, key=lambda r: r["t_s"])


def plot_timeline(traces: list[dict[str, Any]], path: str | Path, policy: str = registry.HIERARCHY_POLICY, protocol: str = "paper"):
    """The paper's simulation figure for the first task of ``policy`` under ``protocol``.

    :param traces: rows of ``traces.csv`` (:func:`read_csv`)
    :param path: the PNG to write
    :return: the matplotlib figure (closed after saving, kept for inspection)
    """
    plt = _pyplot()
    rows = select_trace(traces, policy, protocol)
    t = np.array([r["t_s"] for r in rows])
    fig, axes = plt.subplots(5, 1, figsize=(10, 11), sharex=True)
    ax = axes[0]
    if policy == registry.HIERARCHY_POLICY:
        choice = np.array([MANEUVER_OF_STAGE[r["maneuver"]] for r in rows])
        ax.step(t, choice, where="post", color="k")
        ax.set_yticks(range(len(MANEUVER_NAMES)), MANEUVER_NAMES)
        ax.set_ylim(-0.5, 2.5)
        ax.set_title("master choice (maneuver driving)")
    else:
        ax.text(0.5, 0.5, "flat policy: no maneuvers", ha="center", va="center", transform=ax.transAxes)
        ax.set_yticks([])
    lane = np.array([0.0 if r["lane"] == "left" else 1.0 for r in rows])
    twin = ax.twinx()
    twin.fill_between(t, 0, 1 - lane, step="post", color="tab:green", alpha=0.15, label="in the high-speed lane")
    twin.set_ylim(0, 1)
    twin.set_yticks([])
    twin.legend(loc="upper right", fontsize=8)
    axes[1].plot(t, [r["delta"] for r in rows], color="tab:purple")
    axes[1].set_ylabel("front-wheel angle [deg]")
    speed = np.array([r["V"] for r in rows])
    axes[2].plot(t, speed, color="k", label="ego")
    for name, color in (("left", "tab:green"), ("right", "tab:gray")):
        low, high = LANE_LIMITS_KMH[name]
        in_lane = np.array([r["lane"] == name for r in rows])
        axes[2].fill_between(t, low, high, where=in_lane, step="post", color=color, alpha=0.2,
                             label=f"{name} lane limits")
    axes[2].set_ylabel("speed [km/h]")
    axes[2].legend(loc="lower right", fontsize=8)
    labels = {"LF": "left front", "LB": "left behind", "RF": "right front", "RB": "right behind"}
    for key, label in labels.items():
        axes[3].plot(t, [r[f"D_{key}"] for r in rows], label=label)
        axes[4].plot(t, [r[f"V_{key}"] for r in rows], label=label)
    axes[3].set_ylabel("gap to car [m]")
    axes[4].set_ylabel("speed of car [km/h]")
    axes[3].legend(loc="upper right", fontsize=8, ncol=4)
    axes[4].set_xlabel("time [s]")
    fig.suptitle(f"{'H-RL' if policy == registry.HIERARCHY_POLICY else 'flat baseline'}, {protocol} protocol, task 0")
    _save(fig, path)
    plt.close(fig)
    return fig


def plot_hrl_vs_flat(tasks: list[dict[str, Any]], traces: list[dict[str, Any]], path: str | Path,
                     protocol: str = "paper"):
    """Box plots of the total reward and the driving time (tasks that reached the destination) of H-RL and
    flat under ``protocol``, and the trajectory of each one's first task.

    :param tasks: rows of ``tasks.csv``
    :param traces: rows of ``traces.csv``
    :param path: the PNG to write
    :return: the matplotlib figure
    """
    plt = _pyplot()
    policies = [p for p in COMPARED if any(r["policy"] == p and r["protocol"] == protocol for r in tasks)]
    if not policies:
        raise ValueError(f"no task of the {protocol} protocol in the tasks")
    names = dict(zip(COMPARED, ("H-RL", registry.BASELINE_POLICY), strict=True))
    fig = plt.figure(figsize=(12, 7))
    grid = fig.add_gridspec(2, 2, height_ratios=(1.2, 1))
    for column, (key, label, only_reached) in enumerate((("total_reward", "total reward", False),
                                                         ("driving_time_s", "driving time [s] (reached)", True))):
        ax = fig.add_subplot(grid[0, column])
        data = [[r[key] for r in tasks if r["policy"] == p and r["protocol"] == protocol
                 and (r["reached_destination"] or not only_reached)] for p in policies]
        ax.boxplot(data, tick_labels=[f"{names[p]} (n={len(d)})" for p, d in zip(policies, data, strict=True)])
        ax.set_ylabel(label)
    ax = fig.add_subplot(grid[1, :])
    for policy in policies:
        try:
            rows = select_trace(traces, policy, protocol)
        except ValueError:
            continue
        ax.plot([r["x_m"] - rows[0]["x_m"] for r in rows], [r["y_m"] for r in rows], color=POLICY_COLORS[policy],
                label=f"{names[policy]}: {rows[-1]['t_s']:.1f} s, mean {np.mean([r['V'] for r in rows]):.0f} km/h")
    for y in (0.0, 3.75, 7.5):  # road edges and middle line (lane width 3.75 m)
        ax.axhline(y - 1.875, color="0.6", lw=0.8, ls="--" if y == 3.75 else "-")
    ax.invert_yaxis()  # the left lane on top, as seen driving to the right
    ax.set_xlabel("distance from the start [m]")
    ax.set_ylabel("lateral position [m]")
    ax.legend(loc="lower right", fontsize=8)
    ax.set_title("trajectory of task 0")
    fig.suptitle(f"H-RL vs flat baseline, {protocol} protocol")
    _save(fig, path)
    plt.close(fig)
    return fig


def plot_noise(noise: list[dict[str, Any]], path: str | Path, networks: Sequence[str] | None = None):
    """Normalised reward (1 = without noise) against M, mean and 95 % interval, one line per network.

    :param noise: rows of ``noise.csv``
    :param path: the PNG to write
    :param networks: networks to draw (default: all in ``noise``)
    :return: the matplotlib figure
    """
    plt = _pyplot()
    networks = list(networks or dict.fromkeys(r["network"] for r in noise))
    fig, ax = plt.subplots(figsize=(8, 5))
    for network in networks:
        rows = sorted((r for r in noise if r["network"] == network), key=lambda r: r["noise_scale"])
        m = np.array([r["noise_scale"] for r in rows])
        mean = np.array([r["normalized_reward"] for r in rows])
        ci = np.array([r["normalized_ci95"] for r in rows])
        ax.plot(m, mean, marker="o", label=NETWORK_LABELS.get(network, network))
        ax.fill_between(m, mean - ci, mean + ci, alpha=0.15)
    ax.axvline(7, color="0.5", ls=":", label="M = 7 (the paper's limit)")
    ax.set_xlabel("noise scale M (x training noise)")
    ax.set_ylabel("normalised reward (1 = at M = 0)")
    ax.legend(fontsize=8)
    ax.set_title("sensitivity to sensing noise")
    _save(fig, path)
    plt.close(fig)
    return fig
