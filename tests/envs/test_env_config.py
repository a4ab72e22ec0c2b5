"""Bad configuration and bad actions fail at the boundary with clear errors."""

from __future__ import annotations

import math
import pickle
import re

import gymnasium as gym
import numpy as np
import pytest
from env_helpers import DRIVING_TASK, LANE_CHANGE_LEFT, LANE_KEEPING, SCENARIOS, make
from gymnasium.envs.registration import load_env_creator

from hrl_highway.envs import validation as check
from hrl_highway.envs.controllers import LaneKeepingController
from hrl_highway.envs.driving_task import DrivingTaskEnv

MANEUVER_SELECTION = "hrl_highway/ManeuverSelection-v0"
NAN, INF = float("nan"), float("inf")


def non_finite_configs():
    """``(env_id, config, key)``: NaN or an infinity in each numeric config key of every env, including the
    options env (render keys excepted: they are highway-env's and not checked)."""
    for env_id in (*SCENARIOS, MANEUVER_SELECTION):
        defaults = load_env_creator(gym.spec(env_id).entry_point).default_config()
        for key, default in defaults.items():
            if key in DrivingTaskEnv._RENDER_KEYS:
                continue
            if isinstance(default, float):
                values = [(key, NAN), (key, INF), (key, -INF)]
            elif isinstance(default, list) and len(default) == 2 and all(isinstance(v, float) for v in default):
                values = [(key, [NAN, default[1]]), (key, [default[0], INF]), (key, [-INF, default[1]])]
            elif key == "speed_limits":
                values = [(f"{key}.left", {**default, "left": [default["left"][0], bad]}) for bad in (NAN, INF)]
            else:
                continue
            for name, value in values:
                yield pytest.param(env_id, {key: value}, name, id=f"{env_id.split('/')[1]}-{name}-{value!r}")


@pytest.mark.parametrize(
    ("config", "key"),
    [
        ({"bogus_key": 1}, "bogus_key"),
        ({"noise_scale": -0.5}, "noise_scale"),
        ({"noise_scale": "1"}, "noise_scale"),
        ({"traffic_density": -1.0}, "traffic_density"),
        ({"traffic_density": True}, "traffic_density"),
        ({"speed_limits": {"left": [120.0, 100.0], "right": [60.0, 100.0]}}, "speed_limits.left"),
        ({"speed_limits": {"left": [100.0, 120.0]}}, "speed_limits"),
        ({"duration": 10.5}, "duration"),
        ({"traffic_model": "gipps"}, "traffic_model"),
        ({"acceleration_limits": [1.0, 3.0]}, "acceleration_limits"),
        ({"speed_limiter": -1.0}, "speed_limiter"),
        ({"speed_limiter": 41.0}, "speed_limiter"),
        ({"speed_limiter": "on"}, "speed_limiter"),
        ({"policy_frequency": 10}, "policy_frequency"),
        ({"sensing_range": 400.0}, "sensing_range"),
        ({"destination_distance": [900.0, 500.0]}, "destination_distance"),
    ],
)
@pytest.mark.parametrize("env_id", SCENARIOS)
def test_bad_config_fails_at_construction_naming_the_key(env_id, config, key):
    with pytest.raises(ValueError, match=key.replace(".", r"\.")) as error:
        gym.make(env_id, config=config)
    assert "allowed" in str(error.value)


@pytest.mark.parametrize("value", [[12.0, 0.0], [0.0, 70.0], [-1.0, 12.0], 12.0, "0-12"])
def test_bad_density_range_of_driving_in_lane_names_the_key_and_the_bounds(value):
    with pytest.raises(ValueError, match=r"'traffic_density_range'.*allowed: None \(traffic_density\) or a pair"):
        gym.make(LANE_KEEPING, config={"traffic_density_range": value})


@pytest.mark.parametrize("value", [-1.0, 11.0, "1 s", True])
def test_bad_speed_lookahead_of_driving_in_lane_names_the_key(value):
    with pytest.raises(ValueError, match=r"'speed_lookahead'.*allowed: a finite number >= 0\.0 and <= 10\.0"):
        gym.make(LANE_KEEPING, config={"speed_lookahead": value})


