"""Whole pipelines over seeds and profiles: ``hrl-highway sweep --seeds 0,1,2 --profiles default,paper``.

Each (profile, seed) is one ``train-all`` (:func:`hrl_highway.pipeline.train_all`: every stage in order, or the
``--stages`` given, each evaluated) in its own run folder ``<out>/<profile>-seed<k>/``, with the profile's
settings and the seed ``k`` (recorded in each stage's ``config.yaml``). The runs are independent: with ray
installed (the extra ``cluster``) they train as Ray tasks (:class:`~hrl_highway.cluster.RunExecutor`: a local Ray
by default, ``--ray-address`` for a cluster, ``--serial`` for one after another in this process, which is also
what happens without ray). Each run folder is a run folder like any other: finished stages are skipped, an
interrupted one resumes from its checkpoint, and ``eval``, ``video`` and ``report`` read it with ``--run-dir``.
At the end a table gives every run's mean return of each stage's evaluation.

Time, measured on the 2-core development machine: a run of the ``smoke`` profile (every stage) takes about
7 s of training; ``--seeds 0,1 --profiles smoke`` took 14 s serially and 24 s on a local Ray (two runs at once,
plus Ray's start and each worker's imports: Ray pays off for runs of minutes, not seconds). A run of the
``default`` profile takes about an hour, so ``--seeds 0,1,2 --profiles default`` takes about 3 hours serially and
somewhat less on two cores (each training's vectorised env already uses both).
"""

from __future__ import annotations

import argparse
import math
import shlex
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from hrl_highway.cluster import RunExecutor, absolute, add_cluster_arguments, executor_from_args
from hrl_highway.config import STAGES, load_config
from hrl_highway.evaluation import terminal_width
from hrl_highway.pipeline import train_all
from hrl_highway.tables import layout_table


def run_name(profile: str, seed: int) -> str:
    """
    :param profile: a profile name or YAML path
    :param seed: the seed
    :return: the run's folder name, ``<profile name>-seed<seed>`` (``default-seed0``; ``my-seed1`` for ``my.yaml``)
    """
    return f"{Path(profile).stem if Path(profile).suffix in ('.yaml', '.yml') else profile}-seed{seed}"


def parse_seeds(text: str) -> list[int]:
    """
    :param text: comma-separated seeds, e.g. ``"0,1,2"``
    :return: the seeds, in the order given
    :raises ValueError: naming the option and what is allowed
    """
    try:
        seeds = [int(part) for part in text.split(",") if part.strip()]
    except ValueError:
        seeds = []
    if not seeds or any(seed < 0 for seed in seeds) or len(set(seeds)) != len(seeds):
        raise ValueError(f"--seeds: got {text!r}, allowed: distinct integers of at least 0, comma-separated (e.g. 0,1,2)")
    return seeds


def parse_profiles(text: str) -> list[str]:
    """
    :param text: comma-separated profiles, e.g. ``"default,paper"`` (names of ``configs/`` or YAML paths)
    :return: the profiles, in the order given
    :raises ValueError: naming the option and what is allowed
    """
    profiles = [part.strip() for part in text.split(",") if part.strip()]
    names = [run_name(profile, 0) for profile in profiles]
    if not profiles or len(set(names)) != len(names):
        raise ValueError(f"--profiles: got {text!r}, allowed: distinct profile names or YAML files, comma-separated "
                         "(e.g. default,paper)")
    return profiles


def sweep_run(profile: str, seed: int, folder: str, stages: list[str] | None, progress: bool,
              command: str) -> dict[str, Any]:
    """Train one (profile, seed) run with :func:`~hrl_highway.pipeline.train_all`; a Ray task on Ray.

    :param profile: the profile (name or YAML path)
    :param seed: the seed, over the profile's
    :param folder: the run folder
    :param stages: the stages (``None``: all, in order)
    :param progress: progress bars
    :param command: the command line to record
    :return: ``seconds`` and ``stages``: each stage's ``done.json``
    """
    started = time.time()
    config = load_config(profile, seed=seed)
    results = train_all(config, Path(folder), progress=progress, stages=stages, command=command)
    return {"seconds": round(time.time() - started, 1), "stages": results}


