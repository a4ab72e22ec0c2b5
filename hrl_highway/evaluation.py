"""Evaluation of trained policies: driving tasks under the paper's and a random protocol, maneuver episodes.

Two levels, as in the paper's results, each episode driven by :mod:`hrl_highway.episodes` (which says what is
measured per task and per episode):

- **driving tasks** (:func:`~hrl_highway.episodes.drive_task`): the driving-task policies of
  :data:`TASK_POLICIES` — H-RL, the flat baseline and the maneuvers under a rule-based master — drive the same
  tasks: task ``i`` of a protocol (:data:`~hrl_highway.episodes.PROTOCOLS`) has the seed ``seed + i`` for every
  policy, so all meet the same start, destination and traffic.
- **maneuvers** (:func:`~hrl_highway.episodes.maneuver_episode`): each maneuver of :data:`MANEUVER_EVALUATIONS`
  on its own scenario, driving in lane for ``duration`` steps (t_max = 5000), a lane change with its hand-over.

:func:`evaluate` checks the run folder and the output folder before anything runs (:func:`check_stages`,
:func:`check_writable`), runs the tasks and episodes as jobs over worker processes (:func:`run_jobs`; a worker
keeps one env and actor per setting for its later jobs) and writes ``tasks.csv``, ``maneuvers.csv``,
``traces.csv`` (every 40 Hz step of the first task of each policy and protocol: the data of the timeline and
trajectory figures) and ``evaluation.json`` (settings, seeds, command, summaries: :func:`summarize_tasks`,
:func:`paired_time_ratio`, :func:`summarize_maneuvers`) into one folder; ``hrl-highway eval`` (``make eval``)
prints the summary tables (:func:`report_tables`). Every number can be regenerated from the recorded seeds.

Each env uses the config its stage was trained with (the stage folder's ``config.yaml``: noise, traffic,
time limit), with the protocol's start and destination and the evaluation's ``noise_scale`` (M) on top, and the
run folder's networks (the maneuvers, a lane change's hand-over), loaded by the policy store in the worker that
builds the env. ``evaluation.json`` records the run folder, not the policies.
"""

from __future__ import annotations

import argparse
import csv
import io
import json
import os
import shlex
import shutil
import sys
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_all_start_methods, get_context
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import hrl_highway.envs  # noqa: F401  (registration)
from hrl_highway.agents.policy_store import load_handover_policy, load_maneuver_policies, pretrained_folder
from hrl_highway.envs import registry
from hrl_highway.envs.controllers import RuleBasedMaster
from hrl_highway.envs.maneuver_selection import ManeuverSelectionEnv
from hrl_highway.episodes import (
    MANEUVER_COLUMNS,
    PROTOCOLS,
    TASK_COLUMNS,
    TRACE_COLUMNS,
    Actor,
    TaskSetting,
    drive_task,
    maneuver_episode,
    masked_model_actor,
    policy_actor,
)
from hrl_highway.failures import FAILURES, failure_counts, failure_table_rows
from hrl_highway.run_folder import (
    display_path,
    git_revision,
    load_master,
    load_pair,
    load_stage_policy,
    missing_stages,
    recorded_env_config,
    recorded_seed,
    write_atomic,
)
from hrl_highway.stats import mean_ci95
from hrl_highway.tables import format_table

#: the driving-task policies (:class:`~hrl_highway.envs.registry.TaskPolicy`: env id, the stages whose models each
#: needs); ``rule`` drives the maneuvers under a hand-written master (:data:`RULE_MASTER`): what they allow without a
#: learned master
TASK_POLICIES = registry.TASK_POLICIES
#: the rule-based master of the ``rule`` policy (:class:`~hrl_highway.envs.controllers.RuleBasedMaster`):
#: back to the destination lane from 450 m before it, to the left lane only with 750 m or more to go, gaps of
#: at least 15 m (plus 2 s of closing speed) in the target lane
RULE_MASTER = {"approach": 450.0, "gap": 15.0, "margin": 300.0}
#: the maneuvers evaluated on their own: their registry entries (env id, fixed env config, prerequisites)
MANEUVER_EVALUATIONS: Mapping[str, registry.Stage] = registry.Derived(
    lambda: {stage.name: stage for stage in registry.maneuver_stages()})


