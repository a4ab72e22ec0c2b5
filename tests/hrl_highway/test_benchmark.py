"""The speed benchmarks' measurements and tables (small sizes: the figures are not checked, only what they count)."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from hrl_highway.agents.policy_store import pretrained_folder
from hrl_highway.benchmarks.inference import benchmark_inference, benchmark_numpy_vs_torch
from hrl_highway.benchmarks.simulation import env_throughput, format_stage_table, stage_env
from hrl_highway.benchmarks.training import benchmark_training_throughput, run_training
from hrl_highway.cli import main
from hrl_highway.envs import registry

sys.path.insert(0, str(Path(__file__).parents[1] / "agents"))  # the toy maneuver env of the learners' tests
from toy_envs import TOY_ENV_ID, ToyManeuverEnv  # noqa: E402


def test_stage_envs_use_the_shipped_networks_of_earlier_stages():
    shipped = pretrained_folder()
    env_id, config = stage_env("lane_change_left")
    assert env_id == "hrl_highway/LaneChangeLeft-v0" and config["start_in_acceptable_gap"] is True
    assert {path.parent for path in config["handover_policy"].files.values()} == {shipped / "lane_keeping_left"}
    env_id, config = stage_env("master")
    assert env_id == "hrl_highway/ManeuverSelection-v0"
    assert {stage: {path.parent for path in networks.files.values()}
            for stage, networks in config["maneuver_policies"].items()} == {
        stage: {shipped / stage} for stage in registry.MANEUVER_STAGES}


@pytest.mark.parametrize("layout", ["single", "batched"])
def test_env_throughput_counts_learner_steps_and_the_masters_inner_steps(layout):
    lane_change = env_throughput("lane_change_right", layout, n_envs=2, steps=80)
    assert lane_change["steps_per_s"] == lane_change["inner_steps_per_s"] > 0
    master = env_throughput("master", layout, n_envs=2, steps=4)
    # every option is at least the profile's driving in lane per decision (a lane change: its hand-over too)
    per_decision = stage_env("master")[1]["lane_keeping_duration"]
    assert per_decision > 1
    assert master["inner_steps_per_s"] >= (per_decision - 1e-6) * master["steps_per_s"] > 0


def test_env_throughput_drives_every_stage_with_its_shipped_policy():
    """The flat baseline is shipped as one network on one observation, the maneuvers as pairs: bench-env drives
    each training env with the shipped policy of its stage."""
    for stage in registry.STAGES:
        assert env_throughput(stage, "multi", n_envs=2, steps=4)["steps_per_s"] > 0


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
    from hrl_highway.benchmarks.training import training_throughput

    row = training_throughput("lane_change_left", "batched", 40, 0, n_envs=2, start="shipped")
    assert row["learner_fps"] > 0 and row["a2c_fps"] != row["a2c_fps"]  # nan: no plain A2C then
    with pytest.raises(ValueError, match="start: 'shipped' is for the maneuver stages, not 'master'"):
        training_throughput("master", "batched", 4, 0, n_envs=2, start="shipped")
    with pytest.raises(ValueError, match="start: got 'warm', allowed: fresh, shipped"):
        training_throughput("master", "batched", 4, 0, n_envs=2, start="warm")


def test_benchmark_reports_both_algorithms(capsys):
    rows = benchmark_training_throughput(ToyManeuverEnv, n_envs=4, total_timesteps=80, warmup_timesteps=0,
                                         layouts=("dummy",), verbose=False)
    assert [row["layout"] for row in rows] == ["dummy"]
    assert rows[0]["maneuver_a2c_fps"] > 0 and rows[0]["a2c_fps"] > 0 and rows[0]["env_fps"] > 0
    assert rows[0]["ratio"] == pytest.approx(rows[0]["maneuver_a2c_fps"] / rows[0]["a2c_fps"])
    assert main(["bench-layouts", "--env-id", TOY_ENV_ID, "--env-kwargs", '{"episode_length": 4}', "--n-envs", "4", "--total-timesteps", "80",
          "--warmup-timesteps", "0", "--layouts", "dummy"]) == 0
    assert "| dummy | 0 |" in capsys.readouterr().out


def test_inference_benchmarks_time_every_variant_on_the_same_actions(capsys):
    # benchmark_numpy_vs_torch checks that NumpyPolicy and SB3's predict choose the same actions before timing
    times = benchmark_numpy_vs_torch(n_calls=120)
    assert set(times) == {"numpy_us", "sb3_predict_us", "torch_forward_us"}
    assert all(np.isfinite(t) and t > 0 for t in times.values())
    assert "NumpyPolicy.predict" in capsys.readouterr().out
    steps = benchmark_inference(n_inner_steps=200)
    assert set(steps) == {"numpy", "torch", "stand_in"} and all(t > 0 for t in steps.values())
