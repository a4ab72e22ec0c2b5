"""The noise-sensitivity study: the frozen policies under sensing noise M times the training noise (SPEC section 6).

For each M of a list, :func:`noise_sensitivity` drives episodes of every maneuver on its own scenario and H-RL
driving tasks under the paper's protocol, on the same seeds for every M, as jobs of the evaluation's worker
processes (:func:`~hrl_highway.evaluation.run_jobs`: the envs are the stages' own, with the noise scale M on top).
Each network's mean return is normalised by its mean return at M = 0, so 1 is as good as without noise; the rows
(:data:`NOISE_COLUMNS`) go to ``noise.csv``, with the settings and the command in ``noise.json``.
``hrl-highway noise`` (``make noise``) runs it and prints the table.
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from hrl_highway.agents.policy_store import pretrained_folder
from hrl_highway.envs import registry
from hrl_highway.episodes import TaskSetting
from hrl_highway.evaluation import (
    MANEUVER_EVALUATIONS,
    TASK_POLICIES,
    EvaluationError,
    add_common_arguments,
    check_stages,
    check_writable,
    run_jobs,
    write_csv,
)
from hrl_highway.run_folder import display_path, write_atomic
from hrl_highway.stats import mean_ci95
from hrl_highway.tables import format_table

#: columns of ``noise.csv``, one row per network and noise scale
NOISE_COLUMNS = ("network", "noise_scale", "episodes", "mean_return", "ci95", "normalized_reward", "normalized_ci95",
                 "failure_rate")


def noise_sensitivity(run_dir: Path | None = None, out: Path = Path("eval"), scales: Sequence[float] = tuple(range(11)),
                      episodes: int = 10, seed: int = 0, workers: int | None = None,
                      overrides: dict[str, Any] | None = None, command: str | None = None) -> list[dict[str, Any]]:
    """The frozen policies under sensing noise M times the training noise (SPEC section 6); writes
    ``noise.csv`` and ``noise.json`` into ``out``.

    For each M of ``scales``: ``episodes`` episodes of every maneuver on its own scenario (return = the sum of
    its lateral and longitudinal rewards) and ``episodes`` H-RL driving tasks under the paper's protocol (return
    = the total task reward), on the same seeds for every M. ``normalized_reward`` is the mean return divided by
    the mean return at M = 0 (1 = as good as without noise); ``failure_rate`` the share of episodes with a
    collision or a lane departure (maneuvers) or without reaching the destination (H-RL). The interval is over
    episodes of the one trained policy (the paper's is over 10 trained policies).

    :param run_dir: run folder; ``None``: the shipped policies
    :param out: output folder
    :param scales: the values of M (0 is added if missing: it is the reference)
    :param episodes: episodes per network and M
    :param seed: first seed (maneuvers ``seed + 200000 + i``, tasks ``seed + 300000 + i``)
    :param workers: worker processes (default: the available cores)
    :param overrides: env config keys on top of the stages'
    :param command: the command line to record
    """
    scales = sorted({0.0, *(float(m) for m in scales)})
    if scales[0] < 0 or episodes < 1:
        raise EvaluationError(f"noise scales must be >= 0 and episodes >= 1, got {scales} and {episodes}")
    shipped = run_dir is None
    folder = pretrained_folder() if shipped else Path(run_dir)
    check_stages(folder, TASK_POLICIES[registry.HIERARCHY_POLICY].stages, "the noise sensitivity", shipped=shipped)
    out = Path(out)
    check_writable(out)
    overrides = dict(overrides or {})
    jobs: list[tuple] = []
    for m in scales:
        for stage in MANEUVER_EVALUATIONS:
            jobs += [("maneuver", str(folder), stage, i, seed + 200_000 + i, m, overrides) for i in range(episodes)]
        jobs += [("task", str(folder), TaskSetting("hrl", "paper", i, seed + 300_000 + i, m), overrides)
                 for i in range(episodes)]
    started = time.perf_counter()
    results = run_jobs(jobs, workers or len(os.sched_getaffinity(0)))
    samples: dict[tuple[str, float], list[tuple[float, bool]]] = {}
    for kind, result in results:
        if kind == "maneuver":
            samples.setdefault((result["stage"], result["noise_scale"]), []).append(
                (result["return"], not result["clean"]))
        else:
            row = result[0]
            samples.setdefault((registry.option_stage().name, row["noise_scale"]), []).append(
                (row["total_reward"], not row["reached_destination"]))
    rows = []
    for network in (*MANEUVER_EVALUATIONS, registry.option_stage().name):
        reference = np.mean([r for r, _ in samples[(network, 0.0)]])
        for m in scales:
            returns = [r for r, _ in samples[(network, m)]]
            mean, ci = mean_ci95(returns)
            rows.append({"network": network, "noise_scale": m, "episodes": len(returns), "mean_return": mean,
                         "ci95": ci, "normalized_reward": mean / reference if reference else float("nan"),
                         "normalized_ci95": ci / abs(reference) if reference else float("nan"),
                         "failure_rate": float(np.mean([f for _, f in samples[(network, m)]]))})
    out.mkdir(parents=True, exist_ok=True)
    write_csv(out / "noise.csv", rows, NOISE_COLUMNS)
    write_atomic(out / "noise.json", json.dumps({
        "command": command or shlex.join(sys.argv),
        "policies_from": "shipped (hrl_highway/pretrained)" if shipped else display_path(folder),
        "settings": {"scales": scales, "episodes": episodes, "seed": seed, "overrides": overrides},
        "seconds": round(time.perf_counter() - started, 1), "rows": rows}, indent=2) + "\n")
    return rows


def _noise_command(args: argparse.Namespace) -> int:
    rows = noise_sensitivity(args.run_dir, args.out, args.scales, args.episodes, args.seed, args.workers,
                             command=args.command_line)
    print(format_table(rows, ("network", "noise_scale", "episodes", "mean_return", "normalized_reward",
                              "normalized_ci95", "failure_rate")))
    print(f"\n{args.out / 'noise.csv'}, {args.out / 'noise.json'}")
    return 0


def _scales(text: str) -> list[float]:
    try:
        values = [float(v) for v in text.split(",") if v]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers >= 0, got {text!r}") from None
    if not values or min(values) < 0:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers >= 0, got {text!r}")
    return values


def add_noise_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Register the ``noise`` sub-command (noise sensitivity) on the CLI's sub-parsers."""
    parser = subparsers.add_parser(
        "noise", help="noise sensitivity: each maneuver and H-RL under M times the training noise",
        description="Evaluate the frozen maneuvers and H-RL (paper protocol) for noise scales M; write noise.csv "
                    "and noise.json with the reward normalised by its value at M = 0.")
    parser.add_argument("--scales", type=_scales, default=list(range(11)),
                        help="comma-separated M values (default 0,1,...,10)")
    parser.add_argument("--episodes", type=int, default=10, help="episodes per network and M (default 10)")
    add_common_arguments(parser, Path("eval"))
    parser.set_defaults(func=_noise_command)
    return parser
