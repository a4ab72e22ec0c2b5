"""Headless rgb_array rendering shows both lanes with their limits, the ego car and the destination."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from env_helpers import DRIVING_TASK, LANE_KEEPING, scene
from highway_env.road.graphics import RoadObjectGraphics
from highway_env.vehicle.graphics import VehicleGraphics

from hrl_highway.envs.ego import EGO_COLOR


def has_color(frame: np.ndarray, color) -> bool:
    return bool(np.any(np.all(frame == np.array(color[:3], dtype=np.uint8), axis=-1)))


def test_rgb_array_frame_shows_ego_traffic_and_limits():
    env = gym.make(LANE_KEEPING, render_mode="rgb_array", config={"lane": "right"})
    env.reset(seed=0)
    u = env.unwrapped
    scene(u, [(1, 20.0, 25.0), (0, -15.0, 30.0)], ego_lane=1, ego_speed=25.0)
    frame = env.render()
    assert frame.shape == (u.config["screen_height"], u.config["screen_width"], 3) and frame.dtype == np.uint8
    assert has_color(frame, EGO_COLOR)  # the ego car, green
    assert has_color(frame, VehicleGraphics.DEFAULT_COLOR)  # traffic, yellow
    # the lane-limit labels are drawn at the left of each lane: compare with a frame without them
    u._draw_overlay = lambda surface: None
    plain = env.render()
    differs = np.any(frame != plain, axis=-1)
    rows = np.flatnonzero(differs.any(axis=1))
    assert differs[:, :200].sum() > 100  # text at the left
    assert rows.min() < frame.shape[0] / 2 < rows.max()  # labels on both lanes (and the status line)
    env.close()


def test_destination_is_drawn_when_in_view():
    env = gym.make(DRIVING_TASK, render_mode="rgb_array")
    env.reset(seed=1)
    u = env.unwrapped
    scene(u, [], ego_x=u.destination_x - 40.0, ego_lane=u.destination_lane)
    near = env.render()
    scene(u, [], ego_x=u.destination_x - 400.0, ego_lane=u.destination_lane)
    far = env.render()
    blue = RoadObjectGraphics.BLUE
    assert has_color(near, blue) and not has_color(far, blue)
    env.close()


def test_render_follows_the_ego_car_during_steps():
    env = gym.make(LANE_KEEPING, render_mode="rgb_array")
    env.reset(seed=2)
    first = env.render()
    for _ in range(40):
        env.step([4, 4])
    assert not np.array_equal(first, env.render())  # traffic moved relative to the ego car
    env.close()
