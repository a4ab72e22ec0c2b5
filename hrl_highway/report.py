"""The reproduction report: each claim of the paper beside this project's measurement.

``hrl-highway report`` (``make report``) writes ``report/REPORT.md`` with its figures and data:

1. ``report/data/``: ``hrl-highway eval`` (driving tasks of H-RL and flat under both protocols, maneuver
   episodes) and ``hrl-highway noise`` (M = 0..10) on the chosen policies, unless their files are there
   already (``--refresh`` redoes them);
2. the figures (:mod:`hrl_highway.figures`): simulation timeline, H-RL vs flat box plots and trajectories,
   noise sensitivity; and the training curves, 32 vs 1 learner, from the folder ``hrl-highway curves`` writes
   (:mod:`hrl_highway.curves`), read by :mod:`hrl_highway.curve_figures` (the report says how to make it when it is
   missing);
3. ``REPORT.md``: the claims table, the tables behind it, the figures, the command of every number, and
   where the numbers differ from the paper's. ``report/discussion.md``, when present, is included as the
   written discussion of the committed numbers.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

from hrl_highway import figures
from hrl_highway.agents.policy_store import pretrained_folder
from hrl_highway.curve_figures import final_table, load_curves, plot_curves
from hrl_highway.envs import registry
from hrl_highway.envs.maneuver_selection import ManeuverSelectionEnv
from hrl_highway.evaluation import (
    MANEUVER_FAILURE_TABLE,
    MANEUVER_TABLE,
    TASK_FAILURE_TABLE,
    TASK_TABLE,
    add_common_arguments,
    check_writable,
    evaluate,
    summarize_tasks,
    time_saving_interval,
)
from hrl_highway.failures import failure_table_rows
from hrl_highway.noise import noise_sensitivity
from hrl_highway.run_folder import display_path, read_json, recorded_env_config, recorded_seed, write_atomic
from hrl_highway.stats import mean_ci95
from hrl_highway.tables import format_table, markdown_from_text, markdown_table

#: the training curves' note and final table as the report drew them (``data/`` of the report), kept for a report
#: written where their runs are not
CURVES_RECORD = "curves.json"
#: the flat baseline, the driving-task policy H-RL is compared with
BASELINE = registry.BASELINE_POLICY


def _failure_lines(summary: list[dict[str, Any]], columns: tuple[str, ...], keys: int) -> list[str]:
    """The failure taxonomy's table of a summary (nothing for an evaluation made before it existed)."""
    if not summary or "failures" not in summary[0]:
        return []
    table = format_table(failure_table_rows(summary, columns[:keys]), columns)
    return ["Failures per class (hrl_highway/failures.py: rear_end = the ego car ran into its leader, "
            "side_lane_change = a side collision during a lane change or its hand-over, line_crossing = a lane "
            "departure, timeout = time ran out, wrong_lane = the destination passed in the other lane):", "",
            markdown_from_text(table), ""]


def _pct(value: float, digits: int = 0) -> str:
    return "-" if value is None or value != value else f"{100 * value:.{digits}f} %"


def _code(text: str) -> str:
    return "```\n" + text + "\n```"


def _share(mean: float, half_width: float | None) -> str:
    """A share and its 95 % interval, ``29.4 % (26.2-32.6 %)``, to a tenth of a point (``29 %`` without an interval)."""
    if half_width is None or half_width != half_width or mean != mean:
        return _pct(mean)
    return f"{100 * mean:.1f} % ({100 * max(mean - half_width, 0.0):.1f}-{100 * min(mean + half_width, 1.0):.1f} %)"


def _summarized(evaluation: dict[str, Any], folder: Path) -> dict[str, Any]:
    """``evaluation`` with its task summary computed again from the ``tasks.csv`` beside it, when there is one: the
    summary is a function of those rows, and an evaluation recorded before a summary column existed gets it too."""
    rows = folder / "tasks.csv"
    return {**evaluation, "tasks": summarize_tasks(figures.read_csv(rows))} if rows.is_file() else evaluation


def _kmh(excess: float) -> str:
    """The most a policy drove over the limit, ``+N km/h`` ("n/a" for evaluations from before the column)."""
    return "n/a" if excess != excess else f"+{excess:.0f} km/h"


