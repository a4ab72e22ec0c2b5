"""Every id passes gymnasium's and SB3's env checkers; observations stay inside their spaces; actions are validated."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from env_helpers import DRIVING_TASK, LANE_CHANGE_LEFT, LANE_CHANGE_RIGHT, LANE_KEEPING, SCENARIOS
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

from hrl_highway.envs.highway import IncrementAction

SIZES = {
    (LANE_KEEPING, "left"): (6, 7),
    (LANE_KEEPING, "right"): (6, 7),
    (LANE_CHANGE_LEFT, None): (17, 17),
    (LANE_CHANGE_RIGHT, None): (17, 17),
    (DRIVING_TASK, None): (26, 26),
}


@pytest.mark.parametrize("env_id", SCENARIOS)
def test_gymnasium_and_sb3_checkers(env_id):
    gym_check_env(gym.make(env_id).unwrapped, skip_render_check=True)
    sb3_check_env(gym.make(env_id), warn=False)


@pytest.mark.parametrize(("env_id", "lane"), list(SIZES))
def test_spaces_have_the_sizes_of_the_state_table(env_id, lane):
    config = {"lane": lane} if lane else {}
    env = gym.make(env_id, config=config)
    assert env.action_space == gym.spaces.MultiDiscrete([9, 9])
    space = env.observation_space
    assert (space["lateral"].shape[0], space["longitudinal"].shape[0]) == SIZES[(env_id, lane)]
    assert space["lateral"].dtype == np.float32 and space["longitudinal"].dtype == np.float32


@pytest.mark.parametrize("noise_scale", [0.0, 1.0, 10.0])
@pytest.mark.parametrize("env_id", SCENARIOS)
def test_random_rollouts_stay_inside_the_observation_space(env_id, noise_scale):
    env = gym.make(env_id, config={"noise_scale": noise_scale})
    env.action_space.seed(1)
    obs, _ = env.reset(seed=1)
    episodes = 0
    for _ in range(1500):
        assert env.observation_space.contains(obs), obs
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        assert np.isfinite(reward)
        if terminated or truncated:
            episodes += 1
            obs, _ = env.reset()
    assert episodes > 3  # random driving ends episodes: the bounds were checked across resets


def test_the_driving_tasks_single_observation_is_the_pairs_input_in_one_box():
    """``observation: single`` (one network deciding both increments) sees exactly what either network of the pair
    sees, step by step, with the same space; the default stays the pair's Dict."""
    single = gym.make(DRIVING_TASK, config={"observation": "single"})
    pair = gym.make(DRIVING_TASK)
    assert isinstance(pair.observation_space, gym.spaces.Dict)
    assert single.observation_space == pair.observation_space["lateral"] == pair.observation_space["longitudinal"]
    sb3_check_env(single, warn=False)
    obs_single, _ = single.reset(seed=11)
    obs_pair, _ = pair.reset(seed=11)
    rng = np.random.default_rng(0)
    for _ in range(200):
        np.testing.assert_array_equal(obs_single, obs_pair["lateral"])
        assert obs_single in single.observation_space
        action = rng.integers(0, 9, size=2)
        obs_single, r_single, term_single, trunc_single, _ = single.step(action)
        obs_pair, r_pair, term_pair, trunc_pair, _ = pair.step(action)
        assert (r_single, term_single, trunc_single) == (r_pair, term_pair, trunc_pair)
        if term_single or trunc_single:
            break
    with pytest.raises(ValueError, match=r"config key 'observation'.*'pair' \| 'single'"):
        gym.make(DRIVING_TASK, config={"observation": "box"})


@pytest.mark.parametrize(
    "action, expected",
    [
        (np.array([8, 0]), (8, 0)),  # the learners' and policies' int64 arrays
        (np.array([3, 5], dtype=np.int32), (3, 5)),
        (np.array([2, 7], dtype=np.uint8), (2, 7)),
        ([4, 4], (4, 4)),
        ((np.int64(1), 2), (1, 2)),
        (np.array([6.0, 1.0]), (6, 1)),  # integral floats, as SB3's predict may hand them
    ],
)
def test_an_action_gives_its_two_indices(action, expected):
    assert IncrementAction.indices(action) == expected


@pytest.mark.parametrize(
    "action",
    [np.array([9, 0]), np.array([0, -1]), np.array([-1, 4], dtype=np.int32), np.array([4, 4, 4]), np.array([[4, 4]]),
     np.array([4.5, 4.0]), [4], "44"],
)
def test_an_invalid_action_is_refused_naming_the_space(action):
    with pytest.raises(ValueError, match=r"MultiDiscrete|two integer indices"):
        IncrementAction.indices(action)
