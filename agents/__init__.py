"""Learners of hrl-highway, built on Stable-Baselines3 and sb3-contrib.

- :class:`ManeuverA2C`: one A2C per network pair of a maneuver (lateral SP/SV-Net, longitudinal
  AP/AV-Net) on one vectorised env, the paper's parallel learners.
- :class:`MaskableA2C`: A2C's update with sb3-contrib's maskable policy, for the master policy.
- :class:`NumpyPolicy`: torch-free deterministic inference of frozen policies inside env workers.

The names are imported lazily, so that ``hrl_highway.agents.numpy_policy`` (used inside env
workers) does not pull in torch through this package.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "ManeuverA2C": "hrl_highway.agents.maneuver_a2c",
    "MaskableA2C": "hrl_highway.agents.maskable_a2c",
    "NumpyPolicy": "hrl_highway.agents.numpy_policy",
}

__all__ = list(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'hrl_highway.agents' has no attribute {name!r}")
