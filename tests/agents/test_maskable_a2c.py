"""Tests of :class:`hrl_highway.agents.maskable_a2c.MaskableA2C` (tiny budgets: the whole file runs in seconds)."""

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from sb3_contrib.common.maskable.buffers import MaskableDictRolloutBuffer
from sb3_contrib.common.maskable.callbacks import MaskableEvalCallback
from sb3_contrib.common.maskable.evaluation import evaluate_policy
from sb3_contrib.common.maskable.policies import (
    MaskableActorCriticPolicy,
    MaskableMultiInputActorCriticPolicy,
)
from stable_baselines3 import A2C
from stable_baselines3.common import distributions as sb3_distributions
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.monitor import Monitor
from torch.distributions import Categorical

from hrl_highway.agents.maskable_a2c import MaskableA2C, check_action_masks

th.set_num_threads(1)


# ---------------------------------------------------------------- toy environments


class RandomMaskEnv(gym.Env):
    """Random observations, a random non-empty set of valid actions per step (exposed via ``action_masks()``).

    Counts the invalid actions it receives, so tests can check what actually reached the env.
    """

    def __init__(self, multi_discrete: bool = False, dict_obs: bool = False, all_valid: bool = False):
        self.multi_discrete = multi_discrete
        self.all_valid = all_valid
        self.action_space = spaces.MultiDiscrete([3, 4]) if multi_discrete else spaces.Discrete(5)
        self.sizes = [3, 4] if multi_discrete else [5]
        box = spaces.Box(-1.0, 1.0, (4,), np.float32)
        self.observation_space = (
            spaces.Dict({"x": box, "y": spaces.Box(0.0, 1.0, (2,), np.float32)}) if dict_obs else box
        )
        self.dict_obs = dict_obs
        self.n_invalid = 0
        self.n_steps = 0
        self.t = 0

    def _obs(self):
        x = self.np_random.uniform(-1, 1, 4).astype(np.float32)
        if self.dict_obs:
            return {"x": x, "y": self.np_random.uniform(0, 1, 2).astype(np.float32)}
        return x

    def _draw_mask(self) -> None:
        parts = []
        for n in self.sizes:
            m = np.ones(n, bool) if self.all_valid else self.np_random.random(n) < 0.4
            m[self.np_random.integers(n)] = True  # at least one valid action per sub-space
            parts.append(m)
        self.mask = np.concatenate(parts)

    def action_masks(self) -> np.ndarray:
        return self.mask.copy()

    def reset(self, seed=None, options=None):
        super().reset(seed=seed)
        self.t = 0
        self._draw_mask()
        return self._obs(), {}

    def step(self, action):
        offsets = np.cumsum([0, *self.sizes[:-1]])
        chosen = np.atleast_1d(action).astype(int) + offsets
        self.n_invalid += int(not self.mask[chosen].all())
        self.n_steps += 1
        self.t += 1
        reward = float(np.sum(action) % 2)
        self._draw_mask()
        return self._obs(), reward, False, self.t >= 8, {}


class PairEnv(gym.Env):
    """Each step, 2 of ``N`` actions are valid; which ones is visible *only* through the mask.

    The lower-index valid action gives +1, the other valid one 0, an invalid action -1 and ends the episode.
    A masked learner only has to learn to prefer lower indices (untrained: ~5 per episode, optimum 10);
    an unmasked learner cannot know which actions are valid (each is valid w.p. 1/3) and stays below 0.
    """

    N, T = 6, 10

    def __init__(self):
        self.observation_space = spaces.Box(0.0, 1.0, (2,), np.float32)
        self.action_space = spaces.Discrete(self.N)

    def _draw(self) -> None:
        self.valid = np.sort(self.np_random.choice(self.N, 2, replace=False))

    def reset(self, seed=None, options=None):
        super().reset(seed=seed)
        self.t = 0
        self._draw()
        return np.ones(2, np.float32), {}

    def action_masks(self) -> np.ndarray:
        mask = np.zeros(self.N, bool)
        mask[self.valid] = True
        return mask

    def step(self, action):
        action = int(action)
        self.t += 1
        if action not in self.valid:
            return np.ones(2, np.float32), -1.0, True, False, {}
        reward = 1.0 if action == self.valid[0] else 0.0
        self._draw()
        return np.ones(2, np.float32), reward, False, self.t >= self.T, {}


