"""Training curves: tiny real runs read back from TensorBoard, the 95 % interval, the plot, resumption, the CLI."""

from __future__ import annotations

import json
import math
import re
import shutil

import matplotlib.image
import numpy as np
import pytest

from hrl_highway import curves
from hrl_highway.agents.policy_store import pretrained_folder
from hrl_highway.cli import main
from hrl_highway.curves import (
    DONE_FILE,
    RunCurves,
    aggregate,
    final_iqm_table,
    final_table,
    iqm_curves,
    iqm_figure_path,
    load_curves,
    on_grid,
    plot_curves,
    plot_iqm_curves,
    resolve_handover,
    run_curves,
)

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


# ---------------------------------------------------------------------- grid
def test_on_grid_interpolates_and_never_extrapolates():
    points = np.array([[1.0, 10.0], [3.0, 30.0]])
    np.testing.assert_allclose(on_grid(points, np.arange(5.0)), [np.nan, 10.0, 20.0, 30.0, np.nan])
    assert np.isnan(on_grid(np.zeros((0, 2)), np.arange(3.0))).all()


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
        assert (folder / DONE_FILE).is_file()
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


def test_load_curves_skips_unfinished_runs(experiment, tmp_path):
    out, _ = experiment
    copy = tmp_path / "copy"
    shutil.copytree(out, copy)
    (copy / "lane_keeping_left" / "n1_seed1" / DONE_FILE).unlink()
    assert len(load_curves(copy)) == 7
    assert len(load_curves(copy, include_unfinished=True)) == 8


def test_finished_runs_are_skipped_and_interrupted_ones_retrained(tmp_path, monkeypatch):
    calls = []
    train_run = curves.train_run
    monkeypatch.setattr(curves, "train_run", lambda settings, folder, progress=False: calls.append(folder) or
                        train_run(settings, folder, progress))
    tiny = {**TINY, "seeds": 2, "settings": (1,), "epochs": 1}
    first = run_curves(tmp_path, stages=("lane_keeping_right",), **tiny)
    assert len(calls) == 2 and all(record["trained"] for record in first)
    before = _event_files(tmp_path)
    done_before = {path: path.read_text() for path in tmp_path.rglob(DONE_FILE)}
    assert len(before) == 2

    lines = []
    second = run_curves(tmp_path, stages=("lane_keeping_right",), **{**tiny, "log": lines.append})
    assert len(calls) == 2, "a finished run was trained again"
    assert not any(record["trained"] for record in second)
    assert "0 to train" in lines[0]
    assert _event_files(tmp_path) == before
    assert {path: path.read_text() for path in tmp_path.rglob(DONE_FILE)} == done_before
    assert [record["train_seconds"] for record in second] == [record["train_seconds"] for record in first]

    # an interrupted run (no done.json) is trained again from scratch, the other one is left alone
    interrupted = tmp_path / "lane_keeping_right" / "n1_seed1"
    (interrupted / DONE_FILE).unlink()
    third = run_curves(tmp_path, stages=("lane_keeping_right",), **tiny)
    assert calls[2:] == [interrupted]
    assert [record["trained"] for record in third] == [False, True]
    after = _event_files(tmp_path)
    assert {p: t for p, t in after.items() if interrupted not in p.parents} == {
        p: t for p, t in before.items() if interrupted not in p.parents}
    assert len([p for p in after if interrupted in p.parents]) == 1
    assert not set(p for p in after if interrupted in p.parents) & set(before)

    # a finished run made with another budget is not silently mixed in
    with pytest.raises(ValueError, match="other settings.*updates"):
        run_curves(tmp_path, stages=("lane_keeping_right",), **{**tiny, "epochs": 2})
    assert len(calls) == 3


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


# ---------------------------------------------------------------------- aggregation and plot on known data
def _synthetic() -> list[RunCurves]:
    """Two stages; 32 learners: constant 9, 10, 11 over the seeds; 1 learner: the epoch itself, every seed."""
    epochs = np.linspace(0.0, 4.0, 9)
    runs = []
    for stage in ("lane_keeping_left", "lane_change_right"):
        for seed in range(3):
            flat = np.column_stack([epochs, np.full_like(epochs, 9.0 + seed)])
            runs.append(RunCurves(stage, 32, seed, {"lateral": flat, "longitudinal": flat.copy()},
                                  {"updates_per_epoch": 1000}))
            rising = np.column_stack([epochs, epochs])
            runs.append(RunCurves(stage, 1, seed, {"lateral": rising, "longitudinal": rising.copy()},
                                  {"updates_per_epoch": 1000}))
    return runs


def test_aggregate_normalises_to_the_best_and_worst_mean_of_each_network():
    networks = aggregate(_synthetic(), points=41)
    assert [(n.stage, n.role) for n in networks] == [
        ("lane_keeping_left", "lateral"), ("lane_keeping_left", "longitudinal"),
        ("lane_change_right", "lateral"), ("lane_change_right", "longitudinal")]
    network = networks[0]
    assert (network.low, network.high) == (0.0, 10.0) and network.seeds == {32: 3, 1: 3}
    mean32, half32 = network.normalised(32)
    np.testing.assert_allclose(mean32, 1.0)
    np.testing.assert_allclose(half32, 4.302653 / math.sqrt(3) / 10, rtol=1e-6)
    mean1, half1 = network.normalised(1)
    np.testing.assert_allclose(mean1, network.grid / 10)
    np.testing.assert_allclose(half1, 0.0, atol=1e-12)
    assert network.final(32) == pytest.approx((1.0, 0.2484138, 10.0), rel=1e-6)
    assert network.final(1) == pytest.approx((0.4, 0.0, 4.0), abs=1e-9)


