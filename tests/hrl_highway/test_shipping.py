"""Exporting a run into the package's pretrained folder: plain SB3 files, a quarter of the size, the
trained weights rounded to float16."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from stable_baselines3 import A2C

from hrl_highway.agents import MaskableA2C
from hrl_highway.agents.policy_store import load_maneuver_policies
from hrl_highway.config import STAGES
from hrl_highway.shipping import export_run


def test_export_rounds_the_weights_to_float16_keeps_records_and_quarters_the_files(smoke_run, tmp_path):
    destination = export_run(smoke_run, tmp_path / "pretrained")
    env = gym.make("hrl_highway/LaneKeeping-v0", config={"lane": "right"})
    obs = [env.reset(seed=s)[0] for s in range(50)]
    for role in ("lateral", "longitudinal"):
        shipped = A2C.load(destination / "lane_keeping_right" / f"{role}.zip", device="cpu")
        trained = A2C.load(smoke_run / "lane_keeping_right" / f"{role}.zip", device="cpu")
        shipped_weights, trained_weights = shipped.policy.state_dict(), trained.policy.state_dict()
        for name, weight in trained_weights.items():
            assert shipped_weights[name].dtype == th.float32  # loading casts back
            th.testing.assert_close(shipped_weights[name], weight.half().float(), rtol=0, atol=0)
        batch = th.as_tensor(np.stack([o[role] for o in obs]))
        with th.no_grad():
            th.testing.assert_close(shipped.policy.get_distribution(batch).distribution.logits,
                                    trained.policy.get_distribution(batch).distribution.logits, rtol=0, atol=1e-2)
        assert trained.tensorboard_log and shipped.tensorboard_log is None  # no folder of the run's machine
        size = (destination / "lane_keeping_right" / f"{role}.zip").stat().st_size
        assert size < 0.3 * (smoke_run / "lane_keeping_right" / f"{role}.zip").stat().st_size
    master = MaskableA2C.load(destination / "master" / "master.zip", device="cpu")
    assert master.observation_space.shape == (26,)
    for stage in STAGES:
        for name in ("config.yaml", "evaluation.json", "done.json"):
            assert (destination / stage / name).is_file()
    # the options env drives the exported folder's maneuver networks
    options = gym.make("hrl_highway/ManeuverSelection-v0",
                       config={"maneuver_policies": load_maneuver_policies(destination)})
    options.reset(seed=0)
    _, _, _, _, info = options.step(0)
    assert info["option_steps"] >= 1


def test_export_refuses_an_unfinished_run(tmp_path):
    (tmp_path / "runs" / "lane_keeping_left").mkdir(parents=True)
    with pytest.raises(FileNotFoundError, match="hrl-highway train-all --run-dir"):
        export_run(tmp_path / "runs", tmp_path / "pretrained")
    assert not (tmp_path / "pretrained").exists()


def test_shipped_maneuver_networks_have_torch_free_exports_that_act_alike(smoke_run, tmp_path):
    from hrl_highway.agents import NumpyPolicy
    from hrl_highway.agents.policy_store import load_network

    destination = export_run(smoke_run, tmp_path / "pretrained")
    rng = np.random.default_rng(0)
    for stage in ("lane_keeping_left", "lane_change_right", "flat"):
        for role in ("lateral", "longitudinal"):
            zip_file, npz = destination / stage / f"{role}.zip", destination / stage / f"{role}.npz"
            assert npz.stat().st_mtime >= zip_file.stat().st_mtime  # so the envs prefer the export
            exported, model = NumpyPolicy.load_npz(npz), A2C.load(zip_file, device="cpu")
            assert exported.dtype == np.float32  # stored in float16, computed in float32 as torch
            obs = rng.uniform(-2, 2, size=(200, *model.observation_space.shape)).astype(np.float32)
            np.testing.assert_array_equal(exported.predict(obs), model.predict(obs, deterministic=True)[0])
    _, path = load_network(destination, "lane_change_left", "lateral")
    assert path.suffix == ".npz"


def test_the_shipped_folder_uses_its_exports_whatever_the_file_times(smoke_run, tmp_path, monkeypatch):
    """A git checkout gives the files of the shipped folder arbitrary times; its exports are used anyway
    (a run folder still falls back to a zip newer than its export)."""
    import os

    import hrl_highway.agents.policy_store as store

    destination = export_run(smoke_run, tmp_path / "pretrained")
    zip_file = destination / "lane_keeping_left" / "lateral.zip"
    later = zip_file.stat().st_mtime + 100
    os.utime(zip_file, (later, later))
    assert store.load_network(destination, "lane_keeping_left", "lateral")[1].suffix == ".zip"  # a run folder
    monkeypatch.setattr(store, "pretrained_folder", lambda: destination)
    assert store.load_network(destination, "lane_keeping_left", "lateral")[1].suffix == ".npz"


def test_exporting_chosen_stages_keeps_the_destinations_others_byte_for_byte(smoke_run, tmp_path):
    import json
    import shutil

    destination = export_run(smoke_run, tmp_path / "pretrained")
    before = {p.relative_to(destination): p.read_bytes() for p in destination.rglob("*") if p.is_file()}
    run = tmp_path / "flat_only"  # a run folder holding only a retrained flat baseline
    shutil.copytree(smoke_run / "flat", run / "flat")
    record = json.loads((run / "flat" / "done.json").read_text())
    (run / "flat" / "done.json").write_text(json.dumps({**record, "train_seconds": 12345.0}))
    assert export_run(run, destination, stages=["flat"]) == destination
    after = {p.relative_to(destination): p.read_bytes() for p in destination.rglob("*") if p.is_file()}
    assert {path.parts[0] for path in after} == set(STAGES)
    assert {path: data for path, data in after.items() if path.parts[0] != "flat"} == {
        path: data for path, data in before.items() if path.parts[0] != "flat"}
    assert json.loads((destination / "flat" / "done.json").read_text())["train_seconds"] == 12345.0
    assert not destination.with_name(destination.name + ".new").exists()
    with pytest.raises(FileNotFoundError, match=r"no finished stage\(s\) \['master'\].*hrl-highway train master"):
        export_run(run, destination, stages=["master"])
    with pytest.raises(FileNotFoundError, match=r"has no stage\(s\) \[.*'master'.*\] to keep beside"):
        export_run(run, tmp_path / "elsewhere", stages=["flat"])
    with pytest.raises(ValueError, match=r"unknown stage\(s\) \['takeover'\]"):
        export_run(run, destination, stages=["takeover"])
    assert {p.relative_to(destination): p.read_bytes() for p in destination.rglob("*") if p.is_file()} == after
