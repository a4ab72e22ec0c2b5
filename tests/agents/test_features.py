"""BoxScaling maps observations to [-1, 1]; NumpyPolicy folds it and still equals SB3's predict."""

from __future__ import annotations

import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from stable_baselines3 import A2C

from hrl_highway.agents.features import BoxScaling
from hrl_highway.agents.numpy_policy import NumpyPolicy


def test_box_scaling_maps_bounds_to_minus_one_and_one():
    space = spaces.Box(low=np.array([0.0, -10.0, 5.0], dtype=np.float32), high=np.array([200.0, 10.0, 5.0],
                       dtype=np.float32))
    scaling = BoxScaling(space)
    out = scaling(th.tensor([[0.0, -10.0, 5.0], [200.0, 10.0, 5.0], [100.0, 0.0, 5.0]]))
    np.testing.assert_allclose(out.numpy(), [[-1, -1, 0], [1, 1, 0], [0, 0, 0]], atol=1e-6)
    with pytest.raises(ValueError, match="finite bounds"):
        BoxScaling(spaces.Box(-np.inf, np.inf, (2,)))



def test_numpy_policy_folds_the_scaling_and_matches_predict(tmp_path):
    import gymnasium as gym

    class Env(gym.Env):
        observation_space = spaces.Box(low=np.array([0, -5, -180, 0], dtype=np.float32),
                                       high=np.array([150, 5, 180, 200], dtype=np.float32))
        action_space = spaces.Discrete(9)

        def reset(self, *, seed=None, options=None):
            super().reset(seed=seed)
            return self.observation_space.sample(), {}

        def step(self, action):
            return self.observation_space.sample(), 0.0, False, False, {}

    model = A2C("MlpPolicy", Env(), policy_kwargs=dict(features_extractor_class=BoxScaling,
                                                     net_arch=dict(pi=[64, 64], vf=[64, 64]),
                                                     activation_fn=th.nn.ELU), seed=0, device="cpu")
    with th.no_grad():  # make the first layer matter: large weights on the raw-magnitude inputs
        model.policy.mlp_extractor.policy_net[0].weight.mul_(5.0)
    rng = np.random.default_rng(0)
    obs = rng.uniform(Env.observation_space.low, Env.observation_space.high, (2000, 4)).astype(np.float32)
    expected, _ = model.predict(obs, deterministic=True)
    assert len(np.unique(expected)) > 2
    np.testing.assert_array_equal(NumpyPolicy.from_model(model).predict(obs), expected)
    model.save(tmp_path / "scaled.zip")
    from_zip = NumpyPolicy.from_zip(tmp_path / "scaled.zip")
    np.testing.assert_array_equal(from_zip.predict(obs), expected)
    from_zip.save_npz(tmp_path / "scaled.npz")
    np.testing.assert_array_equal(NumpyPolicy.load_npz(tmp_path / "scaled.npz").predict(obs), expected)
    loaded = A2C.load(tmp_path / "scaled.zip", device="cpu")  # plain A2C.load predicts on raw observations
    np.testing.assert_array_equal(loaded.predict(obs, deterministic=True)[0], expected)