class EmptyMaskAtStepEnv(RandomMaskEnv):
    """Returns an all-False mask from step ``bad_step`` on (only in the env with ``bad``)."""

    def __init__(self, bad: bool = False, bad_step: int = 3):
        super().__init__()
        self.bad, self.bad_step = bad, bad_step

    def action_masks(self) -> np.ndarray:
        if self.bad and self.n_steps >= self.bad_step:
            return np.zeros(5, bool)
        return super().action_masks()


class NoMaskEnv(gym.Env):
    """An env without ``action_masks()``."""

    observation_space = spaces.Box(-1.0, 1.0, (4,), np.float32)
    action_space = spaces.Discrete(5)

    def reset(self, seed=None, options=None):
        super().reset(seed=seed)
        return np.zeros(4, np.float32), {}

    def step(self, action):
        return np.zeros(4, np.float32), 0.0, False, False, {}


class RecordMasksCallback(BaseCallback):
    """Records the masks and actions of every collect_rollouts step."""

    def __init__(self):
        super().__init__()
        self.masks, self.actions = [], []

    def _on_step(self) -> bool:
        self.masks.append(np.array(self.locals["action_masks"], dtype=bool))
        self.actions.append(np.array(self.locals["actions"]))
        return True


def _mask_allows(masks: np.ndarray, actions: np.ndarray, sizes: list[int]) -> np.ndarray:
    """For each row, whether every sub-action is allowed by its mask."""
    actions = actions.reshape(len(actions), -1).astype(int)
    offsets = np.cumsum([0, *sizes[:-1]])
    return np.take_along_axis(masks.reshape(len(masks), -1), actions + offsets, axis=1).all(axis=1)


# ---------------------------------------------------------------- masking is respected


@pytest.mark.parametrize("multi_discrete", [False, True])
def test_never_samples_masked_actions(multi_discrete: bool) -> None:
    env = make_vec_env(lambda: RandomMaskEnv(multi_discrete), n_envs=4, seed=0)
    model = MaskableA2C("MlpPolicy", env, n_steps=16, seed=0)
    sizes = env.envs[0].unwrapped.sizes
    # 1) predict(): 2000 stochastic draws, random masks, from an (untrained, near-uniform) policy
    rng = np.random.default_rng(0)
    obs = rng.uniform(-1, 1, (2000, 4)).astype(np.float32)
    masks = rng.random((2000, sum(sizes))) < 0.4
    start = 0
    for n in sizes:
        masks[np.arange(2000), start + rng.integers(n, size=2000)] = True
        start += n
    actions, _ = model.predict(obs, action_masks=masks)
    assert _mask_allows(masks, actions, sizes).all()
    # Sanity check of the check: the same policy without masks does pick masked actions
    unmasked_actions, _ = model.predict(obs)
    assert not _mask_allows(masks, unmasked_actions, sizes).all()

    # 2) collect_rollouts(): 2048 draws, checked on the callback locals, the rollout buffer and in the env
    recorder = RecordMasksCallback()
    model.learn(2048, callback=recorder)
    rec_masks, rec_actions = np.concatenate(recorder.masks), np.concatenate(recorder.actions)
    assert len(rec_actions) == 2048
    assert _mask_allows(rec_masks, rec_actions, sizes).all()
    buffer = model.rollout_buffer  # last rollout, swapped and flattened by train()
    assert not np.all(buffer.action_masks == 1.0)  # the stored masks are the env's, not the default ones
    assert _mask_allows(buffer.action_masks.astype(bool), buffer.actions, sizes).all()
    assert sum(e.unwrapped.n_invalid for e in env.envs) == 0
    assert sum(e.unwrapped.n_steps for e in env.envs) == 2048


