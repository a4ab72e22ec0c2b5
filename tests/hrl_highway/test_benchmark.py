"""The speed benchmarks' measurements and tables (small sizes: the figures are not checked, only what they count)."""

from __future__ import annotations

import pytest

from hrl_highway.benchmark import env_throughput, format_stage_table, run_training, stage_env


def test_stage_envs_use_the_shipped_networks_of_earlier_stages():
    env_id, config = stage_env("lane_change_left")
    assert env_id == "hrl_highway/LaneChangeLeft-v0" and config["start_in_acceptable_gap"] is True
    assert config["handover_policy"].endswith("pretrained")
    env_id, config = stage_env("master")
    assert env_id == "hrl_highway/ManeuverSelection-v0" and config["maneuver_policies"].endswith("pretrained")


@pytest.mark.parametrize("layout", ["single", "batched"])
def test_env_throughput_counts_learner_steps_and_the_masters_inner_steps(layout):
    lane_change = env_throughput("lane_change_right", layout, n_envs=2, steps=80)
    assert lane_change["steps_per_s"] == lane_change["inner_steps_per_s"] > 0
    master = env_throughput("master", layout, n_envs=2, steps=4)
    assert master["inner_steps_per_s"] > 10 * master["steps_per_s"] > 0  # an option is many 40 Hz steps


def test_env_throughput_rejects_an_unknown_layout():
    with pytest.raises(ValueError, match="layout: got 'dummy', allowed: single, multi, batched"):
        env_throughput("lane_keeping_left", "dummy", n_envs=2, steps=2)


def test_stage_table_names_the_ratios():
    row = {"steps_per_s": 100.0, "inner_steps_per_s": 100.0, "episodes": 1}
    measured = {"lane_keeping_left": {"single": row, "multi": row, "batched": {**row, "steps_per_s": 200.0}},
                "lane_change_left": {"single": row, "multi": row, "batched": {**row, "steps_per_s": 50.0}}}
    table = format_stage_table(measured, stock=10.0, n_envs=2)
    assert "| lane_keeping_left | 100 | 100 | 200 | 2.00 | 10.0 |" in table
    assert "lane_change_left 0.25" in table


def test_training_table_has_the_plain_a2c_ceiling(capsys):
    rows = run_training(stages=("lane_keeping_left",), layouts=("batched",), total_timesteps=40, n_envs=2)
    assert rows[0]["stage"] == "lane_keeping_left" and rows[0]["learner_fps"] > 0 and rows[0]["a2c_fps"] > 0
    assert "| lane_keeping_left | fresh | batched |" in capsys.readouterr().out


def test_training_from_the_shipped_networks_of_a_lane_change():
    from hrl_highway.benchmark import training_throughput

    row = training_throughput("lane_change_left", "batched", 40, 0, n_envs=2, start="shipped")
    assert row["learner_fps"] > 0 and row["a2c_fps"] != row["a2c_fps"]  # nan: no plain A2C then
    with pytest.raises(ValueError, match="start: 'shipped' is for the maneuver stages, not 'master'"):
        training_throughput("master", "batched", 4, 0, n_envs=2, start="shipped")
    with pytest.raises(ValueError, match="start: got 'warm', allowed: fresh, shipped"):
        training_throughput("master", "batched", 4, 0, n_envs=2, start="warm")
