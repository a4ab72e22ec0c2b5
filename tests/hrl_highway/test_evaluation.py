"""The evaluator: driving tasks of H-RL and flat under both protocols, maneuver episodes, files, bad input."""

from __future__ import annotations

import csv
import json
import shutil

import numpy as np
import pytest

import hrl_highway.envs  # noqa: F401
from hrl_highway import evaluation
from hrl_highway.cli import main
from hrl_highway.episodes import MANEUVER_COLUMNS, PROTOCOLS, TASK_COLUMNS, TRACE_COLUMNS
from hrl_highway.evaluation import (
    TASK_TABLE,
    EvaluationError,
    evaluate,
    paired_time_ratio,
    report_tables,
    time_saving_interval,
)
from hrl_highway.failures import FAILURES
from hrl_highway.tables import layout_table

SHORT = {"duration": 120}  # 3 s tasks and episodes: the plumbing, not the driving


def _rows(path):
    with open(path, newline="") as file:
        reader = csv.DictReader(file)
        return reader.fieldnames, list(reader)


@pytest.fixture(scope="module")
def evaluated(smoke_run, tmp_path_factory):
    out = tmp_path_factory.mktemp("eval")
    result = evaluate(smoke_run, out, tasks=3, maneuver_episodes=2, workers=2, overrides=SHORT, seed=5)
    return out, result


def test_csv_files_have_the_columns_and_one_row_per_task_and_episode(evaluated):
    out, result = evaluated
    columns, tasks = _rows(out / "tasks.csv")
    assert tuple(columns) == TASK_COLUMNS
    assert len(tasks) == 3 * 2 * 3  # tasks x protocols x policies (hrl, flat, rule)
    for protocol in PROTOCOLS:
        for policy in ("hrl", "flat", "rule"):
            rows = [r for r in tasks if r["protocol"] == protocol and r["policy"] == policy]
            assert [int(r["seed"]) for r in rows] == [5, 6, 7]
            assert [int(r["task"]) for r in rows] == [0, 1, 2]
    columns, episodes = _rows(out / "maneuvers.csv")
    assert tuple(columns) == MANEUVER_COLUMNS
    assert sorted((r["stage"], int(r["episode"])) for r in episodes) == sorted(
        (stage, i) for stage in ("lane_keeping_left", "lane_keeping_right", "lane_change_left", "lane_change_right")
        for i in range(2))
    assert all(r["success"] in ("True", "False") for r in episodes if r["stage"].startswith("lane_change_"))
    assert all(r["success"] == "" for r in episodes if r["stage"].startswith("lane_keeping_"))
    for row in tasks:  # one failure class for every task that did not reach its destination
        assert (row["failure"] == "") == (row["reached_destination"] == "True")
        assert row["failure"] == "" or row["failure"] in FAILURES
        if row["collision"] == "True":
            assert row["failure"] in ("rear_end", "hit_from_behind", "side_lane_change", "side_in_lane")
    for row in episodes:
        assert (row["failure"] == "") == (row["success" if row["stage"].startswith("lane_change_") else "clean"] == "True")
        if row["stage"].startswith("lane_change_"):
            assert float(row["follower_max_braking"]) >= 0.0 and row["courteous_success"] in ("True", "False")
        else:  # driving in lane: how far from its lane's centre it drove
            assert 0.0 <= float(row["mean_abs_offset_m"]) < 3.75 / 2 + 0.5 or row["lane_departure"] == "True"
    data = json.loads((out / "evaluation.json").read_text())
    assert data == json.loads(json.dumps(result))
    assert data["settings"]["task_seeds"] == [5, 7] and data["settings"]["maneuver_seeds"] == [100_005, 100_006]
    assert {(s["policy"], s["protocol"]): s["tasks"] for s in data["tasks"]} == {
        (p, q): 3 for p in ("hrl", "flat", "rule") for q in PROTOCOLS}
    assert {s["stage"]: s["episodes"] for s in data["maneuvers"]} == {
        stage: 2 for stage in ("lane_keeping_left", "lane_keeping_right", "lane_change_left", "lane_change_right")}


def test_hrl_and_flat_drive_the_same_tasks_and_the_protocols_hold(evaluated):
    out, _ = evaluated
    _, tasks = _rows(out / "tasks.csv")
    by_key = {(r["protocol"], r["task"], r["policy"]): r for r in tasks}
    for (protocol, task, policy), row in by_key.items():
        other = by_key[(protocol, task, "flat" if policy == "hrl" else "hrl")]
        for key in ("seed", "start_lane", "destination_lane", "destination_distance_m"):
            assert row[key] == other[key]
    for row in tasks:
        if row["protocol"] == "paper":
            assert row["start_lane"] == "right" and row["destination_lane"] == "right"
            assert 800 <= float(row["destination_distance_m"]) <= 1000
        else:
            assert 500 <= float(row["destination_distance_m"]) <= 1000
        assert int(row["steps"]) <= SHORT["duration"]
        assert float(row["driving_time_s"]) == pytest.approx(int(row["steps"]) / 40)