@pytest.mark.parametrize(("env_id", "config", "key"), list(non_finite_configs()))
def test_nan_and_infinity_fail_at_construction_naming_the_key(env_id, config, key):
    """No env key takes an infinity as "no limit", so every numeric key rejects NaN and +-inf (the options env's
    ``reward_scale: .nan`` used to give NaN rewards)."""
    with pytest.raises(ValueError, match=rf"'{re.escape(key)}': got .*(nan|inf).*, allowed: ") as error:
        gym.make(env_id, config=config)
    assert "unknown config key" not in str(error.value)


@pytest.mark.parametrize(
    ("rule", "value", "allowed"),
    [
        (check.number(0.0), NAN, "a finite number >= 0.0"),
        (check.number(0.0), np.float32("nan"), "a finite number >= 0.0"),
        (check.number(0.0), INF, "a finite number >= 0.0"),
        (check.number(0.0, 1.0), NAN, "a finite number >= 0.0 and <= 1.0"),
        (check.number(0.0, allow_inf=True), NAN, "a number (inf allowed) >= 0.0"),
        (check.number(0.0, allow_inf=True), -INF, "a number (inf allowed) >= 0.0"),
        (check.interval(), [NAN, 1.0], "a pair [lower, upper] of finite numbers with lower <= upper"),
        (check.interval(), [0.0, INF], "a pair [lower, upper] of finite numbers with lower <= upper"),
        (check.interval(allow_inf=True), [NAN, INF], "a pair [lower, upper] of numbers (inf allowed)"),
        (check.pair(50.0), [INF, 60.0], "two finite numbers, each >= 50.0"),
        (check.pair(50.0, allow_inf=True), [NAN, 60.0], "two numbers (inf allowed), each >= 50.0"),
    ],
)
def test_numeric_rules_reject_nan_and_infinity_unless_made_to_allow_infinity(rule, value, allowed):
    with pytest.raises(ValueError, match=rf"^config key 'k': got .*, allowed: {re.escape(allowed)}"):
        rule("k", value)


def test_rules_made_with_allow_inf_accept_infinity():
    check.number(0.0, allow_inf=True)("k", INF)
    check.interval(allow_inf=True)("k", [-INF, INF])
    check.pair(50.0, allow_inf=True)("k", [INF, 60.0])
    with pytest.raises(ValueError, match=r"got -inf, allowed: a number \(inf allowed\) >= 0"):
        check.number(0.0, allow_inf=True)("k", -INF)  # the bounds still hold


def test_integers_too_large_for_a_float_are_finite_numbers():
    check.number(0.0)("k", 10**400)  # math.isnan would raise OverflowError
    assert check.is_finite_number(10**400) and not check.is_finite_number(NAN) and not check.is_finite_number(True)


def test_rule_error_reads_as_before_and_survives_pickling():
    """Env workers send their exceptions to the parent process pickled."""
    with pytest.raises(check.RuleError) as error:
        check.number(0.0)("noise_scale", NAN)
    assert str(error.value) == "config key 'noise_scale': got nan, allowed: a finite number >= 0.0"
    copy = pickle.loads(pickle.dumps(error.value))
    assert isinstance(copy, ValueError) and str(copy) == str(error.value)
    assert (copy.key, math.isnan(copy.value), copy.allowed) == ("noise_scale", True, "a finite number >= 0.0")


def test_lane_other_than_left_or_right_is_rejected():
    with pytest.raises(ValueError, match="'lane'.*'left' \\| 'right'"):
        gym.make(LANE_KEEPING, config={"lane": "middle"})


@pytest.mark.parametrize("value", [0, 2.5, "40"])
def test_lane_reward_interval_is_a_positive_integer_of_the_driving_task(value):
    with pytest.raises(ValueError, match="lane_reward_interval.*allowed"):
        gym.make(DRIVING_TASK, config={"lane_reward_interval": value})
    with pytest.raises(ValueError, match="unknown config key.*lane_reward_interval"):
        gym.make(LANE_KEEPING, config={"lane_reward_interval": 40})