def test_train_uses_stored_masks() -> None:
    """train() evaluates the stored actions under the stored masks (log-probs of the masked distribution)."""
    env = make_vec_env(lambda: RandomMaskEnv(), n_envs=2, seed=1)
    model = MaskableA2C("MlpPolicy", env, n_steps=8, seed=1)
    model.learn(16)  # buffer filled by the last rollout, then train() on it
    captured = {}
    original = model.policy.evaluate_actions

    def spy(obs, actions, action_masks=None):
        captured["masks"] = action_masks
        return original(obs, actions, action_masks=action_masks)

    model.policy.evaluate_actions = spy  # type: ignore[method-assign]
    model.train()
    assert captured["masks"] is not None
    stored = th.as_tensor(model.rollout_buffer.action_masks)
    # Same multiset of rows (the buffer hands them out in a random permutation)
    assert sorted(map(tuple, captured["masks"].int().tolist())) == sorted(map(tuple, stored.int().tolist()))
    assert not bool(captured["masks"].all())


def test_masked_learner_solves_what_unmasked_cannot() -> None:
    results = {}
    for use_masking in (True, False):
        model = MaskableA2C("MlpPolicy", make_vec_env(PairEnv, n_envs=4, seed=0), n_steps=8, seed=0)
        if use_masking:
            untrained, _ = evaluate_policy(model, Monitor(PairEnv()), n_eval_episodes=20, warn=False)
        model.learn(3000, use_masking=use_masking)
        eval_env = make_vec_env(PairEnv, n_envs=1, seed=123)
        results[use_masking], _ = evaluate_policy(
            model, eval_env, n_eval_episodes=20, use_masking=use_masking
        )
    assert untrained < 8.0  # learning is needed ...
    assert results[True] >= 9.0  # ... and masking makes it easy (optimum 10)
    assert results[False] < 1.0  # without masks the valid actions cannot be known


# ---------------------------------------------------------------- equivalence with SB3's A2C


def _train_pair(multi_discrete: bool, use_masking: bool, n_envs: int = 2, steps: int = 400):
    kwargs = dict(seed=5, n_steps=5, ent_coef=0.01, normalize_advantage=True)
    ref_rec, rec = RecordMasksCallback(), RecordMasksCallback()
    ref_env = make_vec_env(lambda: RandomMaskEnv(multi_discrete, all_valid=True), n_envs=n_envs)
    ref = A2C("MlpPolicy", ref_env, **kwargs)
    ref.learn(steps, callback=_ActionsOnly(ref_rec))
    env = make_vec_env(lambda: RandomMaskEnv(multi_discrete, all_valid=True), n_envs=n_envs)
    model = MaskableA2C("MlpPolicy", env, **kwargs)
    model.learn(steps, callback=_ActionsOnly(rec), use_masking=use_masking)
    return ref, model, np.concatenate(ref_rec.actions), np.concatenate(rec.actions)


class _ActionsOnly(BaseCallback):
    def __init__(self, recorder: RecordMasksCallback):
        super().__init__()
        self.recorder = recorder

    def _on_step(self) -> bool:
        self.recorder.actions.append(np.array(self.locals["actions"]))
        return True


def test_same_architecture_and_initialisation_as_a2c() -> None:
    ref = A2C("MlpPolicy", RandomMaskEnv(), seed=3)
    model = MaskableA2C("MlpPolicy", RandomMaskEnv(), seed=3)
    assert isinstance(model.policy, MaskableActorCriticPolicy)
    ref_params, params = dict(ref.policy.named_parameters()), dict(model.policy.named_parameters())
    assert ref_params.keys() == params.keys()
    assert all(th.equal(ref_params[k], params[k]) for k in params)  # bit-identical initialisation
    assert type(model.policy.optimizer) is th.optim.RMSprop
    assert model.policy.optimizer.defaults == ref.policy.optimizer.defaults


