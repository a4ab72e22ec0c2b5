"""Fixed input scaling for the policy and value networks.

The indicators come in the paper's units (km/h, m, deg), so their magnitudes range from 0.1 to
a few hundred. :class:`BoxScaling` maps every component of a bounded ``Box`` observation from
its bounds to [-1, 1] before the first layer: a constant affine map derived from the
observation space alone, saved with the policy (so ``A2C.load`` predicts on raw observations)
and folded into the first layer by :class:`~hrl_highway.agents.numpy_policy.NumpyPolicy`.
"""

from __future__ import annotations

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.preprocessing import get_flattened_obs_dim
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor


def box_scaling(space: spaces.Box) -> tuple[np.ndarray, np.ndarray]:
    """``(center, inverse half range)`` of a bounded Box, flattened (components with equal
    bounds are only centred).

    :raises ValueError: if a bound is infinite
    """
    low, high = space.low.astype(np.float64).ravel(), space.high.astype(np.float64).ravel()
    if not (np.all(np.isfinite(low)) and np.all(np.isfinite(high))):
        raise ValueError(f"BoxScaling needs finite bounds, got {space}")
    half = 0.5 * (high - low)
    return 0.5 * (high + low), np.where(half > 0, 1.0 / np.where(half > 0, half, 1.0), 1.0)


class BoxScaling(BaseFeaturesExtractor):
    """Flatten and map each component from its Box bounds to [-1, 1].

    :param observation_space: a Box with finite bounds
    """

    def __init__(self, observation_space: spaces.Box) -> None:
        super().__init__(observation_space, get_flattened_obs_dim(observation_space))
        center, inverse_half = box_scaling(observation_space)
        self.register_buffer("center", th.as_tensor(center, dtype=th.float32))
        self.register_buffer("inverse_half", th.as_tensor(inverse_half, dtype=th.float32))

    def forward(self, observations: th.Tensor) -> th.Tensor:
        return (th.flatten(observations, start_dim=1) - self.center) * self.inverse_half
