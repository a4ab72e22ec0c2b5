"""Each reward branch and termination of SPEC section 4, in constructed situations."""

from __future__ import annotations

import math

import numpy as np
import pytest
from env_helpers import (
    DRIVING_TASK,
    LANE_CHANGE_LEFT,
    LANE_CHANGE_RIGHT,
    LANE_KEEPING,
    make,
    place_ego,
    scene,
)

from hrl_highway.envs.controllers import LaneKeepingController
from hrl_highway.envs.road import LANE_NAMES

W = 3.75
KEEP = [4, 4]
FAR = [(0, 400.0, 28.0), (1, 400.0, 22.0), (0, -400.0, 28.0), (1, -400.0, 22.0)]  # traffic out of the way


@pytest.mark.parametrize(
    ("lane", "speed_kmh", "expected"),
    [
        ("right", 80.0, 2.0 - 0.01 * 20.0),  # within the limits
        ("right", 100.0, 2.0),  # at the upper limit
        ("right", 110.0, 0.5 - 0.01 * 10.0),  # 10 km/h over
        ("right", 125.0, 0.0),  # more than 20 over
        ("right", 45.0, 0.5 - 0.01 * 15.0),  # 15 under the lower limit
        ("right", 15.0, 0.0),  # more than 40 under
        ("left", 105.0, 2.0 - 0.01 * 15.0),
        ("left", 90.0, 0.5 - 0.01 * 10.0),
    ],
)
def test_lane_keeping_longitudinal_reward_branches(lane, speed_kmh, expected):
    env = make(LANE_KEEPING, lane=lane, noise_scale=0.0)
    scene(env, FAR, ego_lane=0 if lane == "left" else 1, ego_speed=speed_kmh / 3.6)
    _, reward, terminated, _, info = env.step(KEEP)
    assert info["rewards"]["longitudinal"] == pytest.approx(expected, abs=1e-6)
    assert info["rewards"]["lateral"] == 1.0
    assert reward == pytest.approx(1.0 + expected, abs=1e-6)
    assert not terminated


@pytest.mark.parametrize(
    ("lookahead", "acceleration", "speed_kmh", "expected_speed_kmh"),
    [
        (0.0, 2.0, 115.0, None),  # the paper's: the speed after the step
        (1.0, 2.0, 115.0, 7.2),  # 1 s at +2 m/s^2 ahead: 122.4 km/h, over the limit
        (1.0, -2.0, 105.0, 0.0),  # braking is judged by today's speed (the lower limit is not anticipated)
        (0.5, 1.0, 100.0, 1.8),
    ],
)
def test_lane_keeping_speed_lookahead_judges_the_speed_a_positive_acceleration_reaches(
        lookahead, acceleration, speed_kmh, expected_speed_kmh):
    env = make(LANE_KEEPING, lane="left", noise_scale=0.0, speed_lookahead=lookahead)
    scene(env, FAR, ego_lane=0, ego_speed=speed_kmh / 3.6)
    env.vehicle.acceleration = acceleration
    _, _, _, _, info = env.step(KEEP)
    judged = env.vehicle.u * 3.6 + (expected_speed_kmh or 0.0)
    paper = 2.0 - 0.01 * (120.0 - judged) if judged <= 120.0 else 0.5 + 0.01 * (120.0 - judged)
    assert info["rewards"]["longitudinal"] == pytest.approx(paper, abs=1e-9)
    if lookahead and acceleration > 0 and judged > 120.0:
        assert env.vehicle.u * 3.6 < 120.0  # the car itself is still within the limit: only the look-ahead pays less


@pytest.mark.parametrize(("lane", "y", "heading_deg"), [("right", 0.5 * W + 0.02, -5.0), ("left", -0.5 * W + 0.02, -5.0),
                                                         ("left", 0.5 * W - 0.02, 5.0)])
