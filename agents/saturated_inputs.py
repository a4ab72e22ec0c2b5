"""A features extractor that bounds some inputs of a network: ``saturation * tanh(x / saturation)``.

Beyond the paper (``docs/decisions.md#d27``). The indicators enter the networks offset and scaled
(:mod:`hrl_highway.envs.indicators`): a gap to another car as ``D / 10`` m, so a leader at the 200 m sensing range is
an input of 20 while a speed of 60-120 km/h is -1..1. Driving-in-lane acceleration networks trained so let a far
leader outweigh their own speed: with the leader 150-200 m ahead they accelerate whatever the speed, up to the car's
150 km/h. Bounded with :class:`SaturatedInputs` (``4 tanh(D / 40 m)``: ``D / 10`` within a few metres of the car, as
before, and about 4 from 100 m on) the same networks keep the lane's limits.

The bound belongs to the network, not to the env: every env builds the same observation for a network, and a
network saved with this extractor bounds its own inputs (SB3 saves the extractor class and its arguments in the
model's ``policy_kwargs``; :class:`~hrl_highway.agents.numpy_policy.NumpyPolicy` evaluates it without torch). So
networks trained without it are read as before.
"""

from __future__ import annotations

from collections.abc import Sequence

import gymnasium as gym
import torch as th
from stable_baselines3.common.torch_layers import FlattenExtractor


class SaturatedInputs(FlattenExtractor):
    """SB3's ``FlattenExtractor`` with the inputs at ``saturated_inputs`` bounded by ``saturation * tanh(x /
    saturation)``; the others pass unchanged. It has no parameters.

    :param observation_space: the network's observation space (a ``Box``)
    :param saturated_inputs: positions in the flattened observation to bound
    :param saturation: the bound (> 0), in the input's units (``4.0`` for a gap input ``D / 10``: 40 m)
    """

    def __init__(self, observation_space: gym.Space, saturated_inputs: Sequence[int] = (), saturation: float = 4.0):
        super().__init__(observation_space)
        self.saturated_inputs = [int(i) for i in saturated_inputs]
        self.saturation = float(saturation)
        if not self.saturation > 0:
            raise ValueError(f"saturation must be > 0, got {self.saturation}")
        if any(not 0 <= i < self.features_dim for i in self.saturated_inputs):
            raise ValueError(f"saturated inputs {self.saturated_inputs} outside an observation of {self.features_dim}")
        mask = th.zeros(self.features_dim, dtype=th.bool)
        mask[self.saturated_inputs] = True
        self.register_buffer("mask", mask, persistent=False)  # not in the state dict: the arguments rebuild it

    def forward(self, observations: th.Tensor) -> th.Tensor:
        x = self.flatten(observations)
        if not self.saturated_inputs:
            return x
        return th.where(self.mask, self.saturation * th.tanh(x / self.saturation), x)
