"""The learners' floor (``bench-floor``): free envs that stand for each stage's env, and what the table derives."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from hrl_highway.benchmarks.learner_floor import FreeEnv, format_floor_table, free_vec_env, learner_floor
from hrl_highway.benchmarks.simulation import stage_env
from hrl_highway.cli import main
from hrl_highway.config import load_config
from hrl_highway.envs import registry


@pytest.mark.parametrize("stage", list(registry.STAGES))
def test_free_envs_have_the_spaces_of_the_stages_training_env(stage):
    env_id, config = stage_env(stage)
    real = gym.make(env_id, config=config)
    venv = free_vec_env(stage, n_envs=2)
    try:
        assert venv.observation_space == real.observation_space
        assert venv.action_space == real.action_space
        observations = venv.reset()
        assert venv.observation_space.contains(
            {key: value[0] for key, value in observations.items()} if isinstance(observations, dict) else observations[0])
        _, rewards, dones, infos = venv.step(np.array([venv.action_space.sample() for _ in range(2)]))
        assert np.all(rewards == 0.0) and not dones.any()
        assert infos[0]["rewards"] == {role: 0.0 for role in registry.ROLES}
    finally:
        venv.close()
        real.close()


def test_free_env_ends_its_episodes_by_truncation_and_allows_every_action():
    env = FreeEnv(gym.spaces.Box(-1.0, 1.0, (3,), np.float32), gym.spaces.Discrete(3), episode_length=2)
    env.reset(seed=0)
    assert env.step(0)[2:4] == (False, False)
    assert env.step(0)[2:4] == (False, True)
    assert env.action_masks().tolist() == [True, True, True]
    # zeros outside a space's bounds are clipped into it
    assert FreeEnv(gym.spaces.Box(1.0, 2.0, (2,), np.float32), gym.spaces.Discrete(2)).reset()[0].tolist() == [1.0, 1.0]
    with pytest.raises(ValueError, match="episode_length: got 0, allowed: an integer >= 1"):
        FreeEnv(gym.spaces.Box(-1.0, 1.0, (3,), np.float32), gym.spaces.Discrete(3), episode_length=0)


def test_floor_is_the_budget_times_the_cpu_per_step():
    row = learner_floor("lane_keeping_left", timesteps=40, warmup_timesteps=0, n_envs=2, profile="smoke")
    assert row["budget"] == load_config("smoke").stages["lane_keeping_left"].total_timesteps
    assert row["learner"] == "maneuver_a2c" and row["cpu_us_per_step"] > 0
    assert row["floor_cpu_s"] == pytest.approx(row["budget"] * row["cpu_us_per_step"] * 1e-6)
    with pytest.raises(ValueError, match="timesteps: got 0, allowed: an integer >= 1"):
        learner_floor("lane_keeping_left", timesteps=0, warmup_timesteps=0)


def test_floor_table_bounds_a_run_by_the_sum_over_the_cores_and_by_the_longest_stage():
    rows = [{"stage": "lane_keeping_left", "learner": "maneuver_a2c", "budget": 1000, "cpu_us_per_step": 100.0,
             "steps_per_s": 5000.0, "floor_cpu_s": 600.0},
            {"stage": "flat", "learner": "ppo", "budget": 4000, "cpu_us_per_step": 300.0, "steps_per_s": 3000.0,
             "floor_cpu_s": 1200.0}]
    table = format_floor_table(rows, cores=2)
    assert "| flat | ppo | 4000 | 300 | 3000 | 1200 |" in table
    assert "sum of the floors: 1800 CPU s, at least 15.0 min of wall time on 2 cores" in table
    assert "the longest stage alone (flat): at least 20.0 min" in table


def test_bench_floor_command_measures_the_asked_stages(capsys):
    assert main(["bench-floor", "--stages", "master", "--master-timesteps", "64", "--profile", "smoke"]) == 0
    out = capsys.readouterr().out
    budget = load_config("smoke").stages["master"].total_timesteps
    assert f"| master | {load_config('smoke').stages['master'].learner} | {budget} |" in out
