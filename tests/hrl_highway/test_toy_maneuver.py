"""The registry's point, proved: a toy maneuver added here by a registry entry, its env and its indicator column
only (no project module touched) is trained by the smoke pipeline, evaluated and rendered to a video.

The toy drives in the left lane (a :class:`~hrl_highway.envs.lane_keeping.LaneKeepingEnv`) but observes a subset
of indicators of its own, so its networks differ from every shipped stage's.
"""

from __future__ import annotations

import csv
import json
from types import MappingProxyType

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.envs.registration import EnvSpec

from hrl_highway import curve_figures, curves
from hrl_highway.agents.numpy_policy import NumpyPolicy
from hrl_highway.benchmarks import simulation
from hrl_highway.cli import main
from hrl_highway.envs import indicators, registry
from hrl_highway.envs.lane_keeping import LaneKeepingEnv

TOY = "toy_maneuver"
TOY_ENV_ID = "hrl_highway_test/ToyManeuver-v0"
#: the toy's indicator column: the ego's own state and the distances to the neighbours ahead
TOY_INDICATORS = ("V", "D_D", "D_LF", "D_RF", "V_LF", "V_RF")


class ToyManeuverEnv(LaneKeepingEnv):
    """Driving in lane, on the toy's indicator column only."""

    @property
    def networks(self) -> tuple[str, str]:
        return TOY, TOY


@pytest.fixture
def toy_maneuver(monkeypatch):
    """The toy's registry entry, its env (a gymnasium id) and its indicator column (an ``indicators.SUBSETS``
    entry), for the test's duration."""
    monkeypatch.setitem(indicators.SUBSETS, TOY, np.array([indicators.INDEX[n] for n in TOY_INDICATORS]))
    monkeypatch.setitem(gym.registry, TOY_ENV_ID, EnvSpec(TOY_ENV_ID, entry_point=f"{__name__}:ToyManeuverEnv"))
    monkeypatch.setitem(registry.STAGES, TOY, registry.Stage(
        TOY, TOY_ENV_ID, (TOY, TOY), env_config=MappingProxyType({"lane": "left"}), lane="left", kind="toy",
        label="toy maneuver"))
    return registry.STAGES[TOY]


def test_a_toy_maneuver_trains_evaluates_and_renders(toy_maneuver, tmp_path):
    profile = tmp_path / "toy.yaml"
    profile.write_text("base: smoke\nstages:\n  " + TOY + ":\n    total_timesteps: 320\n    n_envs: 2\n"
                       "    vec_env: dummy\n    checkpoint_freq: 160\n    eval_episodes: 2\n    log_interval: 1\n"
                       "    env_config: {duration: 100}\n")
    run_dir = tmp_path / "runs"
    assert main(["train", TOY, "--profile", str(profile), "--run-dir", str(run_dir), "--no-progress"]) == 0
    done = json.loads((run_dir / TOY / "done.json").read_text())
    assert done["stage"] == TOY and done["timesteps"] >= 320
    for role in registry.ROLES:  # its networks observe its own column
        assert tuple(NumpyPolicy.load_npz(run_dir / TOY / f"{role}.npz").obs_shape) == (len(TOY_INDICATORS),)

    out = tmp_path / "eval"
    assert main(["eval", "--run-dir", str(run_dir), "--tasks", "0", "--maneuvers", TOY, "--maneuver-episodes", "2",
                 "--workers", "1", "--out", str(out)]) == 0
    with open(out / "maneuvers.csv") as f:
        rows = list(csv.DictReader(f))
    assert [r["stage"] for r in rows] == [TOY, TOY]
    assert all(r["mean_abs_offset_m"] != "" and r["success"] == "" for r in rows)  # kept its lane: no lane change
    assert [m["stage"] for m in json.loads((out / "evaluation.json").read_text())["maneuvers"]] == [TOY]

    videos = tmp_path / "videos"
    assert main(["video", "--policy", TOY, "--run-dir", str(run_dir), "--episodes", "1", "--out", str(videos)]) == 0
    (video,) = videos.glob("*.mp4")
    assert video.name == f"{TOY}_seed0.mp4" and video.stat().st_size > 1000
    # and the commands that measure stages offer it too (a ManeuverA2C stage with an env)
    assert TOY in curve_figures.CURVE_STAGES and TOY in curves.DEFAULT_STAGES and TOY in simulation.BENCH_STAGES


def test_without_its_entry_the_toy_is_unknown(tmp_path):
    """The toy exists only through its entry: without it, every command refuses the name."""
    assert TOY not in registry.STAGES
    with pytest.raises(SystemExit):
        main(["train", TOY, "--run-dir", str(tmp_path)])
    with pytest.raises(SystemExit):
        main(["video", "--policy", TOY, "--out", str(tmp_path)])
