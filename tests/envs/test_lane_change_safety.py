"""The world's collision classes, the safety mask's gap acceptance and the courtesy of lane changes."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from env_helpers import DRIVING_TASK, LANE_CHANGE_LEFT, make, scene

from hrl_highway.envs.controllers import stand_in_policies
from hrl_highway.envs.lane_change_safety import (
    MAX_BRAKING_IMPOSED,
    LaneChangeCourtesy,
    gap_acceptable,
    imposed_decelerations,
)
from hrl_highway.envs.road import LEFT, RIGHT
from hrl_highway.envs.traffic import idm_acceleration

CAR = 5.0  # [m] highway-env's car length: centres CAR apart touch


@pytest.mark.parametrize(("cars", "ego_y_offset", "kind"), [
    ([(RIGHT, 4.0, 25.0)], 0.0, "rear_end"),  # the car ahead in the ego car's lane
    ([(RIGHT, -4.0, 25.0)], 0.0, "hit_from_behind"),  # the car behind in its lane
    ([(LEFT, 1.0, 25.0)], -1.84, "side"),  # a car of the other lane, which the ego car's body reaches
])
def test_the_first_collision_is_classified_by_where_the_other_car_is(cars, ego_y_offset, kind):
    env = make(DRIVING_TASK)
    scene(env, cars, ego_y=env.road.lane_center(RIGHT) + ego_y_offset)
    assert env.vehicle.crashed and env.collision_kind == kind
    assert env._info(None)["collision_kind"] == kind
    scene(env, [(RIGHT, 60.0, 25.0)], ego_lane=RIGHT)
    env.collision_kind = None
    env.refresh()
    assert not env.vehicle.crashed and env._info(None)["collision_kind"] is None


def test_gap_acceptance_is_mobils_safety_criterion_for_the_follower_and_the_ego_car():
    env = make(DRIVING_TASK)
    # free left lane within sensing: acceptable
    scene(env, [(LEFT, 150.0, 30.0), (LEFT, -150.0, 30.0)], ego_lane=RIGHT, ego_speed=25.0)
    assert gap_acceptable(env, LEFT)
    # a fast car 10 m behind in the left lane would have to brake hard behind the ego car
    scene(env, [(LEFT, 150.0, 30.0), (LEFT, -10.0 - CAR, 33.0)], ego_lane=RIGHT, ego_speed=25.0)
    follower, _ = imposed_decelerations(env, LEFT)
    assert follower > MAX_BRAKING_IMPOSED and not gap_acceptable(env, LEFT)
    # a slow car 8 m ahead in the left lane: the ego car would have to brake hard behind it
    scene(env, [(LEFT, 8.0 + CAR, 15.0), (LEFT, -150.0, 25.0)], ego_lane=RIGHT, ego_speed=30.0)
    assert imposed_decelerations(env, LEFT)[1] > MAX_BRAKING_IMPOSED and not gap_acceptable(env, LEFT)
    # a car beside the ego car: no gap at all
    scene(env, [(LEFT, 1.0, 25.0)], ego_lane=RIGHT)
    assert not gap_acceptable(env, LEFT)


def test_the_prediction_is_the_traffic_models_and_short_time_gaps_are_refused():
    env = make(DRIVING_TASK)
    # 40 m behind at 30 m/s with the ego car at 25 m/s: highway-env's IDM would brake hard, our traffic does not
    scene(env, [(LEFT, 150.0, 30.0), (LEFT, -40.0 - CAR, 30.0)], ego_lane=RIGHT, ego_speed=25.0)
    assert imposed_decelerations(env, LEFT, idm_acceleration)[0] > MAX_BRAKING_IMPOSED
    assert imposed_decelerations(env, LEFT)[0] <= MAX_BRAKING_IMPOSED and gap_acceptable(env, LEFT)
    # a follower 20 m behind at the ego car's speed brakes for nothing, but leaves a time gap of 0.8 s
    scene(env, [(LEFT, 150.0, 25.0), (LEFT, -20.0 - CAR, 25.0)], ego_lane=RIGHT, ego_speed=25.0)
    assert imposed_decelerations(env, LEFT)[0] <= MAX_BRAKING_IMPOSED
    assert not gap_acceptable(env, LEFT) and gap_acceptable(env, LEFT, min_time_gap=0.5)


def test_an_opening_gap_may_be_shorter_than_a_closing_one():
    env = make(DRIVING_TASK)
    # a follower 14 m behind at 20 m/s (0.7 s) while the ego car drives 25 m/s: the gap behind opens
    scene(env, [(LEFT, 150.0, 30.0), (LEFT, -14.0 - CAR, 20.0)], ego_lane=RIGHT, ego_speed=25.0)
    assert imposed_decelerations(env, LEFT)[0] <= MAX_BRAKING_IMPOSED
    assert not gap_acceptable(env, LEFT) and gap_acceptable(env, LEFT, opening_time_gap=0.5)
    assert not gap_acceptable(env, LEFT, opening_time_gap=0.75)  # 0.7 s is under it
    # the same time gap behind a follower as fast as the ego car closes as the car moves over: refused either way
    scene(env, [(LEFT, 150.0, 30.0), (LEFT, -17.5 - CAR, 25.0)], ego_lane=RIGHT, ego_speed=25.0)
    assert not gap_acceptable(env, LEFT, opening_time_gap=0.5) and gap_acceptable(env, LEFT, min_time_gap=0.5)
    # ahead: a leader 17.5 m ahead (0.7 s at the ego car's 25 m/s) that drives 30 m/s opens the gap, at 25 m/s not
    scene(env, [(LEFT, 17.5 + CAR, 30.0), (LEFT, -150.0, 25.0)], ego_lane=RIGHT, ego_speed=25.0)
    assert not gap_acceptable(env, LEFT) and gap_acceptable(env, LEFT, opening_time_gap=0.5)
    scene(env, [(LEFT, 17.5 + CAR, 25.0), (LEFT, -150.0, 25.0)], ego_lane=RIGHT, ego_speed=25.0)
    assert not gap_acceptable(env, LEFT, opening_time_gap=0.5)


def test_a_gap_behind_opens_only_below_the_target_lanes_upper_limit():
    env = make(DRIVING_TASK)
    upper = env.lane_limits_kmh[RIGHT][1] / 3.6  # [m/s] 100 km/h: the ego car back from the left lane slows to it
    # the ego car at 32 m/s returns to the right lane; a follower 12 m behind (0.5 s) slower than the lane's limit
    scene(env, [(RIGHT, 150.0, 25.0), (RIGHT, -12.0 - CAR, upper - 3.0)], ego_lane=LEFT, ego_speed=32.0)
    assert imposed_decelerations(env, RIGHT)[0] <= MAX_BRAKING_IMPOSED
    assert gap_acceptable(env, RIGHT, opening_time_gap=0.45)
    # slower than the ego car but faster than the lane's limit: the gap closes once the ego car is down to the limit
    scene(env, [(RIGHT, 150.0, 25.0), (RIGHT, -13.5 - CAR, upper + 1.0)], ego_lane=LEFT, ego_speed=32.0)
    assert imposed_decelerations(env, RIGHT)[0] <= MAX_BRAKING_IMPOSED
    assert not gap_acceptable(env, RIGHT, opening_time_gap=0.45) and gap_acceptable(env, RIGHT, min_time_gap=0.45)


def test_the_safe_masks_opening_time_gap_is_a_config_key():
    def masks(opening: float | None) -> list[bool]:
        config = {"maneuver_policies": stand_in_policies(), "start_lane": "right", "mask": "safe"}
        if opening is not None:
            config["mask_opening_time_gap"] = opening
        env = gym.make("hrl_highway/ManeuverSelection-v0", config=config)
        env.reset(seed=0)
        scene(env.unwrapped.task, [(LEFT, 150.0, 30.0), (LEFT, -14.0 - CAR, 20.0)], ego_lane=RIGHT, ego_speed=25.0)
        return env.unwrapped.action_masks().tolist()

    assert masks(None) == masks(1.0) == [True, False, False]  # the default: 1 s, opening or not
    assert masks(0.5) == [True, True, False]
    with pytest.raises(ValueError, match="mask_opening_time_gap"):
        masks(-0.5)


def test_the_safe_mask_masks_a_lane_change_into_an_unsafe_gap_and_the_lanes_mask_does_not():
    masks = {}
    for mask in ("lanes", "safe"):
        env = gym.make("hrl_highway/ManeuverSelection-v0", config={"maneuver_policies": stand_in_policies(),
                                                                  "start_lane": "right", "mask": mask})
        env.reset(seed=0)
        task = env.unwrapped.task
        scene(task, [(LEFT, 150.0, 30.0), (LEFT, -10.0 - CAR, 33.0)], ego_lane=RIGHT, ego_speed=25.0)
        masks[mask] = env.unwrapped.action_masks().tolist()
        scene(task, [(LEFT, 150.0, 30.0), (LEFT, -150.0, 30.0)], ego_lane=RIGHT, ego_speed=25.0)
        assert env.unwrapped.action_masks().tolist() == [True, True, False]  # a safe gap: allowed by both
    assert masks == {"lanes": [True, True, False], "safe": [True, False, False]}
    with pytest.raises(ValueError, match="'mask'.*'lanes' \\| 'safe'"):
        gym.make("hrl_highway/ManeuverSelection-v0", config={"maneuver_policies": stand_in_policies(), "mask": "ttc"})


def test_courtesy_records_the_new_followers_braking_and_the_time_gaps_while_in_the_target_lane():
    env = make(DRIVING_TASK)
    courtesy = LaneChangeCourtesy(LEFT)
    scene(env, [(LEFT, 40.0 + CAR, 25.0), (LEFT, -20.0 - CAR, 30.0, -3.0)], ego_lane=RIGHT, ego_speed=25.0)
    courtesy.update(env)  # still in its own lane: nothing to judge
    assert courtesy.steps == 0 and courtesy.courteous
    scene(env, [(LEFT, 40.0 + CAR, 25.0), (LEFT, -20.0 - CAR, 30.0, -3.0)], ego_y=1.0, ego_speed=25.0)
    courtesy.update(env)
    assert courtesy.steps == 1
    assert courtesy.follower_max_braking == pytest.approx(3.0)
    assert courtesy.min_time_gap_behind == pytest.approx(20.0 / 30.0)
    assert courtesy.min_time_gap_ahead == pytest.approx(40.0 / 25.0)
    assert not courtesy.courteous  # 3 m/s^2 of braking imposed
    info = courtesy.as_info()
    assert info["follower_max_braking"] == pytest.approx(3.0) and info["courteous"] is False


def test_a_lane_change_episode_reports_its_courtesy_at_its_end():
    env = gym.make(LANE_CHANGE_LEFT, config={"handover_policy": stand_in_policies()["lane_keeping_left"]})
    env.reset(seed=3)
    policy = stand_in_policies()["lane_change_left"]
    obs, _ = env.reset(seed=3)
    while True:
        obs, _, terminated, truncated, info = env.step(policy(obs))
        if terminated or truncated:
            break
    assert {"follower_max_braking", "min_time_gap_behind_s", "min_time_gap_ahead_s", "courteous"} <= set(info)
    assert env.unwrapped.courtesy.steps > 0 and np.isfinite(info["follower_max_braking"])


def _approach_masks(destination_lane: int, ego_lane: int, distance: float, gap_behind: float, mask: str = "safe",
                    approach: float = 450.0) -> list[bool]:
    env = gym.make("hrl_highway/ManeuverSelection-v0", config={"maneuver_policies": stand_in_policies(),
                                                              "mask": mask, "destination_approach": approach})
    env.reset(seed=0)
    task = env.unwrapped.task
    task.destination_lane = destination_lane
    other = LEFT if ego_lane == RIGHT else RIGHT
    x = task.destination_x - distance
    scene(task, [(other, x + 150.0, 30.0), (other, x - gap_behind - CAR, 33.0)], ego_x=x, ego_lane=ego_lane,
          ego_speed=30.0)
    return env.unwrapped.action_masks().tolist()


@pytest.mark.parametrize("mask", ["lanes", "safe"])
def test_within_the_destination_approach_the_master_heads_for_the_destination_lane(mask):
    # in the destination's lane: no change away from it inside the approach, the usual masks outside it
    assert _approach_masks(RIGHT, RIGHT, 400.0, 150.0, mask) == [True, False, False]
    assert _approach_masks(RIGHT, RIGHT, 500.0, 150.0, mask) == [True, True, False]
    # in the other lane with a safe gap: only the change back inside the approach
    assert _approach_masks(RIGHT, LEFT, 400.0, 150.0, mask) == [False, False, True]
    assert _approach_masks(RIGHT, LEFT, 500.0, 150.0, mask) == [True, False, True]
    assert _approach_masks(LEFT, RIGHT, 400.0, 150.0, mask) == [False, True, False]
    # off (the paper): nothing changes
    assert _approach_masks(RIGHT, RIGHT, 400.0, 150.0, mask, approach=0.0) == [True, True, False]


def test_within_the_destination_approach_driving_in_lane_stays_allowed_while_the_gap_back_is_unsafe():
    assert _approach_masks(RIGHT, LEFT, 400.0, 10.0, "safe") == [True, False, False]
    assert _approach_masks(RIGHT, LEFT, 400.0, 10.0, "lanes") == [False, False, True]
    with pytest.raises(ValueError, match="destination_approach"):
        gym.make("hrl_highway/ManeuverSelection-v0", config={"maneuver_policies": stand_in_policies(),
                                                            "destination_approach": -1.0})


def test_within_the_approach_the_change_back_may_need_harder_braking_of_the_ego_car_only():
    def masks(distance: float, bound: float, follower_gap: float = 150.0) -> list[bool]:
        env = gym.make("hrl_highway/ManeuverSelection-v0", config={
            "maneuver_policies": stand_in_policies(), "mask": "safe", "destination_approach": 450.0,
            "approach_ego_braking": bound})
        env.reset(seed=0)
        task = env.unwrapped.task
        task.destination_lane = RIGHT
        x = task.destination_x - distance
        # a slower car 38 m ahead in the destination's (right) lane: the ego car at 30 m/s would brake about 3 m/s^2
        scene(task, [(RIGHT, x + 38.0 + CAR, 16.0), (RIGHT, x - follower_gap - CAR, 33.0)], ego_x=x,
              ego_lane=LEFT, ego_speed=30.0)
        assert MAX_BRAKING_IMPOSED < imposed_decelerations(task, RIGHT)[1] < 4.0
        return env.unwrapped.action_masks().tolist()

    assert masks(400.0, MAX_BRAKING_IMPOSED) == [True, False, False]  # MOBIL's bound: masked
    assert masks(400.0, 4.0) == [False, False, True]  # the approach's bound: the change back, and only it
    assert masks(500.0, 4.0) == [True, False, False]  # outside the approach MOBIL's bound holds
    # only the ego car's bound is relaxed: a fast car 12 m behind still masks the change back
    assert masks(400.0, 4.0, follower_gap=12.0) == [True, False, False]
    with pytest.raises(ValueError, match="approach_ego_braking"):
        gym.make("hrl_highway/ManeuverSelection-v0", config={"maneuver_policies": stand_in_policies(),
                                                            "approach_ego_braking": -1.0})


def test_within_the_approach_the_change_back_may_have_its_own_opening_time_gap():
    def masks(distance: float, opening: float | None, follower_speed: float = 20.0) -> list[bool]:
        config = {"maneuver_policies": stand_in_policies(), "mask": "safe", "destination_approach": 450.0}
        if opening is not None:
            config["approach_opening_time_gap"] = opening
        env = gym.make("hrl_highway/ManeuverSelection-v0", config=config)
        env.reset(seed=0)
        task = env.unwrapped.task
        task.destination_lane = RIGHT
        x = task.destination_x - distance
        # a follower 14 m behind in the destination's (right) lane: 0.7 s at 20 m/s, the ego car at 25 m/s
        scene(task, [(RIGHT, x + 150.0, 25.0), (RIGHT, x - 14.0 - CAR, follower_speed)], ego_x=x, ego_lane=LEFT,
              ego_speed=25.0)
        return env.unwrapped.action_masks().tolist()

    assert masks(400.0, None) == [True, False, False]  # the default: the mask's own 1 s
    assert masks(400.0, 0.5) == [False, False, True]  # the gap opens: 0.7 s pass, and the change back is taken
    assert masks(500.0, 0.5) == [True, False, False]  # outside the approach the mask's own rule holds
    assert masks(400.0, 0.5, follower_speed=25.0) == [True, False, False]  # a follower as fast: the gap closes
    with pytest.raises(ValueError, match="approach_opening_time_gap"):
        masks(400.0, -1.0)


@pytest.mark.parametrize("env_id", ["hrl_highway/LaneChangeLeft-v0", "hrl_highway/LaneChangeRight-v0"])
def test_a_lane_change_started_in_an_acceptable_gap_starts_where_the_safety_mask_allows_it(env_id):
    gated = gym.make(env_id, config={"start_in_acceptable_gap": True, "traffic_density": 20.0})
    plain = gym.make(env_id, config={"traffic_density": 20.0})
    redrawn = 0
    for seed in range(20):
        gated.reset(seed=seed)
        plain.reset(seed=seed)
        world = gated.unwrapped
        assert gap_acceptable(world, world.TARGET_LANE)
        redrawn += world.start_draws > 1
        if world.start_draws == 1:  # the first draw was acceptable: the same scene as without the rule
            assert world.traffic.x.tolist() == plain.unwrapped.traffic.x.tolist()
    assert redrawn > 0  # dense traffic: some first draws were redrawn
    with pytest.raises(ValueError, match="start_in_acceptable_gap"):
        gym.make(env_id, config={"start_in_acceptable_gap": "yes"})


@pytest.mark.parametrize("env_id", ["hrl_highway/LaneChangeLeft-v0", "hrl_highway/LaneChangeRight-v0"])
def test_a_lane_change_started_off_centre_starts_within_the_offset_in_the_same_traffic(env_id):
    shifted = gym.make(env_id, config={"start_offset": 0.5})
    plain = gym.make(env_id)
    offsets = []
    for seed in range(20):
        shifted.reset(seed=seed)
        plain.reset(seed=seed)
        world, reference = shifted.unwrapped, plain.unwrapped
        offset = world.vehicle.y - world.road.lane_center(world.SOURCE_LANE)
        offsets.append(offset)
        assert abs(offset) <= 0.5
        assert world.traffic.x.tolist() == reference.traffic.x.tolist()  # drawn after the traffic
        # the indicators see the shifted car: its distance to the left edge line moved by the offset
        assert world.indicators()["D_L"] - reference.indicators()["D_L"] == pytest.approx(offset)
    assert min(offsets) < -0.1 and max(offsets) > 0.1  # both sides drawn
    with pytest.raises(ValueError, match="start_offset"):
        gym.make(env_id, config={"start_offset": -0.1})
    with pytest.raises(ValueError, match="start_offset"):
        gym.make(env_id, config={"start_offset": 1.5})
