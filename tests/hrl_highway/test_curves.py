"""Training curves: tiny real runs read back from TensorBoard, their hand-over, resumption, the plot of real runs,
the CLI."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import yaml
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

from hrl_highway import curves
from hrl_highway.agents.policy_store import pretrained_folder
from hrl_highway.cli import main
from hrl_highway.curve_figures import load_curves, plot_curves, read_scalars
from hrl_highway.curves import resolve_handover, run_curves, run_env_config
from hrl_highway.run_folder import DONE

#: A tiny experiment: 5 updates per epoch, 2 epochs, 30-step episodes, in this process
TINY = dict(seeds=2, epochs=2, settings=(2, 1), updates_per_epoch=5, vec_env="dummy", env_config={"duration": 30},
            log=None)
STAGES = ("lane_keeping_left", "lane_change_left")


@pytest.fixture(scope="module")
def experiment(tmp_path_factory):
    out = tmp_path_factory.mktemp("curves")
    records = run_curves(out, stages=STAGES, **TINY)
    return out, records


def _event_files(folder):
    return {path: path.stat().st_mtime_ns for path in folder.rglob("events.out.tfevents.*")}


# ---------------------------------------------------------------------- real (tiny) runs
def test_runs_write_tensorboard_logs_that_load_curves_reads(experiment):
    out, records = experiment
    assert len(records) == 8 and all(record["trained"] for record in records)
    loaded = load_curves(out)
    assert [(run.stage, run.n_envs, run.seed) for run in loaded] == [
        (stage, n_envs, seed) for stage in ("lane_keeping_left", "lane_change_left") for n_envs in (2, 1) for seed in (0, 1)
    ]
    for run in loaded:
        folder = out / run.stage / f"n{run.n_envs}_seed{run.seed}"
        assert (folder / DONE).is_file()
        # same number of updates (10) for both settings, so twice the env steps with 2 envs
        assert run.info["updates"] == 10 and run.info["env_steps"] == 10 * run.n_envs * 10
        assert set(run.series) == {"lateral", "longitudinal"}
        for points in run.series.values():
            epochs = points[:, 0]
            # logged every update (5 per epoch): epochs are multiples of 0.2, ending at epoch 2 in both settings
            assert len(points) >= 5 and epochs[-1] == pytest.approx(2.0)
            np.testing.assert_allclose(epochs * 5, np.round(epochs * 5), atol=1e-9)
            assert np.all(np.diff(epochs) > 0)
        if run.stage == "lane_keeping_left":
            # +1 per step in lane, 30-step episodes: a return in (0, 30]
            assert np.all((run.series["lateral"][:, 1] > 0) & (run.series["lateral"][:, 1] <= 30))


def test_runs_train_through_the_pipelines_stage_runner(experiment):
    _, records = experiment
    for record in records:
        folder, stage = Path(record["folder"]), record["stage"]
        config = yaml.safe_load((folder / stage / "config.yaml").read_text())
        assert (config["profile"], config["seed"]) == ("default", record["seed"])  # the run's seed, not the profile's
        assert config["stage"]["n_envs"] == record["n_envs"] and config["stage"]["select_freq"] == 0
        assert config["stage"]["total_timesteps"] == record["env_steps"] == 10 * record["n_envs"] * 10
        assert config["stage"]["env_config"] == record["env_config"]  # the run's, with its hand-over
        assert (folder / stage / "command.txt").is_file() and (folder / stage / "lateral.zip").is_file()
        done = json.loads((folder / stage / DONE).read_text())
        assert done["timesteps"] == record["env_steps"] and "evaluation" not in done
        assert not (folder / stage / "evaluation.json").exists()  # no final evaluation
        points = read_scalars(folder / stage / "tensorboard", "lateral/ep_rew_mean")
        assert len(points) >= 5 and points[-1, 0] == record["env_steps"]


def test_lane_change_runs_record_their_hand_over(experiment):
    out, _ = experiment
    shipped = (pretrained_folder() / "lane_keeping_left").is_dir()
    expected = "shipped networks" if shipped else "stand-in LaneKeepingController"
    for run in load_curves(out):
        if run.stage == "lane_change_left":
            assert run.info["handover"].startswith(expected)
            assert run.info["env_config"]["handover_policy"] is None
        else:
            assert run.info["handover"] is None and "handover_policy" not in run.info["env_config"]


def test_a_run_trains_with_the_networks_its_hand_over_records(tmp_path):
    """``run.json`` records a folder (or ``None``: the shipped networks); the run's env gets their networks."""
    recorded = {"handover_policy": None, "duration": 30}
    config = run_env_config({"stage": "lane_change_left", "env_config": recorded})
    networks = {path.parent for path in config["handover_policy"].files.values()}
    assert networks == {pretrained_folder() / "lane_keeping_left"} and config["duration"] == 30
    shutil.copytree(pretrained_folder() / "lane_keeping_left", tmp_path / "lane_keeping_left")
    config = run_env_config({"stage": "lane_change_left", "env_config": {"handover_policy": str(tmp_path)}})
    assert {path.parent for path in config["handover_policy"].files.values()} == {tmp_path / "lane_keeping_left"}
    assert recorded == {"handover_policy": None, "duration": 30}  # the record is left as it was
    assert run_env_config({"stage": "lane_keeping_left", "env_config": {"duration": 30}}) == {"duration": 30}


