"""Indicators in hand-built scenes equal hand-computed values; noise has the right bounds and spread."""

from __future__ import annotations

import math

import numpy as np
import pytest
from env_helpers import DRIVING_TASK, LANE_CHANGE_LEFT, LANE_KEEPING, make, scene

from hrl_highway.envs.indicators import (
    INPUT_OFFSET,
    INPUT_SCALE,
    MAX_NOISE,
    NAMES,
    SUBSETS,
    from_network_input,
)

W = 3.75  # lane width [m]


def build(env_id=LANE_KEEPING, noise_scale=0.0, **config):
    env = make(env_id, noise_scale=noise_scale, **config)
    cars = [
        (1, 40.0, 20.0, -0.5),  # right lane ahead
        (1, -30.0, 27.0, 0.3),  # right lane behind
        (0, 60.0, 30.0, 0.1),  # left lane ahead
        (0, -300.0, 30.0, 0.0),  # left lane behind, beyond the sensing range
    ]
    scene(env, cars, ego_x=0.0, ego_y=W + 0.3, ego_speed=25.0)
    ego = env.vehicle
    ego.steering, ego.acceleration, ego.psi = math.radians(2.0), 0.5, math.radians(1.0)
    env.refresh()
    return env


def test_indicators_equal_hand_computed_values():
    env = build()
    ind = env.indicators()
    assert list(ind) == list(NAMES) and len(ind) == 26
    expected = {
        "delta": 2.0, "V": 90.0, "A": 0.5, "phi": 1.0,
        "D_L": W + 0.3 + W / 2, "D_M": 0.3 + W / 2, "D_R": 1.5 * W - W - 0.3, "L_C": 1.0,
        "V_LU": 120.0, "V_LL": 100.0, "V_RU": 100.0, "V_RL": 60.0,
        # bumper-to-bumper gaps: centre distance minus two half lengths of 2.5 m
        "D_RF": 35.0, "V_RF": 72.0, "A_RF": -0.5,
        "D_RB": 25.0, "V_RB": 97.2, "A_RB": 0.3,
        "D_LF": 55.0, "V_LF": 108.0, "A_LF": 0.1,
        # absent within range: a phantom at the sensing range at the lane's upper limit
        "D_LB": 200.0, "V_LB": 120.0, "A_LB": 0.0,
        "L_D": float(env.destination_lane), "D_D": env.destination_x,
    }
    for name, value in expected.items():
        assert ind[name] == pytest.approx(value, abs=1e-9), name


def test_car_alongside_gives_a_negative_gap_and_an_empty_lane_gives_phantoms():
    env = make(LANE_KEEPING, noise_scale=0.0, lane="right")
    scene(env, [(0, 2.0, 26.0)], ego_x=0.0, ego_lane=1, ego_speed=25.0)
    ind = env.indicators()
    assert ind["D_LF"] == pytest.approx(-3.0)  # 2 m ahead, overlapping by 3 m
    assert ind["V_LF"] == pytest.approx(26.0 * 3.6)
    for slot in ("RF", "RB", "LB"):
        limit = 100.0 if slot.startswith("R") else 120.0
        assert (ind[f"D_{slot}"], ind[f"V_{slot}"], ind[f"A_{slot}"]) == (200.0, limit, 0.0)


def test_lane_lines_distances_follow_the_documented_signs():
    env = make(LANE_KEEPING, noise_scale=0.0, lane="left")
    scene(env, [], ego_x=0.0, ego_y=-0.5)  # left lane, 0.5 m left of its centre
    ind = env.indicators()
    assert ind["D_L"] == pytest.approx(W / 2 - 0.5)
    assert ind["D_M"] == pytest.approx(-0.5 - W / 2)  # negative in the left lane
    assert ind["D_R"] == pytest.approx(1.5 * W + 0.5)
    assert ind["L_C"] == 0.0


