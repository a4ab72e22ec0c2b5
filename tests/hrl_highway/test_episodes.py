"""One driving task and its measures against hand-computed drives: lane changes, time in the high-speed lane,
rewards, the paper's overtaking, lane-change timeouts and unsafe changes."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import hrl_highway.envs  # noqa: F401
from hrl_highway.envs.controllers import stand_in_policies
from hrl_highway.episodes import PROTOCOLS, TaskSetting, drive_task, maneuver_episode, run_episodes, summarize
from hrl_highway.evaluation import summarize_tasks


def test_task_figures_against_a_hand_computed_drive():
    """Always driving in lane on the right lane (paper protocol): no lane change, no time in the high-speed
    lane, 0.5 per step until the end (+200 at the destination)."""
    env = gym.make("hrl_highway/ManeuverSelection-v0", config={
        "maneuver_policies": stand_in_policies(), **PROTOCOLS["paper"], "duration": 400})
    row, trace = drive_task(env, lambda obs, env: 0, TaskSetting("hrl", "paper", 0, 3, 1.0, trace=True))
    assert row["lane_changes"] == 0 and row["high_speed_lane_share"] == 0.0 and row["overtook"] is False
    assert row["steps"] == len(trace) == 400 and row["outcome"] == "time_limit"
    assert row["total_reward"] == pytest.approx(0.5 * 400)
    assert row["decisions"] == 10  # 40-step options
    speeds = [float(t["V"]) for t in trace]
    assert row["mean_speed_kmh"] == pytest.approx(np.mean(speeds), rel=1e-6)
    assert row["over_speed_limit_share"] == pytest.approx(np.mean([v > 100.0 for v in speeds]))  # right lane: 100
    assert row["max_over_speed_limit_kmh"] == pytest.approx(max(0.0, max(speeds) - 100.0), abs=1e-6)
    assert {t["lane"] for t in trace} == {"right"} and {t["maneuver"] for t in trace} == {"lane_keeping_right"}


def test_a_lane_change_is_counted_and_the_time_in_the_left_lane_measured():
    env = gym.make("hrl_highway/ManeuverSelection-v0", config={
        "maneuver_policies": stand_in_policies(), **PROTOCOLS["paper"], "duration": 800, "traffic_density": 1.0})
    actions = iter([1] + [0] * 100)  # one left lane change, then driving in lane
    row, trace = drive_task(env, lambda obs, env: next(actions), TaskSetting("hrl", "paper", 0, 1, 1.0, trace=True))
    lanes = [t["lane"] for t in trace]
    assert row["lane_changes"] == 1 and lanes[0] == "right" and lanes[-1] == "left"
    assert row["overtook"] is False  # never back in the low-speed lane
    assert row["high_speed_lane_share"] == pytest.approx(lanes.count("left") / len(lanes))
    rewards = [float(t["reward"]) for t in trace]
    assert row["total_reward"] == pytest.approx(lanes.count("left") * 1.0 + lanes.count("right") * 0.5)
    assert rewards == [1.0 if lane == "left" else 0.5 for lane in lanes]
    assert (row["lane_change_attempts"], row["lane_change_timeouts"], row["lane_change_failures"]) == (1, 0, 0)


@pytest.mark.parametrize(("actions", "overtook"), [([1] + [0] * 3 + [2], True), ([1, 2, 1, 2], False)])
def test_a_task_driven_as_in_the_paper_goes_left_once_and_back_before_the_destination(actions, overtook):
    env = gym.make("hrl_highway/ManeuverSelection-v0", config={
        "maneuver_policies": stand_in_policies(), **PROTOCOLS["paper"], "destination_distance": [700.0, 700.0],
        "traffic_density": 1.0})
    choices = iter(actions + [0] * 200)
    row, _ = drive_task(env, lambda obs, env: next(choices), TaskSetting("hrl", "paper", 0, 1, 1.0))
    assert row["reached_destination"] and row["lane_changes"] == len(actions) - actions.count(0)
    assert row["overtook"] is overtook


def test_lane_change_timeouts_and_unsafe_changes_are_counted_apart():
    # a left lane change that never steers: every attempt times out (after 20 steps) in the right lane
    policies = stand_in_policies()
    policies["lane_change_left"] = lambda observation: np.array([4, 4])
    env = gym.make("hrl_highway/ManeuverSelection-v0", config={
        "maneuver_policies": policies, **PROTOCOLS["paper"], "duration": 400, "traffic_density": 1.0,
        "lane_change_timeout": 20})
    row, _ = drive_task(env, lambda obs, env: 1, TaskSetting("hrl", "paper", 0, 1, 1.0))
    assert row["decisions"] == 20 and row["lane_change_attempts"] == row["lane_change_timeouts"] == 19  # + truncated
    assert row["lane_change_failures"] == 0 and row["lane_changes"] == 0
    # a lane change that steers straight off the far side of the road is unsafe: it fails the attempt
    policies = stand_in_policies()
    policies["lane_change_left"] = lambda observation: np.array([0, 4])  # full steering: off the road in or after the change
    env = gym.make("hrl_highway/ManeuverSelection-v0", config={
        "maneuver_policies": policies, **PROTOCOLS["paper"], "duration": 400, "traffic_density": 1.0})
    row, _ = drive_task(env, lambda obs, env: 1, TaskSetting("hrl", "paper", 0, 1, 1.0))
    assert (row["lane_change_attempts"], row["lane_change_timeouts"], row["lane_change_failures"]) == (1, 0, 1)
    assert row["outcome"] in ("off_road", "collision")
    rows = [row, {**row, "lane_change_attempts": 3, "lane_change_timeouts": 1, "lane_change_failures": 0}]
    summary = summarize_tasks(rows)[0]
    assert summary["lane_change_attempts"] == 4
    assert summary["lane_change_success_rate"] == pytest.approx(1 - 2 / 4)
    assert summary["lane_change_failure_rate"] == pytest.approx(1 / 4)



@pytest.mark.parametrize(("start_kmh", "share"), [(130.0, 1.0), (110.0, 0.0)])
def test_time_over_the_speed_limit_of_the_lane(start_kmh, share):
    """Driving in lane on the left lane (limit 120 km/h) with zero increments keeps the start speed for a few
    steps: every step over the limit from 130 km/h, none from 110; the right lane's limit (100) counts there."""
    env = gym.make("hrl_highway/LaneKeeping-v0", config={"lane": "left", "start_speed": [start_kmh, start_kmh],
                                                        "duration": 20, "traffic_density": 0.0})
    row = maneuver_episode(env, lambda obs: np.zeros(2, dtype=np.float32), "lane_keeping_left", 0, 0, 0.0)
    assert row["steps"] == 20 and row["over_speed_limit_share"] == share
    # the most over the limit: after the first step, still about 10 km/h above 120 from 130; nothing from 110
    assert row["max_over_speed_limit_kmh"] == (pytest.approx(10.0, abs=0.1) if share else 0.0)
    record = run_episodes("hrl_highway/LaneKeeping-v0", {"lane": "right", "start_speed": [110.0, 110.0],
                                                         "duration": 20, "traffic_density": 0.0},
                          lambda obs, env: np.zeros(2, dtype=np.float32), 1)[0]
    assert record["over_speed_limit_share"] == 1.0 and summarize([record])["over_speed_limit_share"] == 1.0