def test_load_curves_skips_unfinished_runs(experiment, tmp_path):
    out, _ = experiment
    copy = tmp_path / "copy"
    shutil.copytree(out, copy)
    (copy / "lane_keeping_left" / "n1_seed1" / DONE).unlink()
    assert len(load_curves(copy)) == 7
    assert len(load_curves(copy, include_unfinished=True)) == 8


def test_finished_runs_are_skipped_and_interrupted_ones_retrained(tmp_path, monkeypatch):
    calls = []
    train_run = curves.train_run
    monkeypatch.setattr(curves, "train_run", lambda settings, pipeline, folder, progress=False, command=None:
                        calls.append(folder) or train_run(settings, pipeline, folder, progress, command))
    tiny = {**TINY, "seeds": 2, "settings": (1,), "epochs": 1}
    first = run_curves(tmp_path, stages=("lane_keeping_right",), **tiny)
    assert len(calls) == 2 and all(record["trained"] for record in first)
    before = _event_files(tmp_path)
    done_before = {path: path.read_text() for path in tmp_path.rglob(DONE)}
    assert len(before) == 2

    lines = []
    second = run_curves(tmp_path, stages=("lane_keeping_right",), **{**tiny, "log": lines.append})
    assert len(calls) == 2, "a finished run was trained again"
    assert not any(record["trained"] for record in second)
    assert "0 to train" in lines[0]
    assert _event_files(tmp_path) == before
    assert {path: path.read_text() for path in tmp_path.rglob(DONE)} == done_before
    assert [record["train_seconds"] for record in second] == [record["train_seconds"] for record in first]

    # an interrupted run (no done.json) with the same settings resumes from its stage's last checkpoint (here the
    # final one, so nothing is trained again), the other one is left alone
    interrupted = tmp_path / "lane_keeping_right" / "n1_seed1"
    (interrupted / DONE).unlink()
    (interrupted / "lane_keeping_right" / DONE).unlink()
    third = run_curves(tmp_path, stages=("lane_keeping_right",), **tiny)
    assert calls[2:] == [interrupted]
    assert [record["trained"] for record in third] == [False, True]
    assert third[1]["resumed_from"] == "checkpoints/step_50" and third[1]["env_steps"] == 50
    assert _event_files(tmp_path) == before

    # an unfinished run made with other settings is deleted and trained again from scratch
    settings = json.loads((interrupted / "run.json").read_text())
    (interrupted / "run.json").write_text(json.dumps({**settings, "env_config": {"duration": 40}}))
    (interrupted / DONE).unlink()
    (interrupted / "lane_keeping_right" / DONE).unlink()
    fourth = run_curves(tmp_path, stages=("lane_keeping_right",), **tiny)
    assert calls[3:] == [interrupted]
    assert [record["trained"] for record in fourth] == [False, True] and fourth[1]["resumed_from"] is None
    assert json.loads((interrupted / "run.json").read_text()) == settings
    after = _event_files(tmp_path)
    assert {p: t for p, t in after.items() if interrupted not in p.parents} == {
        p: t for p, t in before.items() if interrupted not in p.parents}
    assert len([p for p in after if interrupted in p.parents]) == 1
    assert not set(p for p in after if interrupted in p.parents) & set(before)

    # a finished run made with another budget is not silently mixed in
    with pytest.raises(ValueError, match="other settings.*updates"):
        run_curves(tmp_path, stages=("lane_keeping_right",), **{**tiny, "epochs": 2})
    assert len(calls) == 4


def test_a_run_killed_mid_way_resumes_on_its_log_grid(tmp_path):
    """A checkpoint every 50 log points: the resumed run logs at the steps the killed one did, and its curve ends
    complete."""
    # 110 updates of 10 env steps, a log point every 2 updates (20 steps), checkpoints at steps 1000 and 1100
    tiny = {**TINY, "seeds": 1, "settings": (1,), "epochs": 1.1, "updates_per_epoch": 100}
    (first,) = run_curves(tmp_path, stages=("lane_keeping_left",), **tiny)
    folder = tmp_path / "lane_keeping_left" / "n1_seed0"
    stage = folder / "lane_keeping_left"
    assert sorted(path.name for path in (stage / "checkpoints").iterdir()) == ["step_1000", "step_1100"]
    (before,) = load_curves(tmp_path)
    # what kill -9 after step 1000 leaves: no done.json, the checkpoint of step 1000, the logs up to the kill
    for path in (folder / DONE, stage / DONE):
        path.unlink()
    shutil.rmtree(stage / "checkpoints" / "step_1100")
    events = set(_event_files(tmp_path))
    (resumed,) = run_curves(tmp_path, stages=("lane_keeping_left",), **tiny)
    assert resumed["trained"] and resumed["resumed_from"] == "checkpoints/step_1000"
    assert resumed["env_steps"] == first["env_steps"] == 1100 and resumed["updates"] == 110
    (new,) = set(_event_files(tmp_path)) - events
    accumulator = EventAccumulator(str(new), size_guidance={"scalars": 0})
    accumulator.Reload()
    steps = [event.step for event in accumulator.Scalars("lateral/ep_rew_mean")]
    assert steps and all(step > 1000 and step % 20 == 0 for step in steps) and steps[-1] == 1100
    (after,) = load_curves(tmp_path)
    for role, points in after.series.items():
        kept = before.series[role][before.series[role][:, 0] <= 1.0]  # epoch 1 = step 1000
        np.testing.assert_array_equal(points[points[:, 0] <= 1.0], kept)
        assert points[-1, 0] == pytest.approx(1.1)


