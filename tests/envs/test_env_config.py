"""Bad configuration and bad actions fail at the boundary with clear errors."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from env_helpers import DRIVING_TASK, LANE_CHANGE_LEFT, LANE_KEEPING, SCENARIOS, make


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


def test_lane_other_than_left_or_right_is_rejected():
    with pytest.raises(ValueError, match="'lane'.*'left' \\| 'right'"):
        gym.make(LANE_KEEPING, config={"lane": "middle"})


@pytest.mark.parametrize("value", [0, 2.5, "40"])
def test_lane_reward_interval_is_a_positive_integer_of_the_driving_task(value):
    with pytest.raises(ValueError, match="lane_reward_interval.*allowed"):
        gym.make(DRIVING_TASK, config={"lane_reward_interval": value})
    with pytest.raises(ValueError, match="unknown config key.*lane_reward_interval"):
        gym.make(LANE_KEEPING, config={"lane_reward_interval": 40})


def test_lane_key_belongs_only_to_lane_keeping():
    with pytest.raises(ValueError, match="unknown config key.*lane"):
        gym.make(DRIVING_TASK, config={"lane": "left"})


def test_handover_policy_must_be_callable_or_a_run_folder(tmp_path):
    with pytest.raises(ValueError, match="handover_policy"):
        gym.make(LANE_CHANGE_LEFT, config={"handover_policy": 42})
    with pytest.raises(FileNotFoundError, match="lane_keeping_left"):
        gym.make(LANE_CHANGE_LEFT, config={"handover_policy": str(tmp_path)})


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
