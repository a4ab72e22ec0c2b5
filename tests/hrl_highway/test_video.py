"""Videos of episodes: one frame per 40 Hz step (options and hand-overs included), H.264, the panel, errors."""

from __future__ import annotations

import shutil

import gymnasium as gym
import imageio
import imageio.v3 as iio
import numpy as np
import pytest

import hrl_highway.envs  # noqa: F401
from hrl_highway.cli import main
from hrl_highway.envs.controllers import RuleBasedMaster, stand_in_policies
from hrl_highway.episodes import policy_actor
from hrl_highway.video import record_episode
from hrl_highway.video_panel import PANEL_HEIGHT, compose_frame

#: highway-env's view of the road in this project's envs [px]
VIEW_WIDTH, VIEW_HEIGHT = 1280, 160


class OptionLog(gym.Wrapper):
    """Counts the 40 Hz steps of every option from the options env's ``info``, apart from the recorder."""

    def reset(self, **kwargs):
        self.options: list[tuple[str, int]] = []
        return self.env.reset(**kwargs)

    def step(self, action):
        result = self.env.step(action)
        info = result[4]
        self.options.append((info["maneuver"], info["option_steps"]))
        return result


def _frames(path) -> list[np.ndarray]:
    with imageio.get_reader(path) as reader:
        return [frame for frame in reader]


@pytest.fixture(scope="module")
def smoke_run(tmp_path_factory):
    run_dir = tmp_path_factory.mktemp("runs")
    assert main(["train-all", "--profile", "smoke", "--run-dir", str(run_dir), "--no-progress"]) == 0
    return run_dir


def test_stand_in_master_video_has_every_40hz_frame_with_the_panel(tmp_path):
    # right lane, destination on the left lane 250-300 m ahead: the rule-based master changes lanes at once,
    # and drives in lane after the change and its 5 s hand-over
    config = {"maneuver_policies": stand_in_policies(), "start_lane": "right", "destination_lane": "left",
              "destination_distance": [250.0, 300.0], "duration": 800}
    env = OptionLog(gym.make("hrl_highway/ManeuverSelection-v0", config=config, render_mode="rgb_array"))
    (tmp_path / "keep.txt").write_text("not a video")
    path = tmp_path / "episode.mp4"
    info = record_episode(env, RuleBasedMaster(), path, fps=40, seed=3)

    steps = sum(k for _, k in env.options)
    assert steps == env.unwrapped.task.steps == info.steps > 40
    assert info.frames == steps and info.decisions == len(env.options)
    # each frame is labelled with the option that drove its step
    label = {"lane_keeping_left": "driving_in_lane", "lane_keeping_right": "driving_in_lane",
             "lane_change_left": "left_lane_change", "lane_change_right": "right_lane_change"}
    assert info.maneuvers == tuple(m for stage, k in env.options for m in [label[stage]] * k)
    assert "left_lane_change" in info.maneuvers and "driving_in_lane" in info.maneuvers

    meta = iio.immeta(path)
    assert meta["codec"] == "h264" and meta["pix_fmt"].startswith("yuv420p") and meta["fps"] == 40.0
    assert meta["size"] == (info.width, info.height) == (VIEW_WIDTH, VIEW_HEIGHT + PANEL_HEIGHT)
    assert info.width % 2 == 0 and info.height % 2 == 0
    frames = _frames(path)
    assert len(frames) == info.frames
    assert sorted(p.name for p in tmp_path.iterdir()) == ["episode.mp4", "keep.txt"]  # no temporary file left

    # the last frame is the final state of the simulation with the panel below it
    raw = env.unwrapped.render()
    last = frames[-1].astype(np.int16)
    assert np.abs(last[:VIEW_HEIGHT] - raw).mean() < 3.0
    panel = last[VIEW_HEIGHT:]
    assert (panel.max(axis=2) > 180).mean() > 0.01  # text on the panel's dark background
    assert np.abs(panel - raw[-PANEL_HEIGHT:]).mean() > 30.0  # unlike the road it replaces
    # the maneuver's label changes the panel: a lane-change frame against a driving-in-lane frame
    change = info.maneuvers.index("left_lane_change")
    keep = info.maneuvers.index("driving_in_lane")
    label_area = (slice(VIEW_HEIGHT, VIEW_HEIGHT + 26), slice(0, 250))
    assert np.abs(frames[change][label_area].astype(np.int16) - frames[keep][label_area]).mean() > 10.0


def test_lane_change_video_includes_the_hand_over_steps(tmp_path):
    from hrl_highway.envs.controllers import LaneChangeController

    env = gym.make("hrl_highway/LaneChangeLeft-v0", config={"handover_steps": 40}, render_mode="rgb_array")
    info = record_episode(env, policy_actor(LaneChangeController("left")), tmp_path / "lc.mp4", fps=80, seed=0)
    sim = env.unwrapped
    assert sim.handover_steps_driven == 40  # all inside the last env step
    assert info.frames == sim.steps == info.steps and info.decisions == sim.steps - 40
    # the completion frame and the 40 hand-over frames show the new lane's driving-in-lane policy
    assert info.maneuvers.count("driving_in_lane") == 41 and info.maneuvers[-42] == "left_lane_change"
    assert info.outcome == "lane change succeeded"
    assert iio.immeta(tmp_path / "lc.mp4")["fps"] == 80.0
    assert len(_frames(tmp_path / "lc.mp4")) == info.frames