def test_traces_hold_every_step_of_the_first_task(evaluated):
    out, _ = evaluated
    columns, traces = _rows(out / "traces.csv")
    assert tuple(columns) == TRACE_COLUMNS
    _, tasks = _rows(out / "tasks.csv")
    for row in (r for r in tasks if r["task"] == "0"):
        trace = [t for t in traces if t["policy"] == row["policy"] and t["protocol"] == row["protocol"]]
        assert len(trace) == int(row["steps"])
        assert all(t["task"] == "0" for t in trace)
        assert [float(t["t_s"]) for t in trace] == pytest.approx([(i + 1) / 40 for i in range(len(trace))])
        assert sum(float(t["reward"]) for t in trace) == pytest.approx(float(row["total_reward"]))
        maneuvers = {t["maneuver"] for t in trace}
        assert maneuvers == {"flat"} if row["policy"] == "flat" else maneuvers <= {
            "lane_keeping_left", "lane_keeping_right", "lane_change_left", "lane_change_right"}
    assert not [t for t in traces if t["task"] != "0"]


def test_serial_and_parallel_runs_give_the_same_numbers(smoke_run, evaluated, tmp_path):
    out, _ = evaluated
    evaluate(smoke_run, tmp_path, tasks=3, maneuver_episodes=2, workers=1, overrides=SHORT, seed=5)
    for name in ("tasks.csv", "maneuvers.csv", "traces.csv"):
        assert (tmp_path / name).read_text() == (out / name).read_text()


def test_the_revision_is_the_checkouts_before_the_evaluation_writes_its_files(smoke_run, tmp_path, monkeypatch):
    """An evaluation written into the checkout (the report's ``report/data``) changes the checkout; the revision
    it records is the one its code ran at."""
    out = tmp_path / "out"
    monkeypatch.setattr(evaluation, "git_revision", lambda: "dirty" if (out / "tasks.csv").exists() else "clean")
    result = evaluate(smoke_run, out, tasks=1, policies=("hrl",), protocols=("paper",), maneuver_episodes=0,
                      workers=1, overrides=SHORT)
    assert result["git_revision"] == "clean"


def test_paired_time_ratio_uses_only_tasks_both_reached():
    rows = [
        {"protocol": "paper", "task": 0, "policy": "hrl", "driving_time_s": 30.0, "reached_destination": True},
        {"protocol": "paper", "task": 0, "policy": "flat", "driving_time_s": 40.0, "reached_destination": True},
        {"protocol": "paper", "task": 1, "policy": "hrl", "driving_time_s": 10.0, "reached_destination": True},
        {"protocol": "paper", "task": 1, "policy": "flat", "driving_time_s": 99.0, "reached_destination": False},
        {"protocol": "random", "task": 0, "policy": "hrl", "driving_time_s": 1.0, "reached_destination": True},
    ]
    ratio = paired_time_ratio(rows, "paper")
    assert {k: ratio[k] for k in ("pairs", "hrl_time_s", "flat_time_s")} == {"pairs": 1, "hrl_time_s": 30.0,
                                                                           "flat_time_s": 40.0}
    assert ratio["time_saving"] == pytest.approx(0.25) and ratio["time_saving_per_task"] == pytest.approx(0.25)
    assert paired_time_ratio(rows, "random")["pairs"] == 0


def test_the_time_saving_interval_is_the_t_interval_of_the_per_task_savings():
    times = [(30.0, 40.0), (45.0, 50.0), (20.0, 40.0)]  # savings 0.25, 0.1, 0.5
    rows = [{"protocol": "paper", "task": i, "policy": policy, "driving_time_s": t, "reached_destination": True}
            for i, pair in enumerate(times) for policy, t in zip(("hrl", "flat"), pair, strict=True)]
    ratio = paired_time_ratio(rows, "paper")
    savings = np.array([0.25, 0.1, 0.5])
    assert ratio["time_saving_per_task"] == pytest.approx(savings.mean())
    assert ratio["time_saving_ci95"] == pytest.approx(4.302653 * savings.std(ddof=1) / np.sqrt(3), rel=1e-5)
    assert ratio["time_saving"] == pytest.approx(1 - 95.0 / 130.0)
    assert time_saving_interval(ratio) == "per task 28 ± 50 % (95 % t-interval)"