def _noise_at(rows: list[dict[str, Any]], network: str, m: float) -> dict[str, Any] | None:
    return next((r for r in rows if r["network"] == network and float(r["noise_scale"]) == m), None)


def _claims(evaluation: dict[str, Any], noise: list[dict[str, Any]], curves_summary: str | None,
            tasks: list[dict[str, Any]]) -> list[tuple[str, str, str, str]]:
    """(claim, paper, this project, command) rows."""
    claims = []
    for protocol, pair in evaluation.get("hrl_vs_flat", {}).items():
        if pair.get("pairs"):
            measured = (f"{_pct(pair['time_saving'])} less ({pair['hrl_time_s']:.1f} s vs {pair['flat_time_s']:.1f} s, "
                        f"{pair['pairs']} tasks both reached"
                        + (f"; {time_saving_interval(pair)})" if time_saving_interval(pair) else ")"))
        else:
            measured = "no task reached by both: not comparable"
        claims.append((f"H-RL drives the task faster than the non-hierarchical policy ({protocol} protocol)",
                       "about 25 % less driving time" if protocol == "paper" else "(the paper's protocol only)",
                       measured, f"hrl-highway eval --protocols {protocol}"))
    first_mask = (evaluation["settings"].get("masks") or [None])[0]
    summary = {(s["policy"], s["protocol"]): s for s in evaluation.get("tasks", [])
               if first_mask is None or s.get("mask") in (first_mask, "-")}
    for policy, name, paper in (("hrl", "H-RL", "safe and smooth (no rate given)"),
                                (BASELINE, BASELINE, "safe and smooth (no rate given)"),
                                ("rule", "the rule-based master over the trained maneuvers", "not in the paper: a reference")):
        s = summary.get((policy, "paper"))
        if s:
            claims.append((f"{name} reaches the destination safely (paper protocol)", paper,
                           f"reached {_pct(s['reached_rate'])}, collisions {_pct(s['collision_rate'])} of {s['tasks']}",
                           "hrl-highway eval"))
    for protocol in ("paper", "random"):
        s = summary.get(("hrl", protocol))
        if s and s.get("lane_change_attempts"):
            claims.append((f"the lane changes H-RL's master chooses succeed ({protocol} protocol)",
                           "smooth and safe (no rate given)",
                           f"{_pct(s['lane_change_success_rate'])} of {s['lane_change_attempts']} "
                           f"({_pct(s['lane_change_failure_rate'])} collisions or departures, the rest timed out)",
                           "hrl-highway eval"))
    hrl = [r for r in tasks if r["policy"] == "hrl" and r["protocol"] == "paper"]
    if hrl:
        changed = sum(1 for r in hrl if r["lane_changes"] >= 2)
        share, half_width = mean_ci95([r["high_speed_lane_share"] for r in hrl])
        claims.append(("H-RL changes to the high-speed lane and back before the destination",
                       "yes (speed 65 -> 118 -> 86 km/h)",
                       f"{changed} of {len(hrl)} tasks with two or more lane changes; "
                       f"{_share(share, half_width)} of the time in the high-speed lane (mean over the tasks, 95 % "
                       "t-interval)",
                       "hrl-highway eval; traces.csv"))
        flat = [r for r in tasks if r["policy"] == BASELINE and r["protocol"] == "paper"]
        if flat:
            share = sum(r["high_speed_lane_share"] for r in flat) / len(flat)
            claims.append(("the flat policy does not learn to use the high-speed lane", "stays in its lane",
                           f"{_pct(share)} of the time in the high-speed lane", "hrl-highway eval"))
    for network in (*registry.MANEUVER_STAGES, registry.option_stage().name):
        at7 = _noise_at(noise, network, 7.0)
        if at7:
            claims.append((f"robust to sensing noise up to M = 7: {network}", "little affected for M <= 7",
                           f"normalised reward {at7['normalized_reward']:.2f} ± {at7['normalized_ci95']:.2f} at M = 7",
                           "hrl-highway noise"))
    claims.append(("32 parallel learners learn faster and more stably than 1", "yes, every network",
                   "see the curves table below" if curves_summary else "not measured here yet: run `make curves`",
                   "hrl-highway curves"))
    return claims