@pytest.mark.parametrize("multi_discrete", [False, True])
@pytest.mark.parametrize("use_masking", [True, False])
def test_equals_a2c_when_nothing_is_masked(multi_discrete: bool, use_masking: bool) -> None:
    ref, model, ref_actions, actions = _train_pair(multi_discrete, use_masking)
    assert len(actions) == 400 and np.array_equal(ref_actions, actions)  # same samples: same RNG consumption
    initial = A2C("MlpPolicy", RandomMaskEnv(multi_discrete), seed=5).policy
    for p_init, p_ref, p in zip(
        initial.parameters(), ref.policy.parameters(), model.policy.parameters(), strict=True
    ):
        assert (p_ref - p_init).abs().max() > 1e-3  # training did move the parameters
        # Not bit-identical: sb3-contrib's MaskableCategorical normalises the logits twice (see next test)
        assert th.allclose(p_ref, p, rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize("multi_discrete", [False, True])
def test_bitwise_equal_to_a2c_up_to_maskable_categorical_numerics(monkeypatch, multi_discrete: bool) -> None:
    """The only difference with A2C is MaskableCategorical re-normalising already normalised logits.

    ``MaskableCategorical.apply_masking`` always rebuilds the torch ``Categorical`` from ``self.logits``
    (already ``x - logsumexp(x)``), subtracting a second logsumexp that is 0 only up to float32 rounding.
    Giving SB3's categorical distributions that same double normalisation makes the runs bit-identical.
    """

    def double_normalised(logits: th.Tensor) -> Categorical:
        return Categorical(logits=Categorical(logits=logits).logits)

    def categorical(self, action_logits):
        self.distribution = double_normalised(action_logits)
        return self

    def multi_categorical(self, action_logits):
        self.distribution = [
            double_normalised(s) for s in th.split(action_logits, list(self.action_dims), dim=1)
        ]
        return self

    monkeypatch.setattr(sb3_distributions.CategoricalDistribution, "proba_distribution", categorical)
    monkeypatch.setattr(
        sb3_distributions.MultiCategoricalDistribution, "proba_distribution", multi_categorical
    )
    ref, model, _, _ = _train_pair(multi_discrete, use_masking=True)
    for p_ref, p in zip(ref.policy.parameters(), model.policy.parameters(), strict=True):
        assert th.equal(p_ref, p)
    ref_state = ref.policy.optimizer.state_dict()["state"]
    state = model.policy.optimizer.state_dict()["state"]
    assert all(th.equal(ref_state[k]["square_avg"], state[k]["square_avg"]) for k in ref_state)


# ---------------------------------------------------------------- interfaces: save/load, evaluation, Dict obs


def test_save_load_round_trip(tmp_path) -> None:
    env = make_vec_env(lambda: RandomMaskEnv(multi_discrete=True), n_envs=2, seed=2)
    model = MaskableA2C("MlpPolicy", env, n_steps=8, seed=2, policy_kwargs=dict(net_arch=[32]))
    model.learn(160)
    model.save(tmp_path / "model.zip")
    loaded = MaskableA2C.load(tmp_path / "model.zip", device="cpu")
    assert isinstance(loaded, MaskableA2C) and isinstance(loaded.policy, MaskableActorCriticPolicy)
    assert loaded.n_steps == 8 and loaded.num_timesteps == model.num_timesteps
    rng = np.random.default_rng(0)
    obs = rng.uniform(-1, 1, (500, 4)).astype(np.float32)
    masks = np.ones((500, 7), bool)
    masks[:, [0, 4]] = rng.random((500, 2)) < 0.5
    a_ref, _ = model.predict(obs, deterministic=True, action_masks=masks)
    a_new, _ = loaded.predict(obs, deterministic=True, action_masks=masks)
    np.testing.assert_array_equal(a_ref, a_new)
    assert np.any(a_ref != model.predict(obs, deterministic=True)[0])  # the masks did change some actions
    # The loaded model keeps training with masks
    loaded.set_env(make_vec_env(lambda: RandomMaskEnv(multi_discrete=True), n_envs=2, seed=3))
    loaded.learn(80, reset_num_timesteps=False)
    assert loaded.num_timesteps == model.num_timesteps + 80


def test_maskable_evaluate_policy_and_eval_callback(tmp_path) -> None:
    model = MaskableA2C("MlpPolicy", make_vec_env(PairEnv, n_envs=2, seed=0), n_steps=8, seed=0)
    eval_env = Monitor(PairEnv())
    eval_env.reset(seed=7)
    callback = MaskableEvalCallback(
        eval_env, n_eval_episodes=3, eval_freq=50, log_path=str(tmp_path), verbose=0
    )
    model.learn(400, callback=callback)
    assert len(callback.evaluations_results) == 4  # 400 steps / 2 envs / eval_freq 50
    # Masked evaluation never takes an invalid action: every PairEnv episode lasts its full 10 steps
    assert all(length == PairEnv.T for lengths in callback.evaluations_length for length in lengths)
    rewards, lengths = evaluate_policy(model, eval_env, n_eval_episodes=5, return_episode_rewards=True)
    assert lengths == [PairEnv.T] * 5 and all(r >= 0 for r in rewards)
    _, unmasked_lengths = evaluate_policy(
        model, eval_env, n_eval_episodes=5, return_episode_rewards=True, use_masking=False
    )
    assert max(unmasked_lengths) < PairEnv.T


def test_dict_observations() -> None:
    env = make_vec_env(lambda: RandomMaskEnv(dict_obs=True), n_envs=2, seed=4)
    model = MaskableA2C("MultiInputPolicy", env, n_steps=8, seed=4)
    assert isinstance(model.policy, MaskableMultiInputActorCriticPolicy)
    assert isinstance(model.rollout_buffer, MaskableDictRolloutBuffer)
    recorder = RecordMasksCallback()
    model.learn(320, callback=recorder)
    assert _mask_allows(np.concatenate(recorder.masks), np.concatenate(recorder.actions), [5]).all()
    assert sum(e.unwrapped.n_invalid for e in env.envs) == 0
    obs = {"x": np.zeros((3, 4), np.float32), "y": np.zeros((3, 2), np.float32)}
    masks = np.eye(5, dtype=bool)[[4, 0, 2]]
    actions, _ = model.predict(obs, action_masks=masks)
    np.testing.assert_array_equal(actions, [4, 0, 2])
    with pytest.raises(ValueError, match="MultiInputPolicy"):
        MaskableA2C("MlpPolicy", env)


# ---------------------------------------------------------------- errors


def test_all_false_mask_in_predict_raises() -> None:
    model = MaskableA2C("MlpPolicy", RandomMaskEnv(), seed=0)
    masks = np.ones((3, 5), bool)
    masks[1] = False
    with pytest.raises(ValueError, match=r"allows no action for env index 1\b"):
        model.predict(np.zeros((3, 4), np.float32), action_masks=masks)
    with pytest.raises(ValueError, match="env index 0"):
        model.predict(np.zeros(4, np.float32), action_masks=np.zeros(5, bool))
    with pytest.raises(ValueError, match="do not match action space"):
        model.predict(np.zeros(4, np.float32), action_masks=np.ones(4, bool))


def test_all_false_sub_space_mask_raises() -> None:
    model = MaskableA2C("MlpPolicy", RandomMaskEnv(multi_discrete=True), seed=0)
    masks = np.ones((2, 7), bool)
    masks[1, 3:] = False  # second sub-space of env 1 has no valid action, first one is fine
    with pytest.raises(ValueError, match=r"env index 1, sub-action 1"):
        model.predict(np.zeros((2, 4), np.float32), action_masks=masks)
    check_action_masks(np.ones((2, 7), bool), model.action_space)  # valid masks pass


def test_all_false_mask_in_rollout_raises() -> None:
    env = make_vec_env(EmptyMaskAtStepEnv, n_envs=3, seed=0)
    for i, e in enumerate(env.envs):
        e.unwrapped.bad = i == 2
    model = MaskableA2C("MlpPolicy", env, n_steps=8, seed=0)
    with pytest.raises(ValueError, match=r"allows no action for env index 2\b"):
        model.learn(48)
    assert model.num_timesteps == 3 * 3  # failed before the 4th env step, no NaN was ever produced


def test_env_without_masks() -> None:
    env = make_vec_env(NoMaskEnv, n_envs=2, seed=0)
    model = MaskableA2C("MlpPolicy", env, n_steps=4, seed=0)
    with pytest.raises(ValueError, match="does not support action masking"):
        model.learn(16)
    model.learn(16, use_masking=False)
    assert model.num_timesteps == 16


def test_box_action_space_rejected() -> None:
    env = gym.make("Pendulum-v1")
    with pytest.raises(ValueError, match="only supports"):
        MaskableA2C("MlpPolicy", env)