def test_lane_keeping_crossing_a_lane_line_gives_zero_and_ends(lane, y, heading_deg):
    env = make(LANE_KEEPING, lane=lane, noise_scale=0.0)
    scene(env, FAR, ego_y=y, ego_speed=25.0)
    env.vehicle.psi = math.radians(heading_deg)
    _, _, terminated, _, info = env.step(KEEP)
    assert info["rewards"]["lateral"] == 0.0
    assert info["lane_departure"] and terminated


def test_lane_keeping_collision_gives_zero_longitudinal_and_ends():
    env = make(LANE_KEEPING, lane="right", noise_scale=0.0)
    scene(env, FAR + [(1, 4.5, 20.0)], ego_lane=1, ego_speed=25.0)
    _, _, terminated, _, info = env.step(KEEP)
    assert info["crashed"] and terminated
    assert info["rewards"]["longitudinal"] == 0.0


def test_lane_keeping_is_truncated_at_t_max():
    env = make(LANE_KEEPING, lane="right", noise_scale=0.0, duration=5)
    scene(env, FAR, ego_lane=1, ego_speed=25.0)
    for _ in range(4):
        assert env.step(KEEP)[3] is False
    _, _, terminated, truncated, _ = env.step(KEEP)
    assert truncated and not terminated


def test_lane_change_running_step_costs_half_a_point():
    env = make(LANE_CHANGE_LEFT, noise_scale=0.0)
    scene(env, FAR, ego_lane=1, ego_speed=25.0)
    _, reward, terminated, _, info = env.step(KEEP)
    assert info["rewards"] == {"lateral": -0.5, "longitudinal": -0.5} and reward == -1.0
    assert not terminated and info["completed"] is False and "success" not in info


@pytest.mark.parametrize(("env_id", "start_y", "heading_deg", "target"), [
    (LANE_CHANGE_LEFT, 0.5 * W + 0.02, -3.0, 0),
    (LANE_CHANGE_RIGHT, 0.5 * W - 0.02, 3.0, 1),
])
def test_lane_change_success_after_completion_and_handover(env_id, start_y, heading_deg, target):
    env = make(env_id, noise_scale=0.0, handover_policy=LaneKeepingController(LANE_NAMES[target]))
    scene(env, FAR, ego_y=start_y, ego_speed=25.0)
    env.vehicle.psi = math.radians(heading_deg)
    steps_before = env.steps
    _, reward, terminated, _, info = env.step(KEEP)
    assert info["completed"] and info["success"] and terminated
    assert info["rewards"] == {"lateral": 100.0, "longitudinal": 100.0}
    assert env.steps - steps_before == 1 + 200  # the handover drove 200 steps inside this step
    assert info["lane"] == target and not info["lane_departure"]


@pytest.mark.parametrize("outcome", ["success", "handover_failure"])
def test_completion_acceleration_cost_lowers_only_the_longitudinal_end_reward(outcome):
    """The acceleration state at completion costs the AP-Net's end reward, per m/s^2 of its absolute value; the
    lateral reward and the steps before completion stay the paper's."""
    cost, acceleration = 4.0, -3.5
    handover = LaneKeepingController("left") if outcome == "success" else (lambda obs: [8, 4])
    env = make(LANE_CHANGE_LEFT, noise_scale=0.0, handover_policy=handover, completion_acceleration_cost=cost)
    scene(env, FAR, ego_y=0.5 * W + 0.02, ego_speed=25.0)
    env.vehicle.psi = math.radians(-3.0)
    env.vehicle.acceleration = acceleration  # KEEP adds no increment: the state at completion
    _, _, terminated, _, info = env.step(KEEP)
    end = 100.0 if outcome == "success" else -100.0
    assert terminated and info["completed"] and info["success"] is (outcome == "success")
    assert env.completion_acceleration == pytest.approx(acceleration)
    assert info["rewards"] == {"lateral": end, "longitudinal": pytest.approx(end - cost * abs(acceleration))}
    # before completion nothing changes
    env = make(LANE_CHANGE_LEFT, noise_scale=0.0, completion_acceleration_cost=cost)
    scene(env, FAR, ego_lane=1, ego_speed=25.0)
    env.vehicle.acceleration = acceleration
    assert env.step(KEEP)[4]["rewards"] == {"lateral": -0.5, "longitudinal": -0.5}