def _maneuver_claims(evaluation: dict[str, Any]) -> list[tuple[str, str, str, str]]:
    rows = []
    for s in evaluation.get("maneuvers", []):
        if registry.STAGES[s["stage"]].keeps_lane:
            measured = (f"{_pct(s['clean_rate'])} clean ({_pct(s['collision_rate'])} collisions, "
                        f"{_pct(s['lane_departure_rate'])} departures), {s['mean_speed_kmh']:.0f} km/h")
            rows.append((f"{s['stage']}: 5000-step episodes without departure or collision", "trained to it",
                         measured, "hrl-highway eval"))
        else:
            duration = s["lane_change_duration_s"]
            measured = f"{_pct(s['success_rate'])} success" + (
                "" if duration != duration else f", {duration:.1f} s to the middle line")
            rows.append((f"{s['stage']}: success in traffic", "trained to it", measured, "hrl-highway eval"))
    return rows


def _noise_table(rows: list[dict[str, Any]], scales: tuple[float, ...] = (0, 1, 3, 5, 7, 10)) -> str:
    """Markdown: one row per network, normalised reward ± interval [failure rate] per M."""
    scales = tuple(m for m in scales if any(float(r["noise_scale"]) == m for r in rows))
    table = []
    for network in dict.fromkeys(r["network"] for r in rows):
        cells = [network]
        for m in scales:
            r = _noise_at(rows, network, m)
            cells.append("-" if r is None else
                         f"{r['normalized_reward']:.2f} ± {r['normalized_ci95']:.2f} [{_pct(r['failure_rate'])}]")
        table.append(cells)
    return "\n".join(markdown_table(["network", *(f"M = {m:g}" for m in scales)], table))


def _run_seed(folder: Path, evaluation: dict[str, Any]) -> Any:
    """The training seed of a run: its folder's record (:func:`~hrl_highway.run_folder.recorded_seed`), else the one its
    evaluation recorded (a run folder of another machine, whose evaluation the report keeps), ``"?"`` if unknown."""
    seed = recorded_seed(folder)
    return evaluation.get("training_seed", "?") if seed is None else seed


def headline(evaluation: dict[str, Any]) -> dict[str, str]:
    """One run's headline figures from its :func:`~hrl_highway.evaluation.evaluate` result: H-RL under its own
    (first) mask and the flat baseline on each protocol, the paired time saving, and the maneuvers."""
    first_mask = (evaluation["settings"].get("masks") or [None])[0]
    tasks = {(s["policy"], s["protocol"]): s for s in evaluation.get("tasks", [])
             if first_mask is None or s.get("mask") in (first_mask, "-")}
    row: dict[str, str] = {}
    for protocol in ("paper", "random"):
        h, f = tasks.get(("hrl", protocol)), tasks.get((BASELINE, protocol))
        if h:
            row[f"H-RL {protocol}: reached / collisions"] = f"{_pct(h['reached_rate'])} / {_pct(h['collision_rate'])}"
            row[f"H-RL {protocol}: fast lane (95 % interval) / as in the paper"] = (
                f"{_share(h['high_speed_lane_share'], h.get('high_speed_lane_share_ci95'))} / "
                f"{_pct(h.get('overtook_rate', float('nan')))}")
            row[f"H-RL {protocol}: time over the speed limit / at most"] = (
                f"{_pct(h.get('over_speed_limit_share', float('nan')), 1)} / "
                f"{_kmh(h.get('max_over_speed_limit_kmh', float('nan')))}")
        if f:
            row[f"flat {protocol}: reached / collisions"] = f"{_pct(f['reached_rate'])} / {_pct(f['collision_rate'])}"
        pair = evaluation.get("hrl_vs_flat", {}).get(protocol)
        if pair and pair.get("pairs"):
            row[f"H-RL time saving ({protocol})"] = (f"{_pct(pair['time_saving'])} on {pair['pairs']} tasks"
                                                     + (f"; {time_saving_interval(pair)}" if time_saving_interval(pair)
                                                        else ""))
    for m in evaluation.get("maneuvers", []):
        if registry.STAGES[m["stage"]].keeps_lane:
            # "sped up": over both the limit and the start speed (the right lane starts at up to 120 km/h)
            row[f"{m['stage']}: clean / offset / over the limit / at most / sped up over it"] = (
                f"{_pct(m['clean_rate'])} / {m['mean_abs_offset_m']:.2f} m / "
                f"{_pct(m.get('over_speed_limit_share', float('nan')), 1)} / "
                f"{_kmh(m.get('max_over_speed_limit_kmh', float('nan')))} / "
                f"{_kmh(m.get('max_speed_up_over_limit_kmh', float('nan')))}")
        else:
            row[f"{m['stage']}: success / courteous / over the limit / at most"] = (
                f"{_pct(m['success_rate'])} / {_pct(m['courteous_success_rate'])} / "
                f"{_pct(m.get('over_speed_limit_share', float('nan')), 1)} / "
                f"{_kmh(m.get('max_over_speed_limit_kmh', float('nan')))}")
    return row


