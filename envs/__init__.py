"""The two-lane highway scenarios of hrl-highway, registered as gymnasium environments.

``import hrl_highway.envs`` registers the ids below (idempotently). The module-qualified form
``gymnasium.make("hrl_highway.envs:hrl_highway/LaneKeeping-v0")`` imports this module first,
so it also works in fresh ``SubprocVecEnv`` workers started by forkserver or spawn.
"""

from __future__ import annotations

import gymnasium as gym

ENV_IDS = {
    "hrl_highway/LaneKeeping-v0": "hrl_highway.envs.lane_keeping:LaneKeepingEnv",
    "hrl_highway/LaneChangeLeft-v0": "hrl_highway.envs.lane_change:LaneChangeLeftEnv",
    "hrl_highway/LaneChangeRight-v0": "hrl_highway.envs.lane_change:LaneChangeRightEnv",
    "hrl_highway/DrivingTask-v0": "hrl_highway.envs.driving_task:DrivingTaskEnv",
    "hrl_highway/ManeuverSelection-v0": "hrl_highway.envs.maneuver_selection:ManeuverSelectionEnv",
}


def register_envs() -> None:
    """Register every id that is not registered yet (safe to call many times)."""
    for env_id, entry_point in ENV_IDS.items():
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point=entry_point)


register_envs()

__all__ = ["ENV_IDS", "register_envs"]
