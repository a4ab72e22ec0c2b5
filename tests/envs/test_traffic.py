"""Continuous traffic: collision-free, steady density, neighbours always in range, reproducible."""

from __future__ import annotations

import numpy as np
import pytest
from env_helpers import DRIVING_TASK, LANE_KEEPING, make, scene

from hrl_highway.envs.controllers import LaneKeepingController
from hrl_highway.envs.traffic import CAR_LENGTH, MIN_SPAWN_GAP, idm_acceleration, toledo_acceleration

TEN_MINUTES = 40 * 600  # steps


@pytest.mark.parametrize("model", ["toledo", "idm"])
@pytest.mark.parametrize("lane", ["left", "right"])
def test_ten_minute_drive_without_traffic_collisions(model, lane):
    env = make(LANE_KEEPING, seed=3, lane=lane, traffic_model=model, duration=TEN_MINUTES)
    controller = LaneKeepingController(lane)
    obs = env.observation_type.observe()
    traffic = env.traffic
    n = traffic.cars_per_lane
    lanes_of = {}
    counts, min_gap = [], np.inf
    for _ in range(TEN_MINUTES):
        obs, _, terminated, truncated, _ = env.step(controller(obs))
        min_gap = min(min_gap, traffic.min_gap())
        x = env.vehicle.x
        counts.append([traffic.count(k, x - traffic.window[0], x + traffic.window[1]) for k in (0, 1)])
        ind = env.indicators()
        assert max(ind["D_LF"], ind["D_LB"], ind["D_RF"], ind["D_RB"]) < traffic.sensing_range
        for car_id, car_lane in zip(traffic.ids.tolist(), traffic.lane.tolist(), strict=True):
            assert lanes_of.setdefault(car_id, car_lane) == car_lane  # traffic never changes lanes
        if terminated or truncated:
            break
    assert truncated and not env.vehicle.crashed  # the stand-in controller drove all ten minutes
    assert min_gap > 0.0  # no traffic-traffic collision
    counts = np.array(counts)
    assert counts.min() >= 0.3 * n and counts.max() <= 2.0 * n  # density stays within a band
    assert 0.6 * n <= counts.mean() <= 1.4 * n
    assert len(lanes_of) > 2 * n  # cars were spawned and removed as the ego car moved


@pytest.mark.parametrize("seed", range(5))
def test_reset_places_cars_without_overlap_and_with_desired_speeds_in_lane_limits(seed):
    env = make(DRIVING_TASK, seed=seed, traffic_density=40.0)
    traffic = env.traffic
    assert traffic.min_gap() >= 5.0  # spawned cars (at reset MIN_SPAWN_GAP, later the safe gap) never overlap
    for lane, (lo, hi) in enumerate(env.lane_limits_kmh):
        sl = traffic.lane_slice(lane)
        assert np.all(np.diff(traffic.x[sl]) >= CAR_LENGTH)
        assert np.all((traffic.v_des[sl] * 3.6 >= lo - 1e-9) & (traffic.v_des[sl] * 3.6 <= hi + 1e-9))
        assert np.all(traffic.v[sl] <= traffic.v_des[sl] + 1e-9)
    assert not env.vehicle.crashed
    assert MIN_SPAWN_GAP >= 5.0


def test_density_sets_the_number_of_cars_per_lane():
    assert make(DRIVING_TASK, traffic_density=10.0).traffic.cars_per_lane == 5
    assert make(DRIVING_TASK, traffic_density=30.0, traffic_window=[300.0, 200.0]).traffic.cars_per_lane == 15
    assert make(DRIVING_TASK, traffic_density=0.0).traffic.cars_per_lane == 0


def test_same_seed_same_trajectory_and_another_seed_another():
    def rollout(seed):
        env = make(DRIVING_TASK, seed=seed)
        rng = np.random.default_rng(0)
        trace = []
        for _ in range(300):
            obs, reward, terminated, truncated, _ = env.step(rng.integers(3, 6, 2))
            trace.append(np.concatenate([obs["lateral"], [reward], env.traffic.x[:5]]))
            if terminated or truncated:
                break
        return np.array(trace)

    a, b, c = rollout(11), rollout(11), rollout(12)
    np.testing.assert_array_equal(a, b)
    assert a.shape != c.shape or not np.array_equal(a, c)


@pytest.mark.parametrize("model", ["toledo", "idm"])
def test_followers_brake_for_a_stopped_ego_car(model):
    env = make(LANE_KEEPING, lane="right", traffic_model=model, traffic_density=0.0, noise_scale=0.0)
    scene(env, [(1, -80.0, 25.0)], ego_lane=1, ego_speed=0.0)
    for _ in range(40 * 20):
        env.step([4, 4])
        assert not env.vehicle.crashed
    follower = int(np.flatnonzero(env.traffic.lane == 1)[0])
    assert env.traffic.v[follower] < 0.5  # it came to a stop behind the ego car
    assert env.vehicle.x - env.traffic.x[follower] - CAR_LENGTH > 0.0