class EvaluationError(FileNotFoundError):
    """Policies or folders an evaluation needs are missing or unusable (the message says how to make them)."""


# ---------------------------------------------------------------------- run-folder checks
def check_stages(run_dir: Path, stages: Iterable[str], what: str, shipped: bool = False,
                 error: type[Exception] = EvaluationError) -> None:
    """Fail at once, naming every missing stage and the command that makes it.

    :param run_dir: the run folder
    :param stages: the stages needed
    :param what: what needs them, for the message (e.g. ``"--policy hrl"``)
    :param shipped: ``run_dir`` is the package's shipped-policy folder (changes the advice)
    :param error: the exception class to raise
    """
    if run_dir.exists() and not run_dir.is_dir():
        raise error(f"run folder {run_dir} is a file, not a folder")
    missing = missing_stages(run_dir, stages)
    if not missing:
        return
    names = ", ".join(repr(stage) for stage, _ in missing)
    if shipped:
        raise error(
            f"no shipped policies in {run_dir}: {what} needs the stage(s) {names} ({missing[0][1]} is missing). "
            f"Train them with `make train-all` (it writes the run folder runs/) and pass --run-dir runs"
        )
    if not run_dir.is_dir():
        raise error(f"run folder {run_dir} does not exist; make it with: hrl-highway train-all --run-dir {run_dir}")
    commands = " && ".join(f"hrl-highway train {stage} --run-dir {run_dir}" for stage, _ in missing)
    raise error(
        f"run folder {run_dir} lacks the stage(s) {names} that {what} needs "
        f"({missing[0][1]} is missing); make them with: {commands}"
    )


def check_writable(out: Path, error: type[Exception] = EvaluationError) -> None:
    """Fail at once if files cannot be written into ``out`` (created later, if missing)."""
    if out.exists() and not out.is_dir():
        raise error(f"cannot write to {out}: it is a file, not a folder")
    ancestor = out
    while not ancestor.exists():
        if ancestor.parent == ancestor:
            break
        ancestor = ancestor.parent
    if not ancestor.is_dir():
        raise error(f"cannot write to {out}: {ancestor} is a file, not a folder")
    if not os.access(ancestor, os.W_OK | os.X_OK):
        raise error(f"cannot write to {out}: {ancestor} is not writable")


# ---------------------------------------------------------------------- worker processes
_CACHE: dict[tuple, Any] = {}


def _task_env_and_actor(run_dir: str, policy: str, protocol: str, noise_scale: float,
                        overrides: dict[str, Any], mask: str | None = None) -> tuple[gym.Env, Actor]:
    key = ("task", run_dir, policy, protocol, noise_scale, json.dumps(overrides, sort_keys=True), mask)
    if key not in _CACHE:
        folder = Path(run_dir)
        task_policy = TASK_POLICIES[policy]
        env_id = task_policy.env_id
        config = recorded_env_config(folder, task_policy.stage)  # the rule drives the master's task (its rewards)
        config.update(PROTOCOLS[protocol])
        config.update(overrides)
        config["noise_scale"] = noise_scale
        if task_policy.master is None:
            actor = policy_actor(load_stage_policy(folder, task_policy.stage))
        else:
            config["maneuver_policies"] = load_maneuver_policies(folder)
            if mask is not None:
                config["mask"] = mask
            actor = (masked_model_actor(load_master(folder)) if task_policy.master == "network"
                     else RuleBasedMaster(**RULE_MASTER))
        _CACHE[key] = (gym.make(env_id, config=config), actor)
    return _CACHE[key]


def _maneuver_env_and_policy(run_dir: str, stage: str, noise_scale: float,
                             overrides: dict[str, Any]) -> tuple[gym.Env, Callable]:
    key = ("maneuver", run_dir, stage, noise_scale, json.dumps(overrides, sort_keys=True))
    if key not in _CACHE:
        folder = Path(run_dir)
        entry = MANEUVER_EVALUATIONS[stage]
        env_id = entry.env_id
        config = recorded_env_config(folder, stage)
        config.update(entry.env_config)
        config.update(overrides)
        config["noise_scale"] = noise_scale
        if entry.changes_lane:
            config["handover_policy"] = load_handover_policy(stage, folder)
            # success by the paper's rule, whatever the stage trained with; courtesy is judged beside it
            config["courteous_success"] = False
        _CACHE[key] = (gym.make(env_id, config=config), load_pair(folder, stage))
    return _CACHE[key]


