"""The two-lane highway scenarios of hrl-highway, registered as gymnasium environments.

``import hrl_highway.envs`` registers the ids below (idempotently). The module-qualified form
``gymnasium.make("hrl_highway.envs:hrl_highway/LaneKeeping-v0")`` imports this module first,
so it also works in fresh ``SubprocVecEnv`` workers started by forkserver or spawn.
"""

from __future__ import annotations

import os

if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
    # Headless: SDL's dummy video and audio drivers, chosen before pygame is imported (here, before the
    # scenario modules and highway-env import it), so that SDL does not try a desktop's drivers and print
    # "XDG_RUNTIME_DIR is invalid or not set". rgb_array rendering draws offscreen and needs no display; with
    # a display, "human" windows work as before. A driver the user has set is kept.
    os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
    os.environ.setdefault("SDL_AUDIODRIVER", "dummy")

import gymnasium as gym  # noqa: E402  (after the SDL drivers: gymnasium's imports may bring pygame)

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