@pytest.mark.parametrize(
    ("env_id", "config", "lateral", "longitudinal"),
    [
        (LANE_KEEPING, {"lane": "right"}, "lk_right_sp", "lk_right_ap"),
        (LANE_KEEPING, {"lane": "left"}, "lk_left_sp", "lk_left_ap"),
        (LANE_CHANGE_LEFT, {}, "lane_change_left", "lane_change_left"),
        (DRIVING_TASK, {}, "master", "master"),
    ],
)
def test_observation_without_noise_is_the_exact_subset(env_id, config, lateral, longitudinal):
    env = build(env_id, **config)
    obs = env.observation_type.observe()
    values = env.indicator_values()
    for key, subset in (("lateral", lateral), ("longitudinal", longitudinal)):
        indices = SUBSETS[subset]
        expected = (values[indices] - INPUT_OFFSET[indices]) / INPUT_SCALE[indices]
        np.testing.assert_array_equal(obs[key], expected.astype(np.float32))
        np.testing.assert_allclose(from_network_input(obs[key], indices), values[indices], rtol=1e-6)


def test_network_inputs_are_offset_and_scaled():
    """Speeds (V - 90 km/h) / 30, gaps [m] / 10, the destination distance [m] / 1000, the rest as they are."""
    scale = dict(zip(NAMES, INPUT_SCALE, strict=True))
    offset = dict(zip(NAMES, INPUT_OFFSET, strict=True))
    for name in ("V", "V_LU", "V_RB"):
        assert (scale[name], offset[name]) == (30.0, 90.0)
    assert scale["D_LF"] == scale["D_RB"] == 10.0 and scale["D_D"] == 1000.0
    for name in ("delta", "phi", "D_M", "A_LF", "L_C", "D_LF", "D_D"):
        assert offset[name] == 0.0
    assert scale["delta"] == scale["phi"] == scale["D_M"] == scale["A_LF"] == scale["L_C"] == 1.0
    env = build(DRIVING_TASK)
    obs = env.observation_type.observe()["lateral"]
    assert np.all(np.abs(obs) <= 20.5), dict(zip(NAMES, obs, strict=True))  # at most a gap at the 200 m sensing range


def test_lk_right_lateral_subset_is_delta_v_a_phi_dm_dr():
    env = build(LANE_KEEPING, lane="right")
    obs = env.observation_type.observe()
    ind = env.indicators()
    np.testing.assert_allclose(obs["lateral"] * np.array([1, 30, 1, 1, 1, 1]) + np.array([0, 90, 0, 0, 0, 0]),
                               [ind[n] for n in ("delta", "V", "A", "phi", "D_M", "D_R")], rtol=1e-6)


@pytest.mark.parametrize("noise_scale", [1.0, 3.0])
def test_noise_is_uniform_within_the_scaled_bounds(noise_scale):
    env = build(DRIVING_TASK, noise_scale=noise_scale)
    true = env.indicator_values().copy()
    samples = np.array([env.noisy_indicators() for _ in range(6000)])
    noise = samples - true
    amplitude = noise_scale * MAX_NOISE
    assert np.all(np.abs(noise) <= amplitude + 1e-9)
    noisy = amplitude > 0
    # uniform on [-a, a]: mean 0, standard deviation a / sqrt(3), extremes close to +-a
    np.testing.assert_allclose(noise[:, noisy].mean(axis=0), 0.0, atol=0.05 * amplitude[noisy].max())
    np.testing.assert_allclose(noise[:, noisy].std(axis=0), amplitude[noisy] / np.sqrt(3.0), rtol=0.05)
    assert np.all(np.abs(noise[:, noisy]).max(axis=0) > 0.98 * amplitude[noisy])
    np.testing.assert_array_equal(noise[:, ~noisy], 0.0)  # L_C, limits and L_D carry no noise
    assert np.array_equal(env.indicator_values(), true)  # the true state is untouched


def test_noise_touches_observations_only():
    env = build(LANE_KEEPING, noise_scale=5.0, lane="right")
    before = env.indicators()
    for _ in range(10):
        env.observation_type.observe()
    assert env.indicators() == before
