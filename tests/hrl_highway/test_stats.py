"""Statistics: t-intervals against tabulated quantiles, the IQM and its stratified bootstrap on known data."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

from hrl_highway.stats import iqm_and_interval, mean_and_interval, mean_ci95, t_critical


def test_t_critical_matches_the_tables_of_students_t():
    assert t_critical(1) == pytest.approx(12.706205, abs=1e-6)
    assert t_critical(2) == pytest.approx(4.302653, abs=1e-6)
    assert t_critical(30) == pytest.approx(2.042272, abs=1e-6)
    assert t_critical(60) == pytest.approx(2.000298, abs=1e-6)
    assert t_critical(1000) == pytest.approx(1.962339, abs=1e-6)
    assert t_critical(9, confidence=0.99) == pytest.approx(3.249836, abs=1e-6)
    with pytest.raises(ValueError, match="at least 1"):
        t_critical(0)
    with pytest.raises(ValueError, match=r"confidence must be in \(0, 1\)"):
        t_critical(3, confidence=1.0)


def test_mean_and_interval_against_hand_computed_values():
    values = np.array([
        [1.0, 2.0, 5.0, np.nan],
        [2.0, 4.0, np.nan, np.nan],
        [3.0, np.nan, np.nan, np.nan],
    ])
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no "mean of empty slice" for the all-NaN column
        mean, half, count = mean_and_interval(values, axis=0)
    # column 0: mean 2, s = 1, n = 3: 4.302653 / sqrt(3); column 1: mean 3, s = sqrt(2), n = 2: 12.706205
    np.testing.assert_allclose(mean[:3], [2.0, 3.0, 5.0])
    np.testing.assert_allclose(half[:2], [4.302653 / math.sqrt(3), 12.706205], rtol=1e-6)
    assert math.isnan(half[2]) and math.isnan(half[3]) and math.isnan(mean[3])
    np.testing.assert_array_equal(count, [3, 2, 1, 0])
    # along the other axis: row 0 has 3 values 1, 2, 5 (mean 8/3, s = sqrt(13/3))
    mean, half, count = mean_and_interval(values, axis=1)
    assert mean[0] == pytest.approx(8 / 3) and half[0] == pytest.approx(4.302653 * math.sqrt(13 / 3) / math.sqrt(3))
    np.testing.assert_array_equal(count, [3, 2, 1])


def test_mean_ci95_of_a_sample():
    assert mean_ci95([1.0, 2.0, 3.0]) == pytest.approx((2.0, 4.302653 / math.sqrt(3)), rel=1e-6)
    assert mean_ci95([5.0]) == (5.0, 0.0)
    assert all(math.isnan(x) for x in mean_ci95([]))


def test_iqm_is_the_mean_of_the_middle_half():
    # 8 runs of one task: a quarter (2) cut at each end, the mean of 3, 4, 5, 6; outliers do not move it
    iqm, low, high = iqm_and_interval(np.array([1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 1000.0])[:, None], reps=500)
    assert iqm[0] == pytest.approx(4.5)
    assert low[0] < 4.5 < high[0]
    # 4 runs x 2 tasks, points on the last axis: the IQM of the 8 scores at each point
    scores = np.stack([np.array([[0.0, 10.0], [1.0, 11.0], [2.0, 12.0], [3.0, 13.0]]) * k for k in (1.0, 2.0)], axis=-1)
    iqm, _, _ = iqm_and_interval(scores, reps=500)
    np.testing.assert_allclose(iqm, [6.5, 13.0])  # middle four of 0 1 2 3 10 11 12 13: 2 3 10 11


def test_the_percentile_interval_of_three_seeds():
    # resampling 0.9, 1.0, 1.1 draws one value three times with a chance of 1/27 > 2.5 % (each end), so the
    # 95 % percentile interval of 2000 resamples reaches both ends; the IQM of three values is their mean
    iqm, low, high = iqm_and_interval(np.array([[0.9], [1.0], [1.1]]))
    assert iqm[0] == pytest.approx(1.0) and low[0] == pytest.approx(0.9) and high[0] == pytest.approx(1.1)


def test_the_bootstrap_is_stratified_by_task():
    # each task's runs agree; tasks differ. Resampling runs within each task always draws 4 zeros and 4 tens,
    # so the interval is the point itself (an unstratified bootstrap would spread from 0 to 10)
    scores = np.array([[0.0, 10.0]] * 4)
    iqm, low, high = iqm_and_interval(scores)
    assert (iqm[0], low[0], high[0]) == (5.0, 5.0, 5.0)


def test_the_interval_is_reproducible_and_leaves_numpys_generator_alone():
    scores = np.random.default_rng(0).normal(size=(5, 3, 4))
    np.random.seed(123)
    expected_next = np.random.random()
    np.random.seed(123)
    first = iqm_and_interval(scores, reps=500, seed=7)
    assert np.random.random() == expected_next
    second = iqm_and_interval(scores, reps=500, seed=7)
    other = iqm_and_interval(scores, reps=500, seed=8)
    for a, b in zip(first, second, strict=True):
        np.testing.assert_array_equal(a, b)
    assert not np.array_equal(first[1], other[1])
    assert np.all(first[1] <= first[0]) and np.all(first[0] <= first[2])


def test_iqm_nan_points_single_runs_and_bad_input():
    scores = np.array([[[1.0, np.nan, 3.0]], [[2.0, 5.0, 4.0]]])  # 2 runs, 1 task, 3 points
    iqm, low, high = iqm_and_interval(scores, reps=500)
    np.testing.assert_allclose(iqm[[0, 2]], [1.5, 3.5])
    assert math.isnan(iqm[1]) and math.isnan(low[1]) and math.isnan(high[1])
    iqm, low, high = iqm_and_interval(np.array([[4.0, 6.0]]))  # one run: no interval
    assert iqm[0] == 5.0 and math.isnan(low[0]) and math.isnan(high[0])
    with pytest.raises(ValueError, match=r"shape \(runs, tasks\)"):
        iqm_and_interval(np.zeros(3))
    with pytest.raises(ValueError, match="at least 100"):
        iqm_and_interval(np.zeros((2, 1)), reps=10)
    with pytest.raises(ValueError, match="confidence"):
        iqm_and_interval(np.zeros((2, 1)), confidence=95)


def test_missing_rliable_names_the_extra(monkeypatch):
    import sys

    from hrl_highway.extras import MissingExtraError

    monkeypatch.setitem(sys.modules, "rliable.library", None)  # what an install without the extra gives
    with pytest.raises(MissingExtraError, match=r'pip install "hrl-highway\[stats\]"') as error:
        iqm_and_interval(np.zeros((2, 1)))
    assert isinstance(error.value, ImportError) and isinstance(error.value, RuntimeError)
