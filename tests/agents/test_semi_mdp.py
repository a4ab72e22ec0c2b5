"""Tests of :mod:`hrl_highway.agents.semi_mdp`: options of ``k`` steps are discounted by ``gamma ** k``."""

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from sb3_contrib.common.maskable.buffers import MaskableDictRolloutBuffer, MaskableRolloutBuffer
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.vec_env import DummyVecEnv

from hrl_highway.agents.maskable_a2c import MaskableA2C
from hrl_highway.agents.semi_mdp import (
    SemiMDPDictRolloutBuffer,
    SemiMDPMaskableA2C,
    SemiMDPRolloutBuffer,
    as_option_steps,
)

th.set_num_threads(1)

OBS_SPACE = spaces.Box(-1.0, 1.0, (4,), np.float32)
ACTION_SPACE = spaces.Discrete(3)


# ---------------------------------------------------------------- buffers
def fill(buffer, rng: np.random.Generator, option_steps=None) -> None:
    """Random transitions with episode starts here and there."""
    n_envs = buffer.n_envs
    for t in range(buffer.buffer_size):
        obs = rng.uniform(-1, 1, (n_envs, *buffer.obs_shape)).astype(np.float32) if not isinstance(
            buffer.observation_space, spaces.Dict
        ) else {key: rng.uniform(-1, 1, (n_envs, *shape)).astype(np.float32) for key, shape in buffer.obs_shape.items()}
        extra = {} if option_steps is None else {"option_steps": option_steps[t]}
        buffer.add(
            obs,
            rng.integers(3, size=(n_envs, 1)),
            rng.normal(size=n_envs).astype(np.float32),
            (rng.random(n_envs) < 0.25) | (t == 0),
            th.as_tensor(rng.normal(size=n_envs).astype(np.float32)),
            th.as_tensor(rng.normal(size=n_envs).astype(np.float32)),
            action_masks=np.ones((n_envs, 3), dtype=bool),
            **extra,
        )


@pytest.mark.parametrize("gae_lambda", [1.0, 0.95])
@pytest.mark.parametrize(
    "standard, semi, obs_space",
    [
        (MaskableRolloutBuffer, SemiMDPRolloutBuffer, OBS_SPACE),
        (MaskableDictRolloutBuffer, SemiMDPDictRolloutBuffer, spaces.Dict({"a": OBS_SPACE, "b": OBS_SPACE})),
    ],
)
def test_with_one_step_options_the_buffer_is_sb3s_bit_for_bit(gae_lambda, standard, semi, obs_space):
    kwargs = dict(buffer_size=9, observation_space=obs_space, action_space=ACTION_SPACE, device="cpu",
                  gae_lambda=gae_lambda, gamma=0.99, n_envs=3)
    reference, ours = standard(**kwargs), semi(**kwargs)
    fill(reference, np.random.default_rng(0))
    fill(ours, np.random.default_rng(0), option_steps=[1] * 9)
    last_values, dones = th.tensor([0.3, -1.2, 2.0]), np.array([False, True, False])
    reference.compute_returns_and_advantage(last_values, dones)
    ours.compute_returns_and_advantage(last_values, dones)
    assert np.array_equal(ours.returns, reference.returns)
    assert np.array_equal(ours.advantages, reference.advantages)
    # and with no option lengths given at all (default 1)
    default = semi(**kwargs)
    fill(default, np.random.default_rng(0))
    default.compute_returns_and_advantage(last_values, dones)
    assert np.array_equal(default.returns, reference.returns)


def three_step_buffer(gae_lambda: float, episode_starts=(1, 0, 0)) -> SemiMDPRolloutBuffer:
    buffer = SemiMDPRolloutBuffer(3, OBS_SPACE, ACTION_SPACE, device="cpu", gae_lambda=gae_lambda, gamma=0.9)
    for t, (reward, value, k) in enumerate(((1.0, 0.5, 2), (2.0, 0.4, 3), (3.0, 0.3, 1))):
        buffer.add(np.zeros((1, 4), np.float32), np.zeros((1, 1)), np.array([reward], np.float32),
                   np.array([episode_starts[t]], np.float32), th.tensor([value]), th.tensor([0.0]),
                   option_steps=[k])
    buffer.compute_returns_and_advantage(th.tensor([10.0]), np.array([False]))
    return buffer