@pytest.mark.parametrize(("start_kmh", "acceleration", "over", "sped_up"),
                         [(130.0, 4, 10.0, 0.0), (130.0, 8, 29.7, 19.7), (110.0, 8, 9.7, 9.7), (110.0, 4, 0.0, 0.0)])
def test_speeding_up_over_the_limit_is_measured_from_the_start_speed_when_that_is_above_it(
        start_kmh, acceleration, over, sped_up):
    """``max_speed_up_over_limit_kmh``: the excess over both the lane's limit (left: 120 km/h) and the start speed.
    Holding 130 km/h is 10 over the limit but none of the car's own doing; raising the acceleration increment every
    step for 2 s (index 8) adds about 19.7 km/h, over the limit from 110 and over the start from 130."""
    env = gym.make("hrl_highway/LaneKeeping-v0", config={"lane": "left", "start_speed": [start_kmh, start_kmh],
                                                        "duration": 80, "traffic_density": 0.0})
    row = maneuver_episode(env, lambda obs: np.array([4, acceleration]), "lane_keeping_left", 0, 0, 0.0)
    assert row["max_over_speed_limit_kmh"] == pytest.approx(over, abs=0.05)
    assert row["max_speed_up_over_limit_kmh"] == pytest.approx(sped_up, abs=0.05)


@pytest.mark.parametrize(("start_kmh", "acceleration"), [(130.0, 4), (130.0, 8), (110.0, 8), (110.0, 4)])
def test_model_selections_episodes_measure_the_speed_up_as_the_evaluation_does(start_kmh, acceleration):
    """``run_episodes`` (model selection's episodes) records the same ``max_speed_up_over_limit_kmh`` as
    :func:`maneuver_episode`, and :func:`summarize` keeps the worst episode's."""
    config = {"lane": "left", "start_speed": [start_kmh, start_kmh], "duration": 80, "traffic_density": 0.0}
    row = maneuver_episode(gym.make("hrl_highway/LaneKeeping-v0", config=config),
                           lambda obs: np.array([4, acceleration]), "lane_keeping_left", 0, 0, 0.0)
    records = run_episodes("hrl_highway/LaneKeeping-v0", {**config, "noise_scale": 0.0},
                           lambda obs, env: np.array([4, acceleration]), 1)
    assert records[0]["max_speed_up_over_limit_kmh"] == row["max_speed_up_over_limit_kmh"]
    faster = {**records[0], "max_speed_up_over_limit_kmh": row["max_speed_up_over_limit_kmh"] + 3.0}
    assert summarize([records[0], faster, records[0]])["max_speed_up_over_limit_kmh"] == pytest.approx(
        row["max_speed_up_over_limit_kmh"] + 3.0)