def test_completion_acceleration_cost_is_checked_at_construction():
    with pytest.raises(ValueError, match="completion_acceleration_cost"):
        make(LANE_CHANGE_LEFT, completion_acceleration_cost=-1.0)


def test_lane_change_handover_failure_is_minus_100():
    def veer_left(obs):
        assert obs["lateral"].shape == (6,) and obs["longitudinal"].shape == (7,)  # lk_left subsets
        return [8, 4]

    env = make(LANE_CHANGE_LEFT, noise_scale=0.0, handover_policy=veer_left)
    scene(env, FAR, ego_y=0.5 * W + 0.02, ego_speed=25.0)
    env.vehicle.psi = math.radians(-3.0)
    _, _, terminated, _, info = env.step(KEEP)
    assert info["completed"] and not info["success"] and terminated
    assert info["rewards"] == {"lateral": -100.0, "longitudinal": -100.0}
    assert info["lane_departure"]


def test_lane_change_collision_before_completion_is_minus_100():
    env = make(LANE_CHANGE_LEFT, noise_scale=0.0)
    scene(env, FAR + [(0, 1.0, 25.0)], ego_y=0.5 * W + 0.07, ego_speed=25.0)  # overlaps a car alongside
    _, _, terminated, _, info = env.step(KEEP)
    assert info["crashed"] and terminated and not info["completed"] and not info["success"]
    assert info["rewards"] == {"lateral": -100.0, "longitudinal": -100.0}


def test_lane_change_crossing_the_far_side_line_is_minus_100():
    env = make(LANE_CHANGE_LEFT, noise_scale=0.0)
    scene(env, FAR, ego_y=1.5 * W - 0.02, ego_speed=25.0)
    env.vehicle.psi = math.radians(5.0)  # heading off the road on the right
    _, _, terminated, _, info = env.step(KEEP)
    assert terminated and info["lane_departure"] and not info["success"]
    assert info["rewards"] == {"lateral": -100.0, "longitudinal": -100.0}


def test_lane_change_truncation_reports_no_success():
    env = make(LANE_CHANGE_LEFT, noise_scale=0.0, duration=3)
    scene(env, FAR, ego_lane=1, ego_speed=25.0)
    for _ in range(3):
        _, _, terminated, truncated, info = env.step(KEEP)
    assert truncated and not terminated and info["success"] is False


@pytest.mark.parametrize(("lane", "expected"), [(0, 1.0), (1, 0.5)])
def test_driving_task_lane_reward(lane, expected):
    env = make(DRIVING_TASK, noise_scale=0.0)
    scene(env, FAR, ego_lane=lane, ego_speed=25.0)
    _, reward, terminated, _, info = env.step(KEEP)
    assert reward == expected and info["rewards"] == {"lateral": expected, "longitudinal": expected}
    assert not terminated and not info["reached_destination"]


@pytest.mark.parametrize(("lane", "expected"), [(0, 1.0 / 40), (1, 0.5 / 40)])
def test_driving_task_lane_reward_per_second(lane, expected):
    env = make(DRIVING_TASK, noise_scale=0.0, lane_reward_interval=40)
    scene(env, FAR, ego_lane=lane, ego_speed=25.0)
    _, reward, _, _, _ = env.step(KEEP)
    assert reward == pytest.approx(expected, rel=1e-12)


@pytest.mark.parametrize(("lane", "expected"), [(0, 1.0), (1, 0.5)])
@pytest.mark.parametrize("speed", [10.0, 30.0])
def test_driving_task_lane_reward_per_distance_pays_the_progress_not_the_time(lane, expected, speed):
    env = make(DRIVING_TASK, noise_scale=0.0, lane_reward_distance=10.0)
    scene(env, FAR, ego_lane=lane, ego_speed=speed)
    x = env.unwrapped.vehicle.x
    _, reward, _, _, _ = env.step(KEEP)
    progress = env.unwrapped.vehicle.x - x
    assert progress == pytest.approx(speed / 40.0, rel=0.05)
    assert reward == pytest.approx(expected * progress / 10.0, rel=1e-9)