@pytest.mark.parametrize("value", [[120.0, 100.0], [-5.0, 60.0], 100.0, "fast"])
def test_lane_keeping_start_speed_is_none_or_an_ordered_speed_range(value):
    with pytest.raises(ValueError, match="'start_speed'.*allowed: None \\(the lane's limits\\)"):
        gym.make(LANE_KEEPING, config={"start_speed": value})


def test_lane_keeping_starts_within_start_speed_else_within_the_lanes_limits():
    def start_speeds(config):
        env = gym.make(LANE_KEEPING, config=config)
        speeds = []
        for seed in range(40):
            env.reset(seed=seed)
            speeds.append(env.unwrapped.vehicle.u * 3.6)
        return np.array(speeds)

    own = start_speeds({"lane": "right"})
    assert own.min() >= 60.0 - 1e-9 and own.max() <= 100.0 + 1e-9
    wide = start_speeds({"lane": "right", "start_speed": [100.0, 120.0]})
    assert wide.min() >= 100.0 - 1e-9 and wide.max() <= 120.0 + 1e-9 and wide.max() - wide.min() > 10.0


@pytest.mark.parametrize("value", [[1.0, -1.0], [-7.0, 0.0], [0.0, 3.5], -2.0])
def test_lane_keeping_start_acceleration_is_none_or_a_range_within_the_acceleration_limits(value):
    with pytest.raises(ValueError, match="'start_acceleration'.*allowed: None"):
        gym.make(LANE_KEEPING, config={"start_acceleration": value})


def test_lane_keeping_starts_with_an_acceleration_state_within_start_acceleration_and_the_same_traffic():
    def starts(config):
        env = gym.make(LANE_KEEPING, config={"lane": "right", **config})
        out = []
        for seed in range(30):
            obs, _ = env.reset(seed=seed)
            sim = env.unwrapped
            out.append((sim.vehicle.acceleration, sim.vehicle.u, sim.traffic.x.copy()))
        return out

    paper, drawn = starts({}), starts({"start_acceleration": [-6.0, -2.0]})
    assert all(a == 0.0 for a, _, _ in paper)
    accelerations = np.array([a for a, _, _ in drawn])
    assert accelerations.min() >= -6.0 and accelerations.max() <= -2.0 and np.ptp(accelerations) > 2.0
    # drawn after the scene: the ego car's speed and the traffic are those of the paper's start
    for (_, u0, x0), (_, u1, x1) in zip(paper, drawn, strict=True):
        assert u0 == u1 and np.array_equal(x0, x1)


def test_lane_key_belongs_only_to_lane_keeping():
    with pytest.raises(ValueError, match="unknown config key.*lane"):
        gym.make(DRIVING_TASK, config={"lane": "left"})


def test_handover_policy_must_be_callable_or_none(tmp_path):
    with pytest.raises(ValueError, match="handover_policy.*allowed: None.*or a callable"):
        gym.make(LANE_CHANGE_LEFT, config={"handover_policy": 42})
    for path in (str(tmp_path), tmp_path):  # the envs open no files: a run folder is refused, naming the loader
        with pytest.raises(ValueError, match=r"'handover_policy'.*not a file path.*load_handover_policy"):
            gym.make(LANE_CHANGE_LEFT, config={"handover_policy": path})
    env = gym.make(LANE_CHANGE_LEFT)
    env.reset(seed=0)
    assert isinstance(env.unwrapped.handover_policy, LaneKeepingController)  # None: the rule-based driver
    assert env.unwrapped.handover_policy.lane == "left"


def test_bad_config_at_reset_fails_before_anything_changes():
    env = make(LANE_KEEPING)
    before = dict(env.config)
    with pytest.raises(ValueError, match="noise_scale"):
        env.reset(options={"config": {"noise_scale": -1.0}})
    assert env.config == before


@pytest.mark.parametrize("action", [[9, 4], [4, -1], [4.5, 4], [4], "left", None, [[4, 4]]])
def test_action_outside_the_space_is_a_clear_error(action):
    env = make(LANE_KEEPING)
    with pytest.raises(ValueError, match="action"):
        env.step(action)


def test_valid_action_forms_are_accepted():
    env = make(LANE_KEEPING)
    for action in ([4, 4], (4, 4), np.array([4, 4]), np.array([4.0, 4.0])):
        env.step(action)
    assert env.steps == 4
