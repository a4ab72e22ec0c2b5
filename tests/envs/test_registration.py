"""Registration is idempotent and the module-qualified ids work in fresh worker processes."""

from __future__ import annotations

import subprocess
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest
from env_helpers import SCENARIOS
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import SubprocVecEnv

from hrl_highway.envs import ENV_IDS, register_envs


def test_all_ids_are_registered_and_registration_is_idempotent():
    assert set(SCENARIOS) <= set(ENV_IDS)
    before = {env_id: gym.spec(env_id).entry_point for env_id in ENV_IDS}
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # re-registering would warn "Overriding environment"
        register_envs()
        register_envs()
    assert {env_id: gym.spec(env_id).entry_point for env_id in ENV_IDS} == before


def test_module_qualified_id_in_a_fresh_interpreter():
    code = (
        "import gymnasium as gym\n"
        "env = gym.make('hrl_highway.envs:hrl_highway/LaneKeeping-v0', config={'lane': 'left'})\n"
        "obs, _ = env.reset(seed=0)\n"
        "print(obs['lateral'].shape, obs['longitudinal'].shape)\n"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "(6,) (7,)"


@pytest.mark.parametrize("start_method", ["forkserver", "spawn"])
def test_subproc_vec_env_workers_build_the_env_by_its_qualified_id(start_method):
    venv = make_vec_env(
        "hrl_highway.envs:hrl_highway/LaneChangeLeft-v0",
        n_envs=2,
        seed=0,
        vec_env_cls=SubprocVecEnv,
        vec_env_kwargs={"start_method": start_method},
    )
    try:
        obs = venv.reset()
        assert obs["lateral"].shape == (2, 17)
        obs, rewards, dones, infos = venv.step(np.full((2, 2), 4))
        assert rewards.shape == (2,) and all("rewards" in info for info in infos)
    finally:
        venv.close()


def test_env_workers_need_no_torch():
    code = (
        "import sys, gymnasium as gym\n"
        "import hrl_highway.envs\n"
        "import hrl_highway.agents.numpy_policy\n"
        "for env_id in hrl_highway.envs.ENV_IDS:\n"
        "    if env_id.endswith('ManeuverSelection-v0'):\n"
        "        continue\n"
        "    env = gym.make(env_id)\n"
        "    env.reset(seed=0)\n"
        "    env.step(env.action_space.sample())\n"
        "print('torch' in sys.modules)\n"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "False"