def test_car_following_regimes():
    v = np.array([30.0, 30.0, 30.0, 30.0])
    v_des = np.array([33.0, 33.0, 25.0, 33.0])
    gap = np.array([1e4, 30.0, 1e4, 8.0])  # free, following (1 s), free above desired, emergency
    dv = np.array([0.0, -3.0, 0.0, -10.0])
    a = toledo_acceleration(v, v_des, gap, dv, np.zeros(4))
    assert a[0] > 0  # free flow accelerates towards the desired speed
    assert a[1] < 0  # closing in within the car-following band decelerates
    assert a[2] < 0  # above the desired speed, free flow decelerates normally
    assert a[3] <= -0.5 * 10.0**2 / 8.0 + 1e-9  # emergency: at least the kinematic deceleration
    a_idm = idm_acceleration(v, v_des, gap, dv, np.zeros(4))
    assert a_idm[0] > 0 and a_idm[1] < 0 and a_idm[3] <= a_idm[1]


def test_driving_in_lane_draws_each_episode_s_density_from_its_range():
    """``traffic_density_range`` (driving in lane only): each reset draws the density, so the number of cars per
    lane varies between episodes within the range's bounds; without it every episode has ``traffic_density``."""
    env = make(LANE_KEEPING, traffic_density_range=[0.0, 30.0])
    counts = set()
    for seed in range(20):
        env.reset(seed=seed)
        counts.add(env.traffic.cars_per_lane)
        assert 0 <= env.traffic.cars_per_lane <= make(LANE_KEEPING, traffic_density=30.0).traffic.cars_per_lane
    assert len(counts) >= 5
    assert min(counts) <= 3 < 10 <= max(counts)  # sparse and dense roads both come up
    fixed = make(LANE_KEEPING, traffic_density=12.0)
    fixed_counts = set()
    for seed in range(5):
        fixed.reset(seed=seed)
        fixed_counts.add(fixed.traffic.cars_per_lane)
    assert fixed_counts == {6}  # 12 cars/km on the 500 m window


def test_a_new_car_enters_at_the_first_candidate_spot_with_safe_gaps_no_faster_than_its_leader():
    from hrl_highway.envs.road import TwoLaneHighway
    from hrl_highway.envs.traffic import TrafficFlow

    flow = TrafficFlow(TwoLaneHighway(), np.random.default_rng(0))
    flow.set_cars(lanes=[0, 0, 1], xs=[0.0, 200.0, 50.0], speeds=[30.0, 20.0, 25.0])
    v_des = 33.0
    # 10 m behind the car at 200 m (unsafe), then 100 m: 95 m behind it, 95 m ahead of the car at 0 m
    assert flow._spawn_at_first_safe_spot(0, np.array([190.0, 100.0, 150.0]), v_des)
    lane = flow.lane_slice(0)
    np.testing.assert_array_equal(flow.x[lane], [0.0, 100.0, 200.0])
    assert flow.v[lane][1] == 20.0 and flow.v_des[lane][1] == v_des  # its leader's speed, below its desired one
    # at 100 m the follower at 30 m/s needs 5 + 1.2 * 30 + 10^2 / 6 = 57.7 m behind a car at 20 m/s: 52.5 m is short
    flow.set_cars(lanes=[0, 0], xs=[0.0, 300.0], speeds=[30.0, 20.0])
    assert not flow._spawn_at_first_safe_spot(0, np.array([57.5, 297.0]), v_des)
    assert len(flow.x) == 2
    assert flow._spawn_at_first_safe_spot(0, np.array([57.5, 62.8]), v_des) and 62.8 in flow.x.tolist()
    # an empty lane takes the first candidate at the desired speed
    assert flow._spawn_at_first_safe_spot(1, np.array([-40.0, 0.0]), v_des)
    assert flow.x[flow.lane_slice(1)].tolist() == [-40.0] and flow.v[flow.lane_slice(1)].tolist() == [v_des]


def test_inserting_one_value_is_numpy_insert():
    from hrl_highway.envs.traffic import _inserted

    rng = np.random.default_rng(0)
    for n in range(4):
        values, ids = rng.standard_normal(n), np.arange(n, dtype=np.int64)
        for position in range(n + 1):
            np.testing.assert_array_equal(_inserted(values, position, 2.5), np.insert(values, position, 2.5))
            inserted = _inserted(ids, position, 9)
            assert inserted.dtype == np.int64
            np.testing.assert_array_equal(inserted, np.insert(ids, position, 9))
    assert len(values) == 3  # the input is left as it was