def test_plot_curves_writes_one_subplot_per_network(tmp_path):
    path = tmp_path / "figures" / "curves.png"
    figure = plot_curves(_synthetic(), path, dpi=50)
    assert len(figure.axes) == 4
    image = matplotlib.image.imread(path)
    assert image.shape[:2] == (round(2 * 2.8 * 50), 10 * 50)
    assert [p.name for p in path.parent.iterdir()] == ["curves.png"]  # no temporary file left
    for ax in figure.axes:
        lines = ax.get_lines()
        assert [line.get_label() for line in lines] == ["32 learners (3 seeds)", "1 learner (3 seeds)"]
        np.testing.assert_allclose(lines[0].get_ydata(), 1.0)
        np.testing.assert_allclose(lines[1].get_ydata(), np.asarray(lines[1].get_xdata()) / 10)
        assert ax.get_xlabel() == "epoch (1000 updates)"
    assert "stand-in" not in " ".join(text.get_text() for ax in figure.axes for text in ax.texts)


def test_final_table_lists_every_network_and_setting():
    table = final_table(_synthetic()).splitlines()
    assert table[0].split() == ["network", "epoch", "32", "learners", "1", "learner"]
    assert len(table) == 5
    assert "lane_change_right longitudinal (AP-Net)" in table[4]
    assert "1.00 ± 0.25 [10.0]" in table[1] and "0.40 ± 0.00 [4.0]" in table[1]


def test_iqm_curves_on_known_data():
    iqms = iqm_curves(_synthetic(), points=9, reps=200)
    assert [curve.label for curve in iqms] == [
        "lane_keeping_left lateral (SP-Net)", "lane_keeping_left longitudinal (AP-Net)",
        "lane_change_right lateral (SP-Net)", "lane_change_right longitudinal (AP-Net)",
        "all SP-Nets (lateral)", "all AP-Nets (longitudinal)"]
    network = iqms[0]
    np.testing.assert_allclose(network.grid, np.linspace(0.0, 4.0, 9))
    # 32 learners: normalised 0.9, 1.0 and 1.1, whose IQM (of 3: the mean) is 1; resamples of them lie within
    np.testing.assert_allclose(network.iqm[32], 1.0)
    assert np.all((network.low[32] >= 0.9 - 1e-9) & (network.low[32] < 1.0))
    assert np.all((network.high[32] <= 1.1 + 1e-9) & (network.high[32] > 1.0))
    # 1 learner: every seed the same, so no spread
    np.testing.assert_allclose(network.iqm[1], network.grid / 10)
    np.testing.assert_allclose(network.low[1], network.grid / 10)
    np.testing.assert_allclose(network.high[1], network.grid / 10)
    assert network.seeds == {32: 3, 1: 3} and network.networks == 1
    both = iqms[4]
    assert both.networks == 2 and both.seeds == {32: 3, 1: 3}
    # the IQM of 0.9, 0.9, 1, 1, 1.1, 1.1 (a quarter cut at each end) is 1; resampled within each network, the
    # six values fall on one side less often than three, so the interval is narrower than one network's
    np.testing.assert_allclose(both.iqm[32], 1.0)
    assert np.all((both.low[32] >= 0.9 - 1e-9) & (both.low[32] < 1.0) & (both.high[32] > 1.0))
    assert np.all(both.high[32] <= 1.1 + 1e-9)
    assert np.mean(both.high[32] - both.low[32]) < np.mean(network.high[32] - network.low[32])
    np.testing.assert_allclose(both.iqm[1], both.grid / 10)


def test_plot_iqm_curves_adds_a_row_for_all_networks_of_each_role(tmp_path):
    path = tmp_path / "curves_iqm.png"
    assert iqm_figure_path(tmp_path / "curves.png") == path
    figure = plot_iqm_curves(_synthetic(), path, dpi=50, reps=100)
    assert len(figure.axes) == 6
    assert matplotlib.image.imread(path).shape[:2] == (round(3 * 2.8 * 50), 10 * 50)
    assert [ax.get_title() for ax in figure.axes[4:]] == ["all SP-Nets (lateral), 2 networks",
                                                           "all AP-Nets (longitudinal), 2 networks"]
    for ax in figure.axes:
        lines = ax.get_lines()
        assert [line.get_label() for line in lines] == ["32 learners (3 seeds)", "1 learner (3 seeds)"]
        np.testing.assert_allclose(lines[0].get_ydata(), 1.0)


def test_final_iqm_table_lists_the_last_epoch_with_its_interval():
    table = final_iqm_table(_synthetic(), reps=100).splitlines()
    assert len(table) == 7 and table[5].startswith("all SP-Nets (lateral)")
    assert re.search(r"  1\.00 \[0\.9\d, 1\.[01]\d\]  0\.40 \[0\.40, 0\.40\]$", table[1])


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
