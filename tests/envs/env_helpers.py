"""Helpers to build envs and hand-made scenes for the env tests."""

from __future__ import annotations

import gymnasium as gym

import hrl_highway.envs  # noqa: F401  (registration)

LANE_KEEPING = "hrl_highway/LaneKeeping-v0"
LANE_CHANGE_LEFT = "hrl_highway/LaneChangeLeft-v0"
LANE_CHANGE_RIGHT = "hrl_highway/LaneChangeRight-v0"
DRIVING_TASK = "hrl_highway/DrivingTask-v0"
SCENARIOS = (LANE_KEEPING, LANE_CHANGE_LEFT, LANE_CHANGE_RIGHT, DRIVING_TASK)


def make(env_id: str, seed: int = 0, **config):
    """A reset env (unwrapped) of ``env_id`` with ``config``."""
    env = gym.make(env_id, config=config)
    env.reset(seed=seed)
    return env.unwrapped


def place_ego(env, x=0.0, y=None, speed=None, heading=0.0, steering=0.0, acceleration=0.0, lane=None) -> None:
    """Put the ego car in a given state (``lane`` sets ``y`` to that lane's centre)."""
    ego = env.vehicle
    if lane is not None:
        y = env.road.lane_center(lane)
    ego.x = float(x)
    if y is not None:
        ego.y = float(y)
    if speed is not None:
        ego.u = float(speed)
    ego.psi, ego.v_lat, ego.yaw_rate = float(heading), 0.0, 0.0
    ego.steering, ego.acceleration = float(steering), float(acceleration)
    ego.crashed = False
    env.refresh()


def scene(env, cars, ego_x=0.0, ego_lane=None, ego_y=None, ego_speed=25.0) -> None:
    """Replace traffic by ``cars`` = [(lane, x, speed[, acceleration]), ...] and place the ego car."""
    lanes = [c[0] for c in cars]
    xs = [c[1] for c in cars]
    speeds = [c[2] for c in cars]
    accs = [c[3] if len(c) > 3 else 0.0 for c in cars]
    env.traffic.set_cars(lanes, xs, speeds, accs)
    place_ego(env, x=ego_x, y=ego_y, speed=ego_speed, lane=ego_lane)