def test_bad_stages_and_hand_over_folders(tmp_path):
    with pytest.raises(ValueError, match="master"):
        run_curves(tmp_path, stages=("master",), **TINY)
    with pytest.raises(FileNotFoundError, match="lane_keeping_right"):
        resolve_handover("lane_change_right", tmp_path)
    (tmp_path / "lane_keeping_right").mkdir()
    value, description = resolve_handover("lane_change_right", tmp_path)
    assert value == str(tmp_path.resolve()) and description.startswith("trained networks")
    assert resolve_handover("lane_keeping_left", tmp_path) == (None, None)
    assert not list(tmp_path.glob("master"))

def test_plot_of_real_runs_names_the_hand_over(experiment, tmp_path):
    out, _ = experiment
    figure = plot_curves(load_curves(out), tmp_path / "real.png")
    assert len(figure.axes) == 4
    texts = [" ".join(text.get_text() for text in ax.texts) for ax in figure.axes]
    assert all("hand-over" in text for text in texts[2:]) and not any("hand-over" in text for text in texts[:2])
    assert figure.axes[0].get_xlabel() == "epoch (5 updates)"


# ---------------------------------------------------------------------- command line
def test_cli_trains_what_is_missing_then_plots_and_prints_the_table(tmp_path, capsys):
    out = tmp_path / "curves"
    argv = ["curves", "--out", str(out), "--seeds", "2", "--epochs", "2", "--updates-per-epoch", "5",
            "--learners", "1", "--stages", "lane_keeping_left", "--no-progress", "--serial"]
    assert main(argv) == 0
    printed = capsys.readouterr().out.splitlines()
    figure, iqm_figure = out / "curves.png", out / "curves_iqm.png"
    assert str(figure) in printed and figure.is_file() and iqm_figure.is_file()
    for path in (figure, iqm_figure):  # each followed by its caption and its table
        table = printed[printed.index(str(path)) + 2:][:3]
        assert table[0].split()[:3] == ["network", "epoch", "1"]
        assert [line.split()[:2] for line in table[1:]] == [["lane_keeping_left", "lateral"],
                                                              ["lane_keeping_left", "longitudinal"]]
    assert "IQM" in printed[printed.index(str(iqm_figure)) + 1]
    assert sorted(json.loads(p.read_text())["seed"] for p in out.rglob("run.json")) == [0, 1]

    assert main(argv + ["--figure", str(tmp_path / "again.png")]) == 0
    assert "2 finished, 0 to train" in capsys.readouterr().out
    assert (tmp_path / "again.png").is_file()
    with pytest.raises(SystemExit):
        main(["curves", "--stages", "master"])


def test_a_run_records_its_gap_input_saturation_so_a_run_made_without_it_is_not_reused(tmp_path):
    """The default profile's left driving in lane bounds its gap input (D27): a finished run of it recorded before
    (no ``gap_input_saturation`` in ``run.json``) is another network and is refused, naming the key."""
    from hrl_highway.config import load_config

    pipeline = load_config("default")
    run = curves._settings(pipeline.stages["lane_keeping_left"], 1, 0, "default", 0.01, 1000, None, None, None)
    assert run["gap_input_saturation"] == 4.0
    right = curves._settings(pipeline.stages["lane_keeping_right"], 1, 0, "default", 0.01, 1000, None, None, None)
    assert right["gap_input_saturation"] is None
    folder = curves.run_folder(tmp_path, "lane_keeping_left", 1, 0)
    folder.mkdir(parents=True)
    (folder / curves.RUN_FILE).write_text(json.dumps({k: v for k, v in run.items() if k != "gap_input_saturation"}))
    (folder / DONE).write_text("{}")
    with pytest.raises(ValueError, match=r"made with other settings \(gap_input_saturation differ\)"):
        run_curves(tmp_path, stages=("lane_keeping_left",), seeds=[0], settings=(1,), epochs=0.01, updates_per_epoch=1000)