def _run_job(job: tuple) -> tuple[str, Any]:
    """Run one job in a worker: ``("task", run_dir, TaskSetting, overrides)`` or
    ``("maneuver", run_dir, stage, episode, seed, noise_scale, overrides)``."""
    if job[0] == "task":
        _, run_dir, setting, overrides = job
        env, actor = _task_env_and_actor(run_dir, setting.policy, setting.protocol, setting.noise_scale, overrides,
                                         setting.mask)
        return "task", drive_task(env, actor, setting)
    _, run_dir, stage, episode, seed, noise_scale, overrides = job
    env, policy = _maneuver_env_and_policy(run_dir, stage, noise_scale, overrides)
    return "maneuver", maneuver_episode(env, policy, stage, episode, seed, noise_scale)


def _worker_init() -> None:
    import torch

    torch.set_num_threads(1)


def run_jobs(jobs: Sequence[tuple], workers: int) -> list[tuple[str, Any]]:
    """Run ``jobs`` (see :func:`_run_job`) in ``workers`` processes (in this one if 1); results in job order."""
    if workers <= 1 or len(jobs) <= 1:
        return [_run_job(job) for job in jobs]
    context = get_context("forkserver" if "forkserver" in get_all_start_methods() else "spawn")
    with ProcessPoolExecutor(max_workers=workers, mp_context=context, initializer=_worker_init) as pool:
        return list(pool.map(_run_job, jobs, chunksize=max(1, len(jobs) // (4 * workers))))


# ---------------------------------------------------------------------- the whole evaluation
def _mean(values: Sequence[float]) -> float:
    return float(np.mean(values)) if len(values) else float("nan")


def _most(values: Sequence[float]) -> float:
    return float(np.max(np.asarray(values, dtype=float))) if len(values) else float("nan")


def summarize_tasks(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per policy and protocol: tasks, rates and means (driving time over the tasks that reached the destination)."""
    groups: dict[tuple[str, str, str], list[dict]] = {}
    for row in rows:
        groups.setdefault((row["policy"], row.get("mask", "-"), row["protocol"]), []).append(row)
    summary = []
    for (policy, mask, protocol), group in groups.items():
        reached = [r for r in group if r["reached_destination"]]
        attempts, timeouts, failures = (int(sum(r[f"lane_change_{k}"] for r in group))
                                        for k in ("attempts", "timeouts", "failures"))
        judged = attempts - timeouts  # the changes whose courtesy was measured
        discourteous = int(sum(r.get("discourteous_lane_changes", 0) for r in group))
        summary.append({
            "policy": policy, "mask": mask, "protocol": protocol, "tasks": len(group),
            "reached_rate": _mean([r["reached_destination"] for r in group]),
            "collision_rate": _mean([r["collision"] for r in group]),
            "driving_time_s_reached": _mean([r["driving_time_s"] for r in reached]),
            "mean_speed_kmh": _mean([r["mean_speed_kmh"] for r in group]),
            "over_speed_limit_share": _mean([r["over_speed_limit_share"] for r in group
                                             if r.get("over_speed_limit_share", "") != ""]),  # "": rows of before
            "max_over_speed_limit_kmh": _most([r["max_over_speed_limit_kmh"] for r in group
                                               if r.get("max_over_speed_limit_kmh", "") != ""]),
            "total_reward": _mean([r["total_reward"] for r in group]),
            "lane_changes": _mean([r["lane_changes"] for r in group]),
            "high_speed_lane_share": _mean([r["high_speed_lane_share"] for r in group]),
            # the 95 % t-interval's half-width of that mean over the tasks (each task's share one value)
            "high_speed_lane_share_ci95": mean_ci95([r["high_speed_lane_share"] for r in group])[1],
            "overtook_rate": _mean([r.get("overtook", False) for r in group]),
            "lane_change_attempts": attempts,
            "lane_change_success_rate": 1.0 - (timeouts + failures) / attempts if attempts else float("nan"),
            "lane_change_failure_rate": failures / attempts if attempts else float("nan"),
            "courteous_lane_change_rate": 1.0 - discourteous / judged if judged else float("nan"),
            "failures": failure_counts(group),
        })
    return summary


def paired_time_ratio(rows: list[dict[str, Any]], protocol: str, mask: str | None = None) -> dict[str, float]:
    """H-RL's driving time relative to the flat baseline's on the tasks of ``protocol`` that both reached.

    :param mask: H-RL's rows of this ``mask`` only (``None``: the first mask of H-RL's rows)

    :return: ``pairs`` (tasks both reached), ``hrl_time_s``, ``flat_time_s`` (means over those),
        ``time_saving`` = 1 - hrl / flat (the paper reports about 0.25) and ``time_saving_ci95``, the 95 %
        t-interval half-width of the mean per-task saving ``1 - hrl_i / flat_i`` (``time_saving_per_task``)
    """
    hrl, flat = registry.HIERARCHY_POLICY, registry.BASELINE_POLICY
    if mask is None:
        mask = next((row.get("mask") for row in rows if row["policy"] == hrl), None)
    by_task: dict[int, dict[str, dict]] = {}
    for row in rows:
        if row["protocol"] == protocol and (row["policy"] != hrl or row.get("mask") == mask):
            by_task.setdefault(row["task"], {})[row["policy"]] = row
    pairs = [(t[hrl]["driving_time_s"], t[flat]["driving_time_s"]) for t in by_task.values()
             if hrl in t and flat in t and t[hrl]["reached_destination"] and t[flat]["reached_destination"]]
    if not pairs:
        return {"pairs": 0, "hrl_time_s": float("nan"), "flat_time_s": float("nan"), "time_saving": float("nan"),
                "time_saving_per_task": float("nan"), "time_saving_ci95": float("nan")}
    hrl, flat = (float(np.mean(v)) for v in zip(*pairs, strict=True))
    per_task, half_width = mean_ci95([1.0 - h / f for h, f in pairs])
    return {"pairs": len(pairs), "hrl_time_s": hrl, "flat_time_s": flat, "time_saving": 1.0 - hrl / flat,
            "time_saving_per_task": per_task, "time_saving_ci95": half_width}


def summarize_maneuvers(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per stage: episodes, collision, departure and clean rates, lane-change success and mean duration."""
    groups: dict[str, list[dict]] = {}
    for row in rows:
        groups.setdefault(row["stage"], []).append(row)
    summary = []
    for stage, group in groups.items():
        durations = [r["lane_change_duration_s"] for r in group if r["lane_change_duration_s"] != ""]
        successes = [r["success"] for r in group if r["success"] != ""]
        summary.append({
            "stage": stage, "episodes": len(group), "steps": _mean([r["steps"] for r in group]),
            "collision_rate": _mean([r["collision"] for r in group]),
            "lane_departure_rate": _mean([r["lane_departure"] for r in group]),
            "clean_rate": _mean([r["clean"] for r in group]),
            "success_rate": _mean(successes) if successes else float("nan"),
            "lane_change_duration_s": _mean(durations),
            "mean_speed_kmh": _mean([r["mean_speed_kmh"] for r in group]),
            "over_speed_limit_share": _mean([r["over_speed_limit_share"] for r in group
                                             if r.get("over_speed_limit_share", "") != ""]),  # "": rows of before
            "max_over_speed_limit_kmh": _most([r["max_over_speed_limit_kmh"] for r in group
                                               if r.get("max_over_speed_limit_kmh", "") != ""]),
            "max_speed_up_over_limit_kmh": _most([r["max_speed_up_over_limit_kmh"] for r in group
                                                  if r.get("max_speed_up_over_limit_kmh", "") != ""]),
            "mean_abs_offset_m": _mean([r["mean_abs_offset_m"] for r in group if r.get("mean_abs_offset_m", "") != ""]),
            "courteous_success_rate": _mean([r["courteous_success"] for r in group if r["courteous_success"] != ""])
            if successes else float("nan"),
            "failures": failure_counts(group),
        })
    return summary


def write_csv(path: Path, rows: list[dict[str, Any]], columns: Sequence[str]) -> None:
    """Write ``rows`` to ``path`` as CSV with the header ``columns``, atomically."""
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=list(columns), lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)
    write_atomic(path, buffer.getvalue())


def evaluate(run_dir: Path | None = None, out: Path = Path("eval"), tasks: int = 20,
             protocols: Sequence[str] = ("paper", "random"), policies: Sequence[str] = tuple(TASK_POLICIES),
             maneuver_episodes: int = 20, maneuvers: Sequence[str] = tuple(MANEUVER_EVALUATIONS), noise_scale: float = 1.0,
             seed: int = 0, workers: int | None = None, traces: bool = True,
             overrides: dict[str, Any] | None = None, command: str | None = None,
             masks: Sequence[str | None] = (None,)) -> dict[str, Any]:
    """Evaluate driving tasks and maneuvers; write ``tasks.csv``, ``maneuvers.csv``, ``traces.csv`` and
    ``evaluation.json`` into ``out`` and return the JSON's content.

    Seeds: task ``i`` of every protocol and policy uses ``seed + i``; maneuver episode ``i`` uses
    ``seed + 100000 + i``.

    :param run_dir: run folder of trained stages; ``None``: the shipped policies (``hrl_highway/pretrained``)
    :param out: output folder (created if missing; files in it are replaced one by one, each atomically)
    :param tasks: driving tasks per protocol and policy
    :param protocols: keys of :data:`PROTOCOLS`
    :param policies: keys of :data:`TASK_POLICIES`
    :param maneuver_episodes: episodes per maneuver (0: none)
    :param maneuvers: keys of :data:`MANEUVER_EVALUATIONS`
    :param noise_scale: M, the sensing noise relative to training's
    :param seed: first seed
    :param workers: worker processes (default: the available cores)
    :param traces: keep every step of the first task of each policy and protocol in ``traces.csv``
    :param overrides: env config keys set on top of the stages' (e.g. a shorter ``duration`` for tests)
    :param command: the command line to record
    :param masks: the options env's ``mask`` values to drive ``hrl`` and ``rule`` with (each a set of tasks on
        the same seeds); ``None``: the master stage's own
    :raises EvaluationError: a needed stage is missing, ``out`` is not writable, an unknown name
    """
    for name, values, allowed in (("protocol", protocols, PROTOCOLS), ("policy", policies, TASK_POLICIES),
                                  ("maneuver", maneuvers, MANEUVER_EVALUATIONS),
                                  ("mask", [m for m in masks if m is not None], ManeuverSelectionEnv.MASKS)):
        unknown = [v for v in values if v not in allowed]
        if unknown:
            raise EvaluationError(f"unknown {name} {unknown}; allowed: {list(allowed)}")
    if tasks < 0 or maneuver_episodes < 0:
        raise EvaluationError(f"--tasks and --maneuver-episodes must be >= 0, got {tasks} and {maneuver_episodes}")
    if noise_scale < 0:
        raise EvaluationError(f"--noise-scale must be >= 0, got {noise_scale:g}")
    shipped = run_dir is None
    folder = pretrained_folder() if shipped else Path(run_dir)
    needed = [s for p in policies for s in TASK_POLICIES[p].stages] if tasks else []
    needed += [s for m in maneuvers for s in (*MANEUVER_EVALUATIONS[m].prerequisites, m)] if maneuver_episodes else []
    check_stages(folder, dict.fromkeys(needed), "this evaluation", shipped=shipped)
    out = Path(out)
    check_writable(out)
    workers = workers or len(os.sched_getaffinity(0))
    overrides = dict(overrides or {})
    jobs: list[tuple] = []
    masks = list(dict.fromkeys(masks)) or [None]
    for protocol in protocols:
        for policy in policies:
            for mask in masks if TASK_POLICIES[policy].master is not None else [None]:
                for task in range(tasks):
                    setting = TaskSetting(policy, protocol, task, seed + task, noise_scale,
                                          trace=traces and task == 0 and mask in (None, masks[0]), mask=mask)
                    jobs.append(("task", str(folder), setting, overrides))
    for stage in maneuvers:
        for episode in range(maneuver_episodes):
            jobs.append(("maneuver", str(folder), stage, episode, seed + 100_000 + episode, noise_scale, overrides))
    revision = git_revision()  # of the code that evaluates, before this evaluation rewrites files of the checkout
    started = time.perf_counter()
    results = run_jobs(jobs, workers)
    elapsed = time.perf_counter() - started
    task_rows = [r[1][0] for r in results if r[0] == "task"]
    trace_rows = [row for r in results if r[0] == "task" for row in r[1][1]]
    maneuver_rows = [r[1] for r in results if r[0] == "maneuver"]
    out.mkdir(parents=True, exist_ok=True)
    write_csv(out / "tasks.csv", task_rows, TASK_COLUMNS)
    write_csv(out / "maneuvers.csv", maneuver_rows, MANEUVER_COLUMNS)
    write_csv(out / "traces.csv", trace_rows, TRACE_COLUMNS)
    result = {
        "command": command or shlex.join(sys.argv),
        "policies_from": "shipped (hrl_highway/pretrained)" if shipped else display_path(folder),
        "git_revision": revision,
        "training_seed": recorded_seed(folder),  # the report's per-seed table, also once the run folder is gone
        "settings": {"tasks": tasks, "protocols": list(protocols), "policies": list(policies),
                     "maneuver_episodes": maneuver_episodes, "maneuvers": list(maneuvers),
                     "noise_scale": noise_scale, "seed": seed, "overrides": overrides, "masks": masks,
                     "task_seeds": [seed, seed + tasks - 1] if tasks else [],
                     "maneuver_seeds": [seed + 100_000, seed + 100_000 + maneuver_episodes - 1]
                     if maneuver_episodes else []},
        "workers": workers,
        "seconds": round(elapsed, 1),
        "tasks": summarize_tasks(task_rows),
        "hrl_vs_flat": {p: paired_time_ratio(task_rows, p, masks[0]) for p in protocols}
        if {registry.HIERARCHY_POLICY, registry.BASELINE_POLICY} <= set(policies) else {},
        "maneuvers": summarize_maneuvers(maneuver_rows),
    }
    write_atomic(out / "evaluation.json", json.dumps(result, indent=2) + "\n")
    return result



TASK_TABLE = ("policy", "mask", "protocol", "tasks", "reached_rate", "collision_rate", "driving_time_s_reached",
              "mean_speed_kmh", "over_speed_limit_share", "max_over_speed_limit_kmh", "total_reward", "lane_changes", "high_speed_lane_share", "overtook_rate",
              "lane_change_attempts",
              "lane_change_success_rate", "lane_change_failure_rate", "courteous_lane_change_rate")
MANEUVER_TABLE = ("stage", "episodes", "steps", "clean_rate", "collision_rate", "lane_departure_rate",
                  "success_rate", "courteous_success_rate", "lane_change_duration_s", "mean_speed_kmh",
                  "over_speed_limit_share", "max_over_speed_limit_kmh", "max_speed_up_over_limit_kmh",
                  "mean_abs_offset_m")
#: the failure tables: the group's columns, then one count per class of :data:`~hrl_highway.failures.FAILURES`
TASK_FAILURE_TABLE = ("policy", "mask", "protocol", "tasks", *FAILURES)
MANEUVER_FAILURE_TABLE = ("stage", "episodes", *FAILURES)


def time_saving_interval(pair: dict[str, Any]) -> str:
    """The mean per-task saving of a :func:`paired_time_ratio` and its 95 % interval as text ("" if unknown)."""
    half_width = pair.get("time_saving_ci95")
    if half_width is None or half_width != half_width:
        return ""
    return f"per task {100 * pair['time_saving_per_task']:.0f} ± {100 * half_width:.0f} % (95 % t-interval)"


def report_tables(result: dict[str, Any], width: int | None = None) -> str:
    """The printed tables of an :func:`evaluate` result.

    :param width: the widest line (wider tables are split, see :func:`layout_table`); ``None``: no limit
    """
    parts = []
    if result["tasks"]:
        parts.append(format_table(result["tasks"], TASK_TABLE, width, keys=3))
        parts.append("failures per class (tasks):\n" + format_table(
            failure_table_rows(result["tasks"], TASK_FAILURE_TABLE[:4]), TASK_FAILURE_TABLE, width, keys=3))
    for protocol, pair in result.get("hrl_vs_flat", {}).items():
        if pair["pairs"]:
            parts.append(f"{protocol}: H-RL {pair['hrl_time_s']:.1f} s vs flat {pair['flat_time_s']:.1f} s on the "
                         f"{pair['pairs']} tasks both reached: H-RL {100 * pair['time_saving']:.0f} % less driving time"
                         + (f"; {time_saving_interval(pair)}" if time_saving_interval(pair) else ""))
        else:
            parts.append(f"{protocol}: no task reached by both H-RL and flat: no driving-time comparison")
    if result["maneuvers"]:
        parts.append(format_table(result["maneuvers"], MANEUVER_TABLE, width))
        parts.append("failures per class (maneuver episodes):\n" + format_table(
            failure_table_rows(result["maneuvers"], MANEUVER_FAILURE_TABLE[:2]), MANEUVER_FAILURE_TABLE, width))
    return "\n\n".join(parts)


# ---------------------------------------------------------------------- command line
def _eval_command(args: argparse.Namespace) -> int:
    result = evaluate(args.run_dir, args.out, args.tasks, args.protocols, args.policies, args.maneuver_episodes,
                      args.maneuvers, args.noise_scale, args.seed, args.workers, command=args.command_line,
                      masks=args.masks or (None,))
    print(report_tables(result, terminal_width()))
    print(f"\n{', '.join(str(args.out / n) for n in ('tasks.csv', 'maneuvers.csv', 'traces.csv', 'evaluation.json'))}"
          f"  ({result['seconds']:.0f} s on {result['workers']} workers)")
    return 0


def terminal_width() -> int:
    """The width printed tables fit: the terminal's, 100 columns when not printing to a terminal."""
    return shutil.get_terminal_size((100, 24)).columns


def _names(allowed: Iterable[str]) -> Callable[[str], list[str]]:
    allowed = list(allowed)

    def parse(text: str) -> list[str]:
        names = [n for n in text.split(",") if n]
        unknown = [n for n in names if n not in allowed]
        if unknown:
            raise argparse.ArgumentTypeError(f"unknown {unknown}; allowed: {','.join(allowed)}")
        return names

    return parse


def add_common_arguments(parser: argparse.ArgumentParser, out: Path) -> None:
    """The arguments every evaluating command shares: ``--run-dir``, ``--out``, ``--seed``, ``--workers``.

    :param parser: the sub-command's parser
    :param out: the default output folder
    """
    parser.add_argument("--run-dir", type=Path, default=None,
                        help="run folder of trained stages (default: the shipped hrl_highway/pretrained/)")
    parser.add_argument("--out", type=Path, default=out, help=f"output folder (default: {out})")
    parser.add_argument("--seed", type=int, default=0, help="first seed (default 0)")
    parser.add_argument("--workers", type=int, default=None, help="worker processes (default: available cores)")


def add_eval_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Register the ``eval`` sub-command on the CLI's sub-parsers."""
    parser = subparsers.add_parser(
        "eval", help="driving tasks (H-RL and flat, paper and random protocol) and maneuver episodes",
        description="Evaluate H-RL and the flat baseline on the same driving tasks and each maneuver on its own "
                    "scenario; write tasks.csv, maneuvers.csv, traces.csv and evaluation.json and print tables.")
    parser.add_argument("--tasks", type=int, default=20, help="driving tasks per protocol and policy (default 20)")
    parser.add_argument("--protocols", type=_names(PROTOCOLS), default=list(PROTOCOLS),
                        help="comma-separated: paper (start on the right lane, destination 800-1000 m ahead on it), "
                             "random (random lanes, 500-1000 m); default both")
    parser.add_argument("--policies", type=_names(TASK_POLICIES), default=list(TASK_POLICIES),
                        help="comma-separated: hrl, flat, rule (the maneuvers under a hand-written master); default all")
    parser.add_argument("--maneuver-episodes", type=int, default=20,
                        help="episodes of each maneuver on its own scenario (default 20; driving in lane runs "
                             "5000 steps)")
    parser.add_argument("--maneuvers", type=_names(MANEUVER_EVALUATIONS), default=list(MANEUVER_EVALUATIONS),
                        help=f"comma-separated, default all: {','.join(MANEUVER_EVALUATIONS)}")
    parser.add_argument("--noise-scale", type=float, default=1.0, help="M, sensing noise relative to training (default 1)")
    parser.add_argument("--masks", type=_names(("lanes", "safe")), default=None,
                        help="comma-separated master masks to drive hrl and rule with: lanes (the paper's), safe (also "
                             "MOBIL's gap acceptance); default: the master stage's own")
    add_common_arguments(parser, Path("eval"))
    parser.set_defaults(func=_eval_command)
    return parser