def test_options_of_k_steps_by_hand_monte_carlo():
    # rewards 1, 2, 3 of options of 2, 3, 1 steps, values 0.5, 0.4, 0.3, bootstrap V = 10, gamma 0.9
    buffer = three_step_buffer(gae_lambda=1.0)
    r2 = 3.0 + 0.9 * 10.0  # 12
    r1 = 2.0 + 0.9**3 * r2  # 10.748
    r0 = 1.0 + 0.9**2 * r1  # 9.70588
    assert buffer.returns[:, 0] == pytest.approx([r0, r1, r2], rel=1e-6)
    assert buffer.advantages[:, 0] == pytest.approx([r0 - 0.5, r1 - 0.4, r2 - 0.3], rel=1e-6)
    assert buffer.returns[:, 0] == pytest.approx([9.70588, 10.748, 12.0], rel=1e-6)


def test_options_of_k_steps_by_hand_gae():
    buffer = three_step_buffer(gae_lambda=0.5)
    a2 = 3.0 + 0.9 * 10.0 - 0.3  # 11.7
    a1 = (2.0 + 0.9**3 * 0.3 - 0.4) + 0.9**3 * 0.5 * a2  # 1.8187 + 4.264650
    a0 = (1.0 + 0.9**2 * 0.4 - 0.5) + 0.9**2 * 0.5 * a1  # 0.824 + 2.4637568
    assert buffer.advantages[:, 0] == pytest.approx([a0, a1, a2], rel=1e-6)
    assert buffer.advantages[:, 0] == pytest.approx([3.2877568, 6.08335, 11.7], rel=1e-6)


def test_an_episode_start_cuts_the_option_discounting():
    buffer = three_step_buffer(gae_lambda=1.0, episode_starts=(1, 0, 1))  # a new episode at t = 2
    r1 = 2.0  # last option of its episode: no bootstrap
    assert buffer.returns[:, 0] == pytest.approx([1.0 + 0.81 * r1, r1, 12.0], rel=1e-6)


def test_option_lengths_are_validated():
    assert as_option_steps(3, 2).tolist() == [3, 3]
    for bad in ([0, 1], [1.5, 1], [1, 2, 3]):
        with pytest.raises(ValueError):
            as_option_steps(bad, 2)


