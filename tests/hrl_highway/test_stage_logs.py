"""What the stages log: the task statistics from the env's infos, the hyperparameters, the statistics' names."""

from __future__ import annotations

import numpy as np
import pytest
import torch as th
from stable_baselines3.common.logger import configure

from hrl_highway.config import load_config
from hrl_highway.envs.road import LEFT, RIGHT
from hrl_highway.failures import FAILURES
from hrl_highway.stage_logs import (
    TaskStatistics,
    canonical_statistics,
    flat_hparams,
    lane_segments,
    stage_hparams,
    stage_metrics,
)


def option(maneuver: str, lane: int, steps: int, handover: int = 0, end: str = "duration", **info) -> dict:
    """The info of one decision of the options env."""
    return {"maneuver": maneuver, "lane": lane, "option_steps": steps, "handover_steps": handover, "option_end": end,
            "reached_destination": False, "crashed": False, "lane_departure": False, "collision_kind": None, **info}


@pytest.mark.parametrize(
    ("info", "previous", "segments"),
    [
        ({"lane": RIGHT}, None, [(RIGHT, 1)]),  # the driving task's first step
        ({"lane": LEFT}, RIGHT, [(RIGHT, 0), (LEFT, 1)]),  # a step that changed lanes
        (option("lane_keeping_right", RIGHT, 40), RIGHT, [(RIGHT, 40)]),
        (option("lane_keeping_right", LEFT, 12, end="left_lane"), RIGHT, [(RIGHT, 11), (LEFT, 1)]),
        (option("lane_change_left", LEFT, 300, handover=200, end="completed"), RIGHT, [(RIGHT, 100), (LEFT, 200)]),
        (option("lane_change_right", LEFT, 160, end="timeout"), LEFT, [(LEFT, 160)]),
        # completed, then back over the line within the hand-over
        (option("lane_change_left", RIGHT, 150, handover=50, end="left_lane"), None, [(RIGHT, 100), (LEFT, 49), (RIGHT, 1)]),
    ],
)
def test_lane_segments_of_a_step(info, previous, segments):
    assert lane_segments(info, previous) == segments


def test_task_statistics_of_finished_tasks():
    statistics = TaskStatistics(n_envs=2, window=10)
    not_done, done = np.array([False, False]), np.array([True, False])
    # env 0: a master task: right lane, a change to the left lane, reached; env 1: a flat task in progress
    flat = {"lane": RIGHT, "reached_destination": False, "crashed": False}
    statistics.update([option("lane_keeping_right", RIGHT, 40), flat], not_done)
    statistics.update([option("lane_change_left", LEFT, 300, handover=200, end="completed"), {**flat, "lane": LEFT}],
                      not_done)
    statistics.update([option("lane_keeping_left", LEFT, 60, end="terminated", reached_destination=True),
                       {**flat, "lane": LEFT}], done)
    # env 0, second task: a rear-end collision in the right lane; env 1 ends by its time limit, in the left lane
    statistics.update([option("lane_keeping_right", RIGHT, 20, end="terminated", crashed=True, collision_kind="rear_end"),
                       {**flat, "lane": LEFT, "TimeLimit.truncated": True}], np.array([True, True]))
    logger = configure(None, [""])
    statistics.record(logger)
    logged = logger.name_to_value
    assert logged["rollout/reached_destination_rate"] == pytest.approx(1 / 3)
    assert logged["rollout/lane_changes_per_task"] == pytest.approx((1 + 0 + 1) / 3)
    # 260 of 400 steps in the left lane; none of 20; 3 of 4 (the first step in the right lane)
    assert logged["rollout/high_speed_lane_share"] == pytest.approx((260 / 400 + 0 + 3 / 4) / 3)
    failures = {name: logged[f"rollout/failure_{name}_rate"] for name in FAILURES}
    assert failures == {**dict.fromkeys(FAILURES, 0.0), "rear_end": pytest.approx(1 / 3), "timeout": pytest.approx(1 / 3)}


def test_task_statistics_log_nothing_before_a_task_ends_and_refuse_other_infos():
    statistics = TaskStatistics(n_envs=1)
    statistics.update([{"lane": LEFT, "reached_destination": False}], np.array([False]))
    logger = configure(None, [""])
    statistics.record(logger)
    assert not logger.name_to_value
    with pytest.raises(KeyError, match=r"needs the driving task's info keys \['lane', 'reached_destination'\]"):
        statistics.update([{"lane": LEFT, "crashed": False}], np.array([False]))


def test_one_name_per_statistic_for_new_and_old_files():
    old = {"episodes": 2.0, "mean_return": 1.0, "crashed_rate": 0.5, "lane_departure_rate": 0.0}
    assert canonical_statistics(old) == {"episodes": 2.0, "mean_return": 1.0, "crash_rate": 0.5,
                                         "lane_departure_rate": 0.0}
    assert canonical_statistics(canonical_statistics(old)) == canonical_statistics(old)


def test_stage_hyperparameters_are_flat_plain_values():
    stage = load_config("smoke", overrides=["master.hyperparams.gamma=0.995"]).stages["master"]
    arguments = {"gamma": 0.995, "target_kl": None, "policy_kwargs": {"net_arch": {"pi": [8]}, "activation_fn": th.nn.ELU}}
    hparams = stage_hparams(stage, "smoke", 3, arguments)
    assert hparams["stage"] == "master" and hparams["seed"] == 3 and hparams["profile"] == "smoke"
    assert hparams["total_timesteps"] == 40 and hparams["learner"] == "maskable_a2c"
    assert hparams["env_config.destination_distance"] == "[150.0, 200.0]"
    assert hparams["hyperparams.gamma"] == 0.995 and hparams["hyperparams.target_kl"] == "None"
    assert hparams["hyperparams.policy_kwargs.net_arch.pi"] == "[8]"
    assert hparams["hyperparams.policy_kwargs.activation_fn"] == "ELU"
    assert all(isinstance(value, (bool, int, float, str)) for value in hparams.values())
    assert flat_hparams("x", {"empty": {}}) == {"x.empty": "{}"}
    assert stage_metrics(stage) == ("rollout/ep_rew_mean", "rollout/crash_rate", "rollout/reached_destination_rate",
                                    "eval/mean_return")
