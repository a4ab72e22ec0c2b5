"""Learners of hrl-highway, built on Stable-Baselines3 and sb3-contrib.

- :class:`ManeuverA2C`: one A2C per network pair of a maneuver (lateral SP/SV-Net, longitudinal
  AP/AV-Net) on one vectorised env, the paper's parallel learners.
- :class:`MaskableA2C`: A2C's update with sb3-contrib's maskable policy, for the master policy.
- :class:`NumpyPolicy`: torch-free deterministic inference of frozen policies inside env workers.
"""

from hrl_highway.agents.maneuver_a2c import ManeuverA2C
from hrl_highway.agents.maskable_a2c import MaskableA2C
from hrl_highway.agents.numpy_policy import NumpyPolicy

__all__ = ["ManeuverA2C", "MaskableA2C", "NumpyPolicy"]