def _seeds_lines(runs: list[tuple[str, Any, dict[str, Any]]]) -> list[str]:
    """The headline figures of every run (a column each) as Markdown lines."""
    rows = [headline(evaluation) for _, _, evaluation in runs]
    keys = list(dict.fromkeys(k for row in rows for k in row))
    return markdown_table(["figure", *(f"seed {seed} (`{name}`)" for name, seed, _ in runs)],
                          [[key, *(row.get(key, "-") for row in rows)] for key in keys])


def build_report(run_dir: Path | None = None, out: Path = Path("report"), curves_dir: Path = Path("runs/curves"),
                 tasks: int = 20, maneuver_episodes: int = 20, noise_episodes: int = 10, refresh: bool = False,
                 workers: int | None = None, seed: int = 0, seed_runs: tuple[Path, ...] = ()) -> Path:
    """Evaluate what is missing, draw the figures and write ``out/REPORT.md``; return its path.

    :param run_dir: run folder; ``None``: the shipped policies
    :param out: the report folder (``data/`` and the PNGs in it)
    :param curves_dir: the folder of ``hrl-highway curves``
    :param tasks: driving tasks per protocol and policy
    :param maneuver_episodes: episodes of each maneuver
    :param noise_episodes: episodes per network and noise scale
    :param refresh: redo the evaluations even if their files exist
    :param workers: worker processes of the evaluations
    :param seed: first seed of the evaluations
    :param seed_runs: run folders of further training seeds: each evaluated like the main policies (into
        ``out/data/<folder name>/``, unless there already) for the report's per-seed headline table
    """
    out = Path(out)
    check_writable(out)
    data = out / "data"
    source = "--run-dir " + display_path(run_dir) if run_dir else ""
    if refresh or not (data / "evaluation.json").is_file():
        # the master's own mask first (its tasks are the ones compared with the flat baseline), then the other
        own = recorded_env_config(pretrained_folder() if run_dir is None else Path(run_dir),
                                  registry.option_stage().name).get("mask", "lanes")
        masks = [own] + [m for m in ManeuverSelectionEnv.MASKS if m != own]
        evaluate(run_dir, data, tasks=tasks, maneuver_episodes=maneuver_episodes, seed=seed, workers=workers,
                 masks=masks, command=f"hrl-highway eval {source} --tasks {tasks} --maneuver-episodes "
                                      f"{maneuver_episodes} --masks {','.join(masks)} --seed {seed} "
                                      f"--out {data}".replace("  ", " "))
    if refresh or not (data / "noise.csv").is_file():
        noise_sensitivity(run_dir, data, episodes=noise_episodes, seed=seed, workers=workers,
                          command=f"hrl-highway noise {source} --episodes {noise_episodes} --seed {seed} "
                                  f"--out {data}".replace("  ", " "))
    evaluation = _summarized(read_json(data / "evaluation.json"), data)
    noise_info = read_json(data / "noise.json")
    runs = [("shipped" if run_dir is None else display_path(run_dir),
             _run_seed(pretrained_folder() if run_dir is None else Path(run_dir), evaluation), evaluation)]
    for extra in map(Path, seed_runs):
        extra_data = data / extra.name
        own = recorded_env_config(extra, registry.option_stage().name).get("mask", "lanes")
        extra_masks = [own] + [m for m in ManeuverSelectionEnv.MASKS if m != own]
        if refresh or not (extra_data / "evaluation.json").is_file():
            evaluate(extra, extra_data, tasks=tasks, maneuver_episodes=maneuver_episodes, seed=seed, workers=workers,
                     masks=extra_masks, traces=False,
                     command=f"hrl-highway eval --run-dir {display_path(extra)} --tasks {tasks} --maneuver-episodes "
                             f"{maneuver_episodes} --masks {','.join(extra_masks)} --seed {seed} --out {extra_data}")
        extra_evaluation = _summarized(read_json(extra_data / "evaluation.json"), extra_data)
        runs.append((display_path(extra), _run_seed(extra, extra_evaluation), extra_evaluation))
    masks = evaluation["settings"].get("masks") or [None]
    all_task_rows = figures.read_csv(data / "tasks.csv")
    # the figures and claims: the flat baseline and the masters under the first (the master's own) mask
    task_rows = [r for r in all_task_rows if masks[0] is None or r.get("mask") in (masks[0], "-")]
    traces = figures.read_csv(data / "traces.csv")
    noise = figures.read_csv(data / "noise.csv")
    images = []
    for protocol in evaluation["settings"]["protocols"]:
        for policy in (p for p in evaluation["settings"]["policies"] if p in (registry.HIERARCHY_POLICY, BASELINE)):  # the paper's two
            name = f"timeline_{policy}_{protocol}.png"
            figures.plot_timeline(traces, out / name, policy, protocol)
            images.append((name, f"simulation timeline, {policy}, {protocol} protocol"))
        name = f"hrl_vs_flat_{protocol}.png"
        figures.plot_hrl_vs_flat(task_rows, traces, out / name, protocol)
        images.append((name, f"H-RL vs flat, {protocol} protocol"))
    figures.plot_noise(noise, out / "noise.png")
    images.append(("noise.png", "noise sensitivity"))
    curves_summary = None
    curves_note = f"No training curves yet: `make curves` (`hrl-highway curves --out {curves_dir}`) trains them."
    if curves_dir.is_dir():
        curve_runs = load_curves(curves_dir)
        if curve_runs:
            plot_curves(curve_runs, out / "curves.png")
            images.insert(0, ("curves.png", "training curves, 32 learners vs 1"))
            curves_summary = final_table(curve_runs)
            seeds = sorted({run.seed for run in curve_runs})
            epochs = sorted({run.info.get("epochs") for run in curve_runs})
            cwd = f"{Path.cwd().resolve()}/"  # runs recorded before their paths were made relative
            handovers = sorted({run.info["handover"].replace(cwd, "") for run in curve_runs if run.info.get("handover")})
            curves_note = (f"{len(curve_runs)} finished runs in `{display_path(curves_dir)}`: seeds {seeds}, epochs {epochs} of 1000 "
                           f"updates (32 learners: 320k env steps per epoch, 1 learner: 10k); lane changes hand "
                           f"over to {'; '.join(handovers) or '-'}. Command: `hrl-highway curves --out {display_path(curves_dir)} "
                           f"--seeds {len(seeds)} --epochs {epochs[-1]:g}` (the default, 3 seeds x 4 epochs, "
                           "takes about an hour).")
            write_atomic(data / CURVES_RECORD, json.dumps(
                {"written": time.strftime("%Y-%m-%d"), "note": curves_note, "summary": curves_summary}, indent=2) + "\n")
    if curves_summary is None and (data / CURVES_RECORD).is_file() and (out / "curves.png").is_file():
        # the runs are not here (another machine's `runs/`): the figure and table the report drew from them
        record = read_json(data / CURVES_RECORD)
        curves_summary = record["summary"]
        curves_note = (f"{record['note']} Recorded {record['written']} (`{display_path(data / CURVES_RECORD)}` and "
                       f"`curves.png`); those runs are not in `{display_path(curves_dir)}` here, and `make curves` "
                       "trains them again.")
        images.insert(0, ("curves.png", "training curves, 32 learners vs 1"))
    lines = [
        "# Reproduction report",
        "",
        "Duan et al. (2020), *Hierarchical reinforcement learning for self-driving decision-making without "
        "reliance on labelled driving data*, against this project's measurements.",
        "",
        f"Regenerate with `make report` (`hrl-highway report{' ' + source if source else ''}`); "
        f"`--refresh` re-runs the evaluations. Written {time.strftime('%Y-%m-%d')}; policies: "
        f"{evaluation['policies_from']}; revision {evaluation['git_revision']}.",
        "",
        "## Claims",
        "",
    ]
    claims = _claims(evaluation, noise_info["rows"], curves_summary, task_rows) + _maneuver_claims(evaluation)
    lines += markdown_table(["claim", "paper", "this project", "command"],
                            [(c, p, m, f"`{cmd}`") for c, p, m, cmd in claims])
    lines += ["", "## Training seeds", "",
              "The headline figures of every trained run on the same evaluation seeds (H-RL under its master's own "
              "mask; fast lane = share of the driving time in the high-speed lane, the mean over the tasks and its 95 % "
              "t-interval; as in the paper = tasks driven to "
              "the high-speed lane and back, then reached). Commands: "
              + "; ".join(f"`{e['command']}`" for _, _, e in runs) + ".", "", *_seeds_lines(runs)]
    lines += ["", "## Driving tasks", "",
              f"{evaluation['settings']['tasks']} tasks per protocol and policy, H-RL and flat on the same tasks "
              f"(seeds {evaluation['settings']['task_seeds']}), noise M = {evaluation['settings']['noise_scale']:g}. "
              "Driving time over the tasks that reached the destination. "
              f"Command: `{evaluation['command']}` ({evaluation['seconds']:.0f} s on {evaluation['workers']} workers).",
              "", markdown_from_text(format_table(evaluation["tasks"], TASK_TABLE)), "",
              *_failure_lines(evaluation["tasks"], TASK_FAILURE_TABLE, 4),
              "## Maneuvers on their own", "",
              f"{evaluation['settings']['maneuver_episodes']} episodes each (seeds "
              f"{evaluation['settings']['maneuver_seeds']}); driving in lane runs up to 5000 steps (t_max), a "
              "lane change to its success or failure after the 200-step hand-over.", "",
              markdown_from_text(format_table(evaluation["maneuvers"], MANEUVER_TABLE)), "",
              *_failure_lines(evaluation["maneuvers"], MANEUVER_FAILURE_TABLE, 2),
              "## Noise sensitivity", "",
              f"Normalised reward = mean return at M / mean return at M = 0, {noise_info['settings']['episodes']} "
              f"episodes per network and M, 95 % interval over episodes of the one trained policy (the paper's is over "
              f"10 trained policies); in brackets the share of episodes with a collision or lane departure "
              f"(maneuvers) or without reaching the destination (H-RL). Command: `{noise_info['command']}`.", ""]
    lines += [_noise_table(noise_info["rows"]), "",
              "## Training curves (32 learners vs 1)", "", curves_note, ""]
    if curves_summary:
        lines += ["Final normalised reward per network (mean ± 95 % half-width [raw ep_rew_mean]):", "",
                  _code(curves_summary), ""]
    lines += ["## Figures", ""]
    lines += [f"![{caption}]({name})\n" for name, caption in images]
    discussion = out / "discussion.md"
    if discussion.is_file():
        lines += ["## Discussion", "", discussion.read_text().strip(), ""]
    report = out / "REPORT.md"
    write_atomic(report, "\n".join(lines) + "\n")
    return report