def test_cli_prints_the_tables_and_paths(smoke_run, tmp_path, capsys):
    out = tmp_path / "cli"
    assert main(["eval", "--run-dir", str(smoke_run), "--out", str(out), "--tasks", "1", "--protocols", "paper",
                 "--policies", "flat", "--maneuvers", "lane_keeping_left", "--maneuver-episodes", "1",
                 "--workers", "1"]) == 0
    printed = capsys.readouterr().out
    assert "flat" in printed and "lane_keeping_left" in printed and str(out / "tasks.csv") in printed
    _, tasks = _rows(out / "tasks.csv")
    assert [(r["policy"], r["protocol"]) for r in tasks] == [("flat", "paper")]


def test_a_missing_stage_is_named_with_the_command_that_makes_it(smoke_run, tmp_path, capsys):
    run_dir = tmp_path / "partial"
    shutil.copytree(smoke_run / "flat", run_dir / "flat")
    out = tmp_path / "out"
    with pytest.raises(EvaluationError, match="'lane_keeping_left'.*hrl-highway train lane_keeping_left"):
        evaluate(run_dir, out, tasks=1, maneuver_episodes=0)
    assert not out.exists()
    assert main(["eval", "--run-dir", str(run_dir), "--out", str(out), "--policies", "hrl"]) == 2
    assert "master" in capsys.readouterr().err


def test_a_model_for_the_wrong_env_is_named(smoke_run, tmp_path):
    run_dir = tmp_path / "wrong"
    shutil.copytree(smoke_run, run_dir)
    shutil.copy(run_dir / "lane_keeping_left" / "lateral.zip", run_dir / "master" / "master.zip")
    with pytest.raises(ValueError, match="master.zip.*Discrete\\(3\\)"):  # as load_network for a pair
        evaluate(run_dir, tmp_path / "out", tasks=1, policies=("hrl",), protocols=("paper",), maneuver_episodes=0,
                 workers=1, overrides=SHORT)
    for name in ("lateral.zip", "lateral.npz"):
        shutil.copy(run_dir / "lane_keeping_left" / name, run_dir / "flat" / name)
    with pytest.raises(ValueError, match="flat.*Box\\(shape=\\(26,\\)\\)"):
        evaluate(run_dir, tmp_path / "out", tasks=1, policies=("flat",), protocols=("paper",), maneuver_episodes=0,
                 workers=1, overrides=SHORT)


def test_an_unwritable_output_is_refused_before_anything_runs_and_nothing_is_lost(smoke_run, tmp_path):
    target = tmp_path / "results"
    target.write_text("earlier results\n")
    with pytest.raises(EvaluationError, match="is a file"):
        evaluate(smoke_run, target / "eval", tasks=1, maneuver_episodes=0)
    assert target.read_text() == "earlier results\n"


def test_printed_tables_fit_the_width_repeating_the_key_columns(evaluated):
    _, result = evaluated
    text = report_tables(result, width=100)
    assert max(len(line) for line in text.splitlines()) <= 100
    headers = [line for line in text.splitlines() if line.startswith("policy ")]
    assert len(headers) >= 3 and all(h.split()[:3] == ["policy", "mask", "protocol"] for h in headers)
    for column in TASK_TABLE:  # every column is printed somewhere
        assert any(column in h.split() for h in headers)
    assert len(report_tables(result).splitlines()[0]) > 100  # without a width: one line per row
    table = layout_table([["a", "bb", "c"], ["x", "1", "22"]], width=7, keys=1)
    assert table == "a  bb\nx   1\n\na   c\nx  22"


def test_a_stage_is_evaluated_with_its_eval_env_config_over_its_env_config(tmp_path):
    import yaml

    from hrl_highway.evaluation import recorded_env_config

    (tmp_path / "master").mkdir()
    (tmp_path / "master" / "config.yaml").write_text(yaml.safe_dump({"stage": {
        "env_config": {"mask": "safe", "destination_approach": 450.0},
        "eval_env_config": {"destination_approach": 600.0}}}))
    assert recorded_env_config(tmp_path, "master") == {"mask": "safe", "destination_approach": 600.0}
    # a stage folder written before the key existed: its env_config as it is
    (tmp_path / "master" / "config.yaml").write_text(yaml.safe_dump({"stage": {"env_config": {"mask": "lanes"}}}))
    assert recorded_env_config(tmp_path, "master") == {"mask": "lanes"}