# ---------------------------------------------------------------- the learner
class ToyOptionsEnv(gym.Env):
    """Options of ``1 + (t + action) % max_k`` steps (key absent when ``max_k`` is 0) and reward ``1 + action``.

    Episodes are truncated after ``length`` decisions; the observation is the decision counter and noise.
    """

    def __init__(self, max_k: int = 3, length: int = 5, gamma: float | None = None):
        self.observation_space = OBS_SPACE
        self.action_space = ACTION_SPACE
        self.max_k, self.length, self.t = max_k, length, 0
        if gamma is not None:
            self.option_gamma = gamma

    def _obs(self):
        return np.concatenate([[self.t / self.length], self.np_random.uniform(-1, 1, 3)]).astype(np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t = 0
        return self._obs(), {}

    def action_masks(self):
        return np.array([True, self.t % 2 == 0, True])

    def step(self, action):
        info = {} if self.max_k == 0 else {"option_steps": 1 + (self.t + int(action)) % self.max_k}
        self.t += 1
        return self._obs(), 1.0 + float(action), False, self.t >= self.length, info


class Capture(BaseCallback):
    """Copies of the buffer after each rollout; the k, actions and terminal observations of every step."""

    def __init__(self):
        super().__init__()
        self.rollouts, self.ks, self.actions, self.terminal_values = [], [], [], []

    def _on_step(self) -> bool:
        infos = self.locals["infos"]
        self.ks.append([info.get("option_steps", 1) for info in infos])
        self.actions.append(np.copy(self.locals["actions"]).reshape(-1))
        values = []
        for info in infos:  # V(terminal observation) under the policy that collects
            obs = info.get("terminal_observation")
            with th.no_grad():
                values.append(None if obs is None else self.model.policy.predict_values(
                    self.model.policy.obs_to_tensor(obs)[0]).item())
        self.terminal_values.append(values)
        return True

    def _on_rollout_end(self) -> None:
        b = self.model.rollout_buffer
        names = ("rewards", "values", "episode_starts", "returns", "advantages")
        rollout = {name: np.copy(getattr(b, name)) for name in names}
        rollout["option_steps"] = np.copy(getattr(b, "option_steps", np.ones_like(b.rewards)))
        self.rollouts.append(rollout)


def make_model(cls, max_k: int, seed: int = 0, gamma: float = 0.9, env_gamma: float | None = None, n_steps: int = 5,
               length: int = 5):
    venv = DummyVecEnv([lambda: ToyOptionsEnv(max_k, length=length, gamma=env_gamma) for _ in range(2)])
    venv.seed(seed)
    return cls("MlpPolicy", venv, n_steps=n_steps, gamma=gamma, seed=seed, device="cpu",
               policy_kwargs=dict(net_arch=[16]))


def test_with_one_step_options_the_learner_is_maskable_a2c_exactly():
    params, rollouts = [], []
    for cls in (MaskableA2C, SemiMDPMaskableA2C):
        model, capture = make_model(cls, max_k=0, length=3), Capture()
        model.learn(30, callback=capture)
        params.append([p.detach().clone() for p in model.policy.parameters()])
        rollouts.append(capture.rollouts)
    assert len(rollouts[0]) == 3
    assert all(th.equal(a, b) for a, b in zip(*params, strict=True))
    for ours, reference in zip(rollouts[1], rollouts[0], strict=True):
        for name in ("rewards", "returns", "advantages"):
            assert np.array_equal(ours[name], reference[name])


def test_learner_discounts_by_gamma_power_k_and_bootstraps_truncations_with_it():
    gamma = 0.9
    # episodes of 5 decisions = rollouts of 5 decisions: the last transition of a rollout is a truncation
    model, capture = make_model(SemiMDPMaskableA2C, max_k=3, gamma=gamma, n_steps=5, length=5), Capture()
    model.learn(20, callback=capture)
    assert len(capture.rollouts) == 2
    ks, actions = np.array(capture.ks), np.array(capture.actions)  # (decisions, envs)
    for i, rollout in enumerate(capture.rollouts):
        k, a = ks[5 * i : 5 * (i + 1)], actions[5 * i : 5 * (i + 1)]
        assert np.array_equal(rollout["option_steps"], k) and np.any(k > 1) and np.any(k == 1)
        for env in range(2):
            # the truncated last option: reward 1 + action plus gamma^k V(terminal observation)
            value = capture.terminal_values[5 * i + 4][env]
            expected = 1.0 + a[4, env] + gamma ** k[4, env] * value
            assert rollout["rewards"][4, env] == pytest.approx(expected, rel=1e-5)
            assert np.array_equal(rollout["rewards"][:4, env], 1.0 + a[:4, env])
            # Monte-Carlo returns (gae_lambda = 1): forward discounted sums with gamma^k per option
            for t in range(5):
                discounts = np.concatenate([[1.0], np.cumprod(gamma ** k[t:4, env].astype(float))])
                assert rollout["returns"][t, env] == pytest.approx(
                    float(np.dot(discounts, rollout["rewards"][t:, env])), rel=1e-5
                ), (i, env, t)


def test_learner_refuses_an_env_with_another_option_gamma():
    model = make_model(SemiMDPMaskableA2C, max_k=2, gamma=0.9, env_gamma=0.99)
    with pytest.raises(ValueError, match="gamma"):
        model.learn(10)
    make_model(SemiMDPMaskableA2C, max_k=2, gamma=0.9, env_gamma=0.9).learn(10)  # the same gamma is fine


def test_learner_needs_a_semi_mdp_buffer():
    with pytest.raises(ValueError, match="SemiMDPBufferMixin"):
        SemiMDPMaskableA2C("MlpPolicy", ToyOptionsEnv(), rollout_buffer_class=MaskableRolloutBuffer, device="cpu")


def test_learner_on_the_maneuver_selection_env_with_stand_ins():
    from stable_baselines3.common.env_util import make_vec_env

    from hrl_highway.envs.controllers import stand_in_policies
    from hrl_highway.envs.maneuver_selection import ManeuverSelectionEnv

    config = {"maneuver_policies": stand_in_policies(), "lane_keeping_duration": 20, "traffic_density": 5.0}
    venv = make_vec_env(ManeuverSelectionEnv, n_envs=2, seed=0, env_kwargs={"config": config})
    model, capture = SemiMDPMaskableA2C("MlpPolicy", venv, n_steps=3, seed=0, device="cpu"), Capture()
    model.learn(6, callback=capture)
    ks = np.array(capture.ks)
    assert np.array_equal(capture.rollouts[0]["option_steps"], ks) and np.all(ks > 1)