@pytest.mark.parametrize("interval", [1, 40])
@pytest.mark.parametrize("right_lane", [True, False])
def test_driving_task_destination_reached_or_missed(right_lane, interval):
    env = make(DRIVING_TASK, noise_scale=0.0, lane_reward_interval=interval)
    lane = env.destination_lane if right_lane else 1 - env.destination_lane
    scene(env, [], ego_x=env.destination_x - 0.3, ego_lane=lane, ego_speed=25.0)
    _, reward, terminated, _, info = env.step(KEEP)
    assert terminated
    assert info["reached_destination"] is right_lane
    assert reward == (200.0 if right_lane else 0.0)


def test_driving_task_collision_and_leaving_the_road_give_zero_and_end():
    env = make(DRIVING_TASK, noise_scale=0.0)
    scene(env, FAR + [(1, 4.0, 20.0)], ego_lane=1, ego_speed=25.0)
    _, reward, terminated, _, info = env.step(KEEP)
    assert info["crashed"] and terminated and reward == 0.0
    env = make(DRIVING_TASK, noise_scale=0.0)
    scene(env, FAR, ego_y=-0.5 * W + 0.02, ego_speed=25.0)
    place_ego(env, x=0.0, y=-0.5 * W + 0.02, speed=25.0, heading=math.radians(-5.0))
    _, reward, terminated, _, info = env.step(KEEP)
    assert terminated and reward == 0.0 and info["lane_departure"]


@pytest.mark.parametrize(("offset", "expected"), [(0.0, 1.0), (0.5 * W * 0.5, 1.0 - 0.5 * 0.25), (-0.5 * W * 0.8, 1.0 - 0.5 * 0.64)])
def test_lane_keeping_centring_pays_for_keeping_the_lane_centre(offset, expected):
    env = make(LANE_KEEPING, lane="right", noise_scale=0.0, centring=0.5)
    scene(env, FAR, ego_y=W + offset, ego_speed=25.0)
    _, _, _, _, info = env.step(KEEP)
    assert info["rewards"]["lateral"] == pytest.approx(expected, abs=0.02)  # one step of drift at most
    paper = make(LANE_KEEPING, lane="right", noise_scale=0.0)
    scene(paper, FAR, ego_y=W + offset, ego_speed=25.0)
    assert paper.step(KEEP)[4]["rewards"]["lateral"] == 1.0  # the paper's reward: 1 anywhere in the lane


def test_a_courteous_success_is_required_only_when_configured():
    """A change that makes its new follower brake hard succeeds under the paper's rule and fails under
    courteous_success (the hand-over otherwise safe)."""
    outcomes = {}
    for courteous in (False, True):
        env = make(LANE_CHANGE_LEFT, noise_scale=0.0, courteous_success=courteous,
                   handover_policy=LaneKeepingController("left"))
        scene(env, [(0, 400.0, 28.0), (0, -25.0, 30.0), (1, 400.0, 22.0), (1, -400.0, 22.0)],
              ego_y=0.5 * W + 0.01, ego_speed=25.0)
        env.vehicle.psi = math.radians(-3.0)
        # every driver brakes at 3 m/s^2 whenever it revises its acceleration: the new follower too
        env.traffic.acceleration_model = lambda v, *rest: np.full_like(v, -3.0)
        _, _, terminated, _, info = env.step(KEEP)
        outcomes[courteous] = (terminated, info["success"], info["courteous"])
    assert outcomes == {False: (True, True, False), True: (True, False, False)}


