"""Each action moves the right state the right way; clipping holds; the bicycle model is stable."""

from __future__ import annotations

import math

import numpy as np
import pytest
from env_helpers import LANE_KEEPING, make, scene

from hrl_highway.envs.ego import ACCELERATION_INCREMENTS, STEERING_INCREMENTS_DEG, BicycleParameters, EgoCar
from hrl_highway.envs.road import TwoLaneHighway


def lone_ego(speed=25.0, **config):
    env = make(LANE_KEEPING, noise_scale=0.0, lane="right", **config)
    scene(env, [], ego_x=0.0, ego_lane=1, ego_speed=speed)
    return env


def test_increment_tables_are_the_papers():
    np.testing.assert_allclose(STEERING_INCREMENTS_DEG, np.arange(-4, 5) * 0.2)
    np.testing.assert_allclose(ACCELERATION_INCREMENTS, np.arange(-4, 5) * 0.05)


@pytest.mark.parametrize("index", range(9))
def test_steering_index_adds_its_increment(index):
    env = lone_ego()
    env.step([index, 4])
    assert math.degrees(env.vehicle.steering) == pytest.approx(STEERING_INCREMENTS_DEG[index])
    assert env.vehicle.acceleration == 0.0


@pytest.mark.parametrize("index", range(9))
def test_acceleration_index_adds_its_increment(index):
    env = lone_ego()
    env.step([4, index])
    assert env.vehicle.acceleration == pytest.approx(ACCELERATION_INCREMENTS[index])
    assert env.vehicle.steering == 0.0


def test_states_are_clipped_to_their_limits():
    env = lone_ego(steering_limit=5.0, acceleration_limits=[-4.0, 2.0])
    ego = env.vehicle
    for _ in range(30):  # 30 x 0.8 deg would be 24 deg
        ego.apply_increments(8, 8)
    assert math.degrees(ego.steering) == pytest.approx(5.0)
    assert ego.acceleration == pytest.approx(2.0)
    for _ in range(60):
        ego.apply_increments(0, 0)
    assert math.degrees(ego.steering) == pytest.approx(-5.0)
    assert ego.acceleration == pytest.approx(-4.0)


def test_positive_acceleration_speeds_up_and_braking_stops_without_reversing():
    env = lone_ego(speed=20.0)
    for _ in range(20):
        env.step([4, 8])  # +0.2 per step up to 3 m/s^2 (clipped after 15 steps)
    assert env.vehicle.acceleration == pytest.approx(3.0)
    assert env.vehicle.u > 20.5
    ego = env.vehicle
    ego.u, ego.acceleration = 1.0, -6.0
    for _ in range(40):
        ego.step(1 / 40)
    assert ego.u == 0.0  # no reversing
    x = ego.x
    ego.step(1 / 40)
    assert ego.x == x


def test_positive_steering_turns_towards_the_right_hand_side():
    env = lone_ego(speed=25.0)
    y0 = env.vehicle.y
    for _ in range(3):
        env.step([6, 4])  # +0.4 deg per step
    for _ in range(20):
        env.step([4, 4])
    assert env.vehicle.psi > 0.0
    assert env.vehicle.y > y0
    assert env.indicators()["phi"] > 0.0


def steady_yaw_rate(u: float, delta: float) -> float:
    """Linear single-track steady state: r = u delta / (L + K u^2), K the understeer gradient."""
    p = BicycleParameters()
    c_f, c_r = -p.front_cornering_stiffness, -p.rear_cornering_stiffness
    wheelbase = p.front_axle_to_cg + p.rear_axle_to_cg
    k_us = p.mass / wheelbase * (p.rear_axle_to_cg / c_f - p.front_axle_to_cg / c_r)
    return u * delta / (wheelbase + k_us * u * u)


@pytest.mark.parametrize("speed_kmh", [5.0, 60.0, 130.0])
def test_bicycle_model_converges_to_the_steady_state_yaw_rate(speed_kmh):
    road = TwoLaneHighway()
    u = speed_kmh / 3.6
    ego = EgoCar(road, [0.0, 0.0], speed=u)
    ego.steering = math.radians(0.5)
    for _ in range(40 * 10):
        ego.step(1 / 40)
    assert ego.yaw_rate == pytest.approx(steady_yaw_rate(u, ego.steering), rel=1e-3)


def test_bicycle_model_at_40_hz_tracks_a_fine_step_reference_from_standstill_to_130_kmh():
    road = TwoLaneHighway()
    coarse, fine = EgoCar(road, [0.0, 0.0], speed=0.0), EgoCar(road, [0.0, 0.0], speed=0.0)
    substeps = 100
    worst = 0.0
    for k in range(40 * 13):  # 13 s at 3 m/s^2: 0 to 140 km/h
        steering = math.radians(1.0) * math.sin(k / 40.0)
        for car in (coarse, fine):
            car.steering, car.acceleration = steering, 3.0
        coarse.step(1 / 40)
        for _ in range(substeps):
            fine.step(1 / 40 / substeps)
        assert all(np.isfinite([coarse.x, coarse.y, coarse.psi, coarse.u, coarse.v_lat, coarse.yaw_rate]))
        worst = max(worst, abs(coarse.yaw_rate - fine.yaw_rate))
    assert coarse.u * 3.6 >= 130.0
    assert worst < 0.05 * max(abs(fine.yaw_rate), 0.05)  # within 5 % of the reference's yaw rate scale
    assert abs(coarse.y - fine.y) < 0.5