def _report_command(args: argparse.Namespace) -> int:
    path = build_report(args.run_dir, args.out, args.curves, args.tasks, args.maneuver_episodes, args.noise_episodes,
                        args.refresh, args.workers, args.seed, tuple(args.seed_runs))
    print(path)
    return 0


def add_report_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Register the ``report`` sub-command on the CLI's sub-parsers."""
    parser = subparsers.add_parser(
        "report", help="the reproduction report (report/REPORT.md): the paper's claims beside the measurements",
        description="Evaluate (if not done), draw every figure and write the reproduction report.")
    add_common_arguments(parser, Path("report"))
    parser.add_argument("--curves", type=Path, default=Path("runs/curves"),
                        help="folder of `hrl-highway curves` (default: runs/curves)")
    parser.add_argument("--tasks", type=int, default=20, help="driving tasks per protocol and policy (default 20)")
    parser.add_argument("--maneuver-episodes", type=int, default=20, help="episodes per maneuver (default 20)")
    parser.add_argument("--noise-episodes", type=int, default=10, help="episodes per network and M (default 10)")
    parser.add_argument("--refresh", action="store_true", help="re-run the evaluations even if their files exist")
    parser.add_argument("--seed-runs", type=Path, nargs="*", default=[], metavar="RUN_DIR",
                        help="run folders of further training seeds, evaluated alike for the per-seed table")
    parser.set_defaults(func=_report_command)
    return parser