def test_destination_shaping_is_potential_based_and_only_in_the_learners_parts():
    w, reach, gamma = 100.0, 500.0, 0.999
    env = make(DRIVING_TASK, noise_scale=0.0, lane_reward_distance=10.0, destination_shaping=w,
               destination_shaping_range=reach, shaping_gamma=gamma)
    sim = env.unwrapped
    scene(env, FAR, ego_x=sim.destination_x - 300.0, ego_lane=sim.destination_lane, ego_speed=30.0)
    sim._potential = sim.destination_potential()
    assert sim._potential == pytest.approx(w * (1 - 300.0 / reach))
    before = sim._potential
    _, reward, _, _, info = env.step(KEEP)
    after = w * (1 - (sim.destination_x - sim.vehicle.x) / reach)
    task = (1.0 if sim.destination_lane == 0 else 0.5) * sim.progress / 10.0
    assert reward == pytest.approx(task)  # the scalar stays the task reward
    assert info["rewards"]["lateral"] == pytest.approx(task + gamma * after - before)
    assert info["rewards"]["longitudinal"] == info["rewards"]["lateral"]
    # in the other lane: no potential; at the destination the potential falls to 0 (the end of the episode)
    scene(env, FAR, ego_x=sim.destination_x - 300.0, ego_lane=1 - sim.destination_lane, ego_speed=30.0)
    assert sim.destination_potential() == 0.0
    scene(env, [], ego_x=sim.destination_x - 0.3, ego_lane=sim.destination_lane, ego_speed=25.0)
    sim._potential = sim.destination_potential()
    _, reward, terminated, _, info = env.step(KEEP)
    assert terminated and reward == 200.0
    assert info["rewards"]["lateral"] == pytest.approx(200.0 - w * (1 - 0.3 / reach))


def test_without_destination_shaping_the_parts_are_the_task_reward():
    env = make(DRIVING_TASK, noise_scale=0.0)
    scene(env, FAR, ego_lane=1, ego_speed=25.0)
    _, reward, _, _, info = env.step(KEEP)
    assert info["rewards"] == {"lateral": reward, "longitudinal": reward} and env.unwrapped.shaping == 0.0


@pytest.mark.parametrize(("offset", "expected"), [(0.0, 0.0), (0.5 * W * 0.5, -0.1 * 0.25), (-0.5 * W * 0.9, -0.1 * 0.81)])
def test_driving_task_centring_penalises_the_lateral_part_only(offset, expected):
    """Off the centre of the lane it is in (the right lane's centre at y = W, its left half towards the middle
    line), the lateral network pays c (offset / half lane width)^2; the acceleration network and the task
    reward do not."""
    env = make(DRIVING_TASK, noise_scale=0.0, lane_reward_distance=10.0, centring=0.1)
    scene(env, FAR, ego_y=W + offset, ego_speed=25.0)
    _, reward, _, _, info = env.step(KEEP)
    assert info["rewards"]["longitudinal"] == reward > 0.0
    assert info["rewards"]["lateral"] - reward == pytest.approx(expected, abs=0.005)  # one step of drift at most
    paper = make(DRIVING_TASK, noise_scale=0.0, lane_reward_distance=10.0)
    scene(paper, FAR, ego_y=W + offset, ego_speed=25.0)
    _, reward, _, _, info = paper.step(KEEP)
    assert info["rewards"]["lateral"] == reward


def test_drive_step_advances_as_step_and_step_info_is_steps_info():
    # the options env drives its maneuvers' 40 Hz steps through drive_step and step_info, not step
    stepped, driven = make(DRIVING_TASK, seed=3), make(DRIVING_TASK, seed=3)
    rng = np.random.default_rng(0)
    for _ in range(120):
        action = rng.integers(0, stepped.action_space.nvec)
        _, _, terminated, truncated, info = stepped.step(action)
        assert driven.drive_step(action) == (terminated, truncated)
        assert driven.step_info(action) == info
        assert driven.time == stepped.time and driven.steps == stepped.steps
        np.testing.assert_array_equal(driven.indicator_values(), stepped.indicator_values())
        if terminated or truncated:
            break
