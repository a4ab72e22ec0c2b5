"""Headless rgb_array rendering: both lanes with their limits, the ego car, the labelled destination, one status
line; the road filling the view; real-time frame rates; no SDL warnings without a display."""

from __future__ import annotations

import os
import subprocess
import sys
import types

import gymnasium as gym
import numpy as np
import pytest
from env_helpers import DRIVING_TASK, LANE_KEEPING, SCENARIOS, place_ego, scene
from highway_env.road.graphics import RoadObjectGraphics
from highway_env.vehicle.graphics import VehicleGraphics

from hrl_highway.envs import ENV_IDS
from hrl_highway.envs.controllers import stand_in_policies
from hrl_highway.envs.ego import EGO_COLOR
from hrl_highway.envs.highway import format_distance
from hrl_highway.envs.road import LANE_NAMES
from hrl_highway.episodes import simulation_env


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


# ---------------------------------------------------------------------- frame rate, zoom, labels, headless
#: the least share of a rendered view's height that the road band (edge line to edge line) fills
ROAD_SHARE_OF_VIEW = 0.5


def road_band_rows(frame: np.ndarray) -> tuple[int, int]:
    """First and last row of the road band: the rows of its two continuous white edge lines."""
    white = np.all(frame >= 250, axis=-1).mean(axis=1) > 0.9
    rows = np.flatnonzero(white)
    return int(rows.min()), int(rows.max())


#: what an id needs besides its defaults: the options env has no default maneuver policies
REQUIRED_CONFIG = {"hrl_highway/ManeuverSelection-v0": {"maneuver_policies": stand_in_policies()}}


@pytest.mark.parametrize("env_id", list(ENV_IDS))
def test_render_fps_is_the_simulation_frequency_so_videos_play_in_real_time(env_id):
    # gymnasium's RecordVideo takes its frame rate from metadata["render_fps"] when it wraps the env
    env = gym.make(env_id, config=REQUIRED_CONFIG.get(env_id, {}), render_mode="rgb_array")
    frequency = simulation_env(env).config["simulation_frequency"]
    assert env.metadata["render_fps"] == frequency == 40
    env.reset(seed=0)  # highway-env sets it anew at every reset (to twice the policy frequency before)
    assert env.metadata["render_fps"] == frequency
    recorder = types.SimpleNamespace(frames_per_sec=30, recording=False)  # a RecordVideo, as the hook sees it
    env.unwrapped.set_record_video_wrapper(recorder)  # highway-env's hook for the frames inside a step
    assert recorder.frames_per_sec == frequency and env.metadata["render_fps"] == frequency
    env.close()


@pytest.mark.parametrize("env_id", SCENARIOS)
def test_render_fps_follows_another_simulation_frequency(env_id):
    env = gym.make(env_id, config={"simulation_frequency": 20, "policy_frequency": 20})
    assert env.metadata["render_fps"] == 20
    env.reset(seed=0)
    assert env.metadata["render_fps"] == 20
    # another env's frequency is its own (highway-env's metadata is one dict shared by every env class)
    assert gym.make(LANE_KEEPING).metadata["render_fps"] == 40


def test_the_road_fills_the_view_at_the_default_zoom_and_scales_with_it():
    env = gym.make(LANE_KEEPING, render_mode="rgb_array", config={"lane": "left"})
    env.reset(seed=0)
    u = env.unwrapped
    frame = env.render()
    top, bottom = road_band_rows(frame)
    band = bottom - top + 1
    assert band >= ROAD_SHARE_OF_VIEW * frame.shape[0]
    assert band == pytest.approx(2 * u.config["lane_width"] * u.config["scaling"], abs=3)
    # the road stays centred whichever lane the ego car drives in
    place_ego(u, x=u.vehicle.x, lane=1)
    assert road_band_rows(env.render()) == (top, bottom)
    env.close()
    zoomed = gym.make(LANE_KEEPING, render_mode="rgb_array", config={"lane": "left", "scaling": 6.0})
    zoomed.reset(seed=0)
    top, bottom = road_band_rows(zoomed.render())
    assert bottom - top + 1 == pytest.approx(band / 2, abs=3)
    zoomed.close()


def test_format_distance_has_no_negative_zero():
    assert format_distance(-0.4) == "0 m" and format_distance(0.4) == "0 m" and format_distance(-0.0) == "0 m"
    assert format_distance(-1.6) == "-2 m" and format_distance(512.5) == "512 m"
    assert format_distance(38.2, 5) == "   38 m"


def test_destination_label_and_status_line_at_the_destination():
    env = gym.make(DRIVING_TASK, render_mode="rgb_array")
    env.reset(seed=1)
    u = env.unwrapped
    scene(u, [], ego_x=u.destination_x - 40.0, ego_lane=u.destination_lane)
    env.render()
    lane = LANE_NAMES[u.destination_lane]
    assert u.overlay_texts.count("destination") == 1  # the marker's label
    assert [t for t in u.overlay_texts if t.startswith("V ")] == [f"V  90.0 km/h   destination 40 m ({lane} lane)"]
    # just past it, as on an episode's last frame: 0 m, never "-0 m"
    scene(u, [], ego_x=u.destination_x + 0.3, ego_lane=u.destination_lane)
    env.render()
    status = [t for t in u.overlay_texts if t.startswith("V ")]
    assert status == [f"V  90.0 km/h   destination 0 m ({lane} lane)"] and not any("-0" in t for t in u.overlay_texts)
    scene(u, [], ego_x=u.destination_x - 400.0, ego_lane=u.destination_lane)
    env.render()
    assert "destination" not in u.overlay_texts  # out of view: only the status line tells the distance
    # config status_line: the view without it
    u.config["status_line"] = False
    env.render()
    assert not any(t.startswith("V ") for t in u.overlay_texts)
    env.close()


def test_headless_rendering_prints_no_sdl_warnings_and_still_draws(tmp_path):
    code = (
        "import gymnasium as gym, numpy as np, hrl_highway.envs\n"
        "env = gym.make('hrl_highway/LaneKeeping-v0', render_mode='rgb_array')\n"
        "env.reset(seed=0)\n"
        "frame = env.render()\n"
        "print(frame.shape, int(np.all(frame >= 250, axis=-1).sum()))\n"
        "env.close()\n"
    )
    environ = {k: v for k, v in os.environ.items()
               if k not in ("DISPLAY", "WAYLAND_DISPLAY", "XDG_RUNTIME_DIR", "SDL_VIDEODRIVER", "SDL_AUDIODRIVER")}
    done = subprocess.run([sys.executable, "-c", code], env=environ, cwd=tmp_path, capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 0, done.stderr
    assert "XDG_RUNTIME_DIR" not in done.stderr and "ALSA" not in done.stderr
    shape, white = done.stdout.split(")")[0] + ")", int(done.stdout.split(")")[1])
    assert shape == "(160, 1280, 3)" and white > 1000  # the lines were drawn (the dummy driver draws too)
