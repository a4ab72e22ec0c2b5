"""Training curves' figures and tables: the grid, the aggregation, the 95 % interval and the IQM, the plots and
the tables, on known data."""

from __future__ import annotations

import math
import re
from pathlib import Path

import matplotlib.image
import numpy as np
import pytest

from hrl_highway.curve_figures import (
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
)


# ---------------------------------------------------------------------- grid
def test_on_grid_interpolates_and_never_extrapolates():
    points = np.array([[1.0, 10.0], [3.0, 30.0]])
    np.testing.assert_allclose(on_grid(points, np.arange(5.0)), [np.nan, 10.0, 20.0, 30.0, np.nan])
    assert np.isnan(on_grid(np.zeros((0, 2)), np.arange(3.0))).all()


# ---------------------------------------------------------------------- reading the runs
#: An experiment folder as ``hrl-highway curves`` wrote it before its runs trained through the pipeline (one run,
#: ``lane_change_left`` with 2 envs, 5 updates of 10 steps): ``run.json``, ``tensorboard_1/``, ``done.json``
BEFORE_PIPELINE = Path(__file__).parent / "data" / "curves_before_pipeline"


def test_load_curves_reads_a_run_of_the_layout_before_the_pipeline():
    (run,) = load_curves(BEFORE_PIPELINE)
    assert (run.stage, run.n_envs, run.seed) == ("lane_change_left", 2, 0)
    assert run.info["handover"].startswith("shipped networks") and run.info["epochs"] == 1
    assert run.info["env_steps"] == 100 and run.info["build_seconds"] == 2.53  # done.json's timings
    for role in ("lateral", "longitudinal"):
        # logged after updates 3, 4 and 5 (the first episodes end at step 30), 5 updates an epoch
        np.testing.assert_allclose(run.series[role], [[0.6, -15.0], [0.8, -15.0], [1.0, -15.0]])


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