def sweep(out: str | Path, profiles: Sequence[str], seeds: Sequence[int], stages: Sequence[str] | None = None,
          executor: RunExecutor | None = None, progress: bool = False, command: str | None = None,
          log: Callable[[str], None] | None = print) -> dict[str, dict[str, Any]]:
    """Train every (profile, seed) run into ``<out>/<profile>-seed<k>/`` (finished stages are skipped).

    :param out: the sweep's folder
    :param profiles: profile names or YAML paths
    :param seeds: the seeds
    :param stages: the stages of each run (``None``: all, in order)
    :param executor: where the runs train, entered by the caller (``None``: serially, in this process)
    :param progress: progress bars (only serially)
    :param command: the command line to record in every stage folder
    :param log: where to write one line per run (``None``: nowhere)
    :return: run name -> what :func:`sweep_run` returned, in the order profiles x seeds
    :raises ValueError: for an unknown profile or stage (before anything is trained)
    """
    unknown = [stage for stage in stages or () if stage not in STAGES]
    if unknown:
        raise ValueError(f"unknown stage(s) {unknown}; allowed: {list(STAGES)}")
    for profile in profiles:
        load_config(profile)  # every profile is checked before the first run trains
    executor = executor or RunExecutor(serial=True, log=None)
    say = log or (lambda text: None)
    command = command or shlex.join(sys.argv)
    runs = [(profile, seed) for profile in profiles for seed in seeds]
    names = [run_name(profile, seed) for profile, seed in runs]
    on_ray = executor.mode == "ray"
    say(f"sweep: {len(runs)} run(s) ({len(profiles)} profile(s) x {len(seeds)} seed(s)) in {out}; {executor.describe()}")
    calls = [(profile, seed, absolute(Path(out) / name) if on_ray else str(Path(out) / name),
              list(stages) if stages else None, progress and not on_ray, command)
             for (profile, seed), name in zip(runs, names, strict=True)]
    results = executor.map(
        sweep_run, calls, on_start=lambda index: say(f"[{index + 1}/{len(runs)}] {names[index]}"),
        on_result=lambda index, result: say(f"[{index + 1}/{len(runs)}] {names[index]} done in "
                                            f"{result['seconds']:.0f} s: {Path(out) / names[index]}"))
    return dict(zip(names, results, strict=True))


def sweep_table(results: dict[str, dict[str, Any]], width: int | None = None) -> str:
    """A fixed-width table: one row per run, one column per stage, the mean return of the stage's evaluation.

    :param results: what :func:`sweep` returned
    :param width: the widest line (a wider table is split, repeating the run column); ``None``: one table
    """
    stages = list(dict.fromkeys(stage for result in results.values() for stage in result["stages"]))
    header = ["run"] + stages
    rows = []
    for name, result in results.items():
        cells = [name]
        for stage in stages:
            value = result["stages"].get(stage, {}).get("evaluation", {}).get("mean_return", math.nan)
            cells.append("-" if math.isnan(value) else f"{value:.1f}")
        rows.append(cells)
    return layout_table([header] + rows, width)


# ---------------------------------------------------------------------- command line
def _sweep_command(args: argparse.Namespace) -> int:
    seeds, profiles = parse_seeds(args.seeds), parse_profiles(args.profiles)
    with executor_from_args(args) as executor:
        results = sweep(args.out, profiles, seeds, stages=args.stages, executor=executor,
                        progress=not args.no_progress, command=args.command_line)
    print("mean return of each stage's evaluation:")
    print(sweep_table(results, terminal_width()))
    return 0


def add_sweep_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Register the ``sweep`` sub-command on the CLI's sub-parsers.

    :param subparsers: what ``parser.add_subparsers()`` returned
    :return: the sub-command's parser
    """
    parser = subparsers.add_parser(
        "sweep", help="train-all over seeds and profiles, each run in <out>/<profile>-seed<k> (on Ray if installed)",
        description="Run train-all for every profile and seed, each in its own run folder <out>/<profile>-seed<k> "
                    "(finished stages are skipped, interrupted ones resume), as Ray tasks when ray is installed, "
                    "then print each run's evaluation returns. A smoke run takes about 10 s, a default one about "
                    "an hour.")
    parser.add_argument("--seeds", default="0", help="comma-separated seeds (default 0), e.g. 0,1,2")
    parser.add_argument("--profiles", default="default",
                        help="comma-separated profiles: names in configs/ or YAML paths (default: default), e.g. "
                             "default,paper")
    parser.add_argument("--out", type=Path, default=Path("runs/sweep"), help="the sweep's folder (default: runs/sweep)")
    parser.add_argument("--stages", nargs="+", choices=list(STAGES), default=None,
                        help="stages of each run, in training order (default: all)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bars")
    add_cluster_arguments(parser)
    parser.set_defaults(func=_sweep_command)
    return parser