def test_failed_recording_leaves_no_file(tmp_path):
    env = gym.make("hrl_highway/LaneKeeping-v0", render_mode="rgb_array")
    calls = []

    def act(obs, env):
        calls.append(1)
        if len(calls) > 5:
            raise KeyboardInterrupt
        return np.array([4, 4])

    with pytest.raises(KeyboardInterrupt):
        record_episode(env, act, tmp_path / "broken.mp4", seed=0)
    assert list(tmp_path.iterdir()) == []


def test_a_frame_has_one_status_line_the_panels(tmp_path):
    env = gym.make("hrl_highway/DrivingTask-v0", config={"duration": 5}, render_mode="rgb_array")
    seen = []

    def act(obs, env):
        seen.append(list(env.unwrapped.overlay_texts))  # what the view drew on the frame before this step
        return np.array([4, 4])

    info = record_episode(env, act, tmp_path / "task.mp4", seed=0)
    assert info.frames == 5 and len(seen) == 5
    for texts in seen:  # lane limits and no status line in the view: the panel below it has the one line
        assert [t for t in texts if "lane" in t and "km/h" in t and not t.startswith("V ")] == [
            "left lane 100-120 km/h", "right lane 60-100 km/h"]
        assert not any(t.startswith("V ") for t in texts)
    assert env.unwrapped.config["status_line"] is True  # the env's own setting back after recording
    env.render()
    assert sum(t.startswith("V ") for t in env.unwrapped.overlay_texts) == 1
    env.close()


def test_compose_frame_pads_to_even_dimensions():
    view = np.full((201, 799, 3), 100, np.uint8)
    panel = np.full((20, 799, 3), 7, np.uint8)
    frame = compose_frame(view, panel)
    assert frame.shape == (222, 800, 3)
    assert (frame[:201, :799] == 100).all() and (frame[201:221, :799] == 7).all()
    assert (frame[221] == 0).all() and (frame[:, 799] == 0).all()


def test_flat_and_hrl_videos_from_a_run_folder(smoke_run, tmp_path, capsys):
    out = tmp_path / "videos"
    assert main(["video", "--policy", "flat", "--run-dir", str(smoke_run), "--episodes", "2", "--seed", "5",
                 "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    paths = [out / "flat_paper_seed5.mp4", out / "flat_paper_seed6.mp4"]
    for path in paths:
        assert str(path) in printed
        meta = iio.immeta(path)
        assert meta["codec"] == "h264" and meta["size"] == (VIEW_WIDTH, VIEW_HEIGHT + PANEL_HEIGHT)
        assert len(_frames(path)) >= 1
    assert sorted(out.iterdir()) == paths

    assert main(["video", "--policy", "hrl", "--run-dir", str(smoke_run), "--episodes", "1", "--protocol",
                 "random", "--out", str(out)]) == 0
    path = out / "hrl_random_seed0.mp4"
    assert str(path) in capsys.readouterr().out and iio.immeta(path)["codec"] == "h264"


def test_unwritable_output_is_an_error_before_any_frame(tmp_path, capsys):
    blocker = tmp_path / "a_file"
    blocker.write_text("x")
    out = blocker / "videos"
    assert main(["video", "--stand-ins", "--out", str(out)]) == 2
    error = capsys.readouterr().err
    assert str(out) in error and "not a folder" in error
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a_file"] and blocker.read_text() == "x"


def test_run_folder_missing_a_stage_names_it_and_the_command(smoke_run, tmp_path, capsys):
    run_dir = tmp_path / "run"
    shutil.copytree(smoke_run, run_dir, ignore=lambda folder, names: ["master"] if folder == str(smoke_run) else [])
    out = tmp_path / "videos"
    assert main(["video", "--policy", "hrl", "--run-dir", str(run_dir), "--out", str(out)]) == 2
    error = capsys.readouterr().err
    assert "'master'" in error and f"hrl-highway train master --run-dir {run_dir}" in error
    assert "lane_keeping_left'" not in error  # only what is missing
    assert not out.exists()


def test_missing_shipped_policies_name_the_folder_and_make_train_all(tmp_path, monkeypatch, capsys):
    import hrl_highway.video as video

    monkeypatch.setattr(video, "pretrained_folder", lambda: tmp_path / "pretrained")
    assert main(["video", "--out", str(tmp_path / "videos")]) == 2
    error = capsys.readouterr().err
    assert str(tmp_path / "pretrained") in error and "make train-all" in error and "--stand-ins" in error
    assert not (tmp_path / "videos").exists()