def test_standstill_with_steering_does_not_move():
    road = TwoLaneHighway()
    ego = EgoCar(road, [0.0, 0.0], speed=0.0)
    ego.steering = math.radians(10.0)
    for _ in range(200):
        ego.step(1 / 40)
    assert (ego.x, ego.y, ego.psi, ego.v_lat, ego.yaw_rate) == (0.0, 0.0, 0.0, 0.0, 0.0)


def test_random_start_is_inside_the_lane_limits_and_in_a_safe_gap():
    for seed in range(20):
        env = make(LANE_KEEPING, seed=seed, lane="left")
        ind = env.indicators()
        assert 100.0 <= ind["V"] <= 120.0
        assert ind["L_C"] == 0.0 and ind["D_L"] == pytest.approx(3.75 / 2)
        assert ind["D_LF"] > 5.0 and ind["D_LB"] > 5.0
        assert not env.vehicle.crashed
    speeds = [make(LANE_KEEPING, seed=s, lane="right").indicators()["V"] for s in range(20)]
    assert min(speeds) >= 60.0 and max(speeds) <= 100.0 and np.std(speeds) > 5.0


def full_throttle(env, steps):
    """Ask for the largest acceleration increment for ``steps`` steps; the fastest speed reached [km/h]."""
    fastest = 0.0
    for _ in range(steps):
        env.step([4, 8])
        fastest = max(fastest, env.vehicle.u * 3.6)
    return fastest


def test_speed_limiter_keeps_the_car_from_accelerating_past_its_lanes_upper_limit():
    limited = lone_ego(speed=90.0 / 3.6, speed_limiter=1.0)  # the right lane: 60-100 km/h
    assert full_throttle(limited, 800) <= 100.0
    assert limited.vehicle.u * 3.6 > 99.0  # it approaches the limit
    unlimited = lone_ego(speed=90.0 / 3.6)
    assert full_throttle(unlimited, 800) > 130.0  # the paper's car: no limiter


def test_speed_limiter_follows_the_lane_the_car_is_in():
    env = lone_ego(speed=90.0 / 3.6, speed_limiter=1.0)
    env.vehicle.y = env.road.lane_center(0)  # now in the left lane: 100-120 km/h
    env.refresh()
    assert 119.0 < full_throttle(env, 1200) <= 120.0


def test_speed_limiter_cuts_the_drive_above_the_limit_but_never_brakes():
    env = lone_ego(speed=110.0 / 3.6, speed_limiter=1.0)  # 10 km/h over the right lane's limit
    for _ in range(10):
        env.step([4, 8])
    assert env.vehicle.acceleration == 0.0  # no drive above the limit: it coasts
    assert env.vehicle.u * 3.6 == pytest.approx(110.0)
    for _ in range(10):
        env.step([4, 0])  # braking is the driver's, and untouched
    assert env.vehicle.acceleration == pytest.approx(-2.0)


@pytest.mark.parametrize("kmh", [60.0, 120.0])
@pytest.mark.parametrize("lateral_acceleration", [1.0, 4.0])
def test_steady_state_steering_corners_at_the_lateral_acceleration_asked(kmh, lateral_acceleration):
    params = BicycleParameters()
    car = EgoCar(TwoLaneHighway(), [0.0, 0.0], speed=kmh / 3.6)
    car.steering = params.steady_state_steering(lateral_acceleration, kmh / 3.6)
    for _ in range(2000):  # 50 s at 40 Hz: the yaw rate settles
        car.step(1.0 / 40.0)
    # steady cornering: the lateral acceleration is the speed times the yaw rate
    assert car.u * car.yaw_rate == pytest.approx(lateral_acceleration, rel=1e-3)


def hard_steer(env, steps):
    """Ask for the largest steering increment for ``steps`` steps; the largest front-wheel angle [rad] and lateral
    acceleration [m/s^2] reached (in the car's frame: the lateral speed's change plus speed times yaw rate)."""
    angle = lateral = 0.0
    car = env.vehicle
    for _ in range(steps):
        v = car.v_lat
        env.step([8, 4])
        angle = max(angle, car.steering)
        lateral = max(lateral, (car.v_lat - v) / env.dt + car.u * car.yaw_rate)
    return angle, lateral


@pytest.mark.parametrize("kmh", [60.0, 120.0])
def test_lateral_acceleration_limiter_holds_the_steering_within_steady_cornering_at_the_limit(kmh):
    limited = lone_ego(speed=kmh / 3.6, lateral_acceleration_limit=4.0)
    angle, lateral = hard_steer(limited, 20)
    assert angle == pytest.approx(BicycleParameters().steady_state_steering(4.0, kmh / 3.6))
    assert lateral <= 4.0 * 1.02  # the yaw rate approaches, and hardly overshoots, the steady state
    free = lone_ego(speed=kmh / 3.6)  # the paper's car: the linear tyres give what is asked
    free_angle, free_lateral = hard_steer(free, 20)
    assert free_angle > 2 * angle and free_lateral > 2 * 4.0


def test_lateral_acceleration_limit_outside_its_range_is_refused_by_name():
    with pytest.raises(ValueError, match="lateral_acceleration_limit"):
        make(LANE_KEEPING, lateral_acceleration_limit=-1.0)
