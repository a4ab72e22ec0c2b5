"""Statistics of the reproduction, from libraries: Student-t intervals (scipy) and the interquartile mean with
stratified bootstrap confidence intervals across seeds (rliable).

- :func:`t_critical`, :func:`mean_and_interval` and :func:`mean_ci95`: the mean and its two-sided t-interval,
  ``mean +- t(0.975, n - 1) s / sqrt(n)``, with the quantile from :data:`scipy.stats.t`. The evaluation's
  tables and the training curves use them.
- :func:`iqm_and_interval`: the interquartile mean (the 25 % trimmed mean, ``rliable.metrics.aggregate_iqm``)
  over runs (seeds) and tasks, with the percentile confidence interval of rliable's stratified bootstrap
  (``rliable.library.get_interval_estimates``: runs are resampled with replacement within each task), as
  Agarwal et al., *Deep Reinforcement Learning at the Edge of the Statistical Precipice* (NeurIPS 2021)
  recommend for few seeds. The training curves show it beside the t-interval. rliable is the optional extra
  ``stats`` (``pip install "hrl-highway[stats]"``): it pins ``arch<8``, whose releases before 8 do not import
  under pandas 3, so the extra holds pandas below 3, which the core install should not be made to.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence

import numpy as np
from scipy import stats as scipy_stats

from hrl_highway.extras import require

#: Confidence of every interval of the reproduction
CONFIDENCE = 0.95
#: Bootstrap replications of :func:`iqm_and_interval` (rliable's own default, 50,000, is for single numbers;
#: its curve examples use 2,000, which puts the interval's ends within about 1 % of the data's spread)
BOOTSTRAP_REPS = 2000


def t_critical(df: int, confidence: float = CONFIDENCE) -> float:
    """The factor of a two-sided t-interval: the ``(1 + confidence) / 2`` quantile of Student's t-distribution.

    :param df: degrees of freedom (at least 1): the number of seeds minus one
    :param confidence: the interval's coverage, in (0, 1)
    :return: ``t((1 + confidence) / 2, df)`` (``scipy.stats.t.ppf``), e.g. 12.706205 for ``df = 1``
    :raises ValueError: for ``df < 1`` or a confidence outside (0, 1)
    """
    if df < 1:
        raise ValueError(f"degrees of freedom must be at least 1, got {df}")
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must be in (0, 1), got {confidence!r}")
    return float(scipy_stats.t.ppf(0.5 + confidence / 2.0, df))


def mean_and_interval(values: np.ndarray, axis: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mean and 95 % t-interval half-width along an axis, ignoring NaNs (runs without a value there).

    :param values: e.g. shape ``(seeds, points)``
    :param axis: the axis of the seeds
    :return: mean (NaN where no value), half-width ``t(0.975, n - 1) * s / sqrt(n)`` (NaN where fewer than two
        values) and the number ``n`` of values, each with ``axis`` removed
    """
    values = np.asarray(values, dtype=float)
    present = ~np.isnan(values)
    count = present.sum(axis=axis)
    total = np.where(present, values, 0.0).sum(axis=axis)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = np.where(count > 0, total / np.maximum(count, 1), np.nan)
        deviations = np.where(present, values - np.expand_dims(mean, axis), 0.0)
        std = np.sqrt((deviations**2).sum(axis=axis) / np.maximum(count - 1, 1))
    factor = scipy_stats.t.ppf(0.5 + CONFIDENCE / 2.0, np.maximum(count - 1, 1))
    half_width = np.where(count >= 2, factor * std / np.sqrt(np.maximum(count, 1)), np.nan)
    return mean, half_width, count


def mean_ci95(values: Sequence[float]) -> tuple[float, float]:
    """Mean and 95 % t-interval half-width of a sample (NaN for no values, 0 for one).

    :param values: the sample
    :return: ``(mean, t(0.975, n - 1) * s / sqrt(n))``
    """
    values = np.asarray(values, dtype=float)
    if values.size == 0:
        return float("nan"), float("nan")
    if values.size == 1:
        return float(values[0]), 0.0
    return float(values.mean()), float(t_critical(values.size - 1) * values.std(ddof=1) / np.sqrt(values.size))


def iqm_and_interval(scores: np.ndarray, confidence: float = CONFIDENCE, reps: int = BOOTSTRAP_REPS,
                     seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Interquartile mean over runs and tasks, with its stratified bootstrap confidence interval (rliable).

    At every point (the last axis, e.g. the epochs of a training curve) the IQM of the ``runs x tasks`` scores
    is ``rliable.metrics.aggregate_iqm`` (``scipy.stats.trim_mean`` cutting 25 % at each end: the mean for up
    to three values, the mean of the middle two of four); the interval is rliable's percentile interval of
    ``reps`` stratified bootstrap resamples, which draw the runs of each task with replacement from that task's
    runs only (tasks on different scales do not widen it).

    :param scores: shape ``(runs, tasks)`` or ``(runs, tasks, points)``: e.g. seeds x networks x epochs
    :param confidence: the interval's coverage, in (0, 1)
    :param reps: bootstrap replications (at least 100)
    :param seed: seed of the resampling (the same scores and seed give the same interval)
    :return: IQM, lower and upper end, each of shape ``(points,)`` (``(1,)`` for 2-D scores); a point where
        a score is NaN gets NaN throughout, and the interval is NaN with fewer than two runs
    :raises ValueError: for scores of another shape, a confidence outside (0, 1) or fewer than 100 reps
    :raises hrl_highway.extras.MissingExtraError: without rliable (the ``stats`` extra)
    """
    scores = np.asarray(scores, dtype=float)
    if scores.ndim == 2:
        scores = scores[:, :, None]
    if scores.ndim != 3 or 0 in scores.shape:
        raise ValueError(f"scores must have shape (runs, tasks) or (runs, tasks, points), none empty; got {scores.shape}")
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must be in (0, 1), got {confidence!r}")
    if reps < 100:
        raise ValueError(f"reps must be at least 100 bootstrap replications, got {reps}")
    # rliable (arch, statsmodels, pandas < 3) is imported here, not at the top: it is the optional extra "stats"
    library = require("rliable.library", "stats", "the interquartile mean's stratified bootstrap")
    metrics = require("rliable.metrics", "stats", "the interquartile mean")
    points = scores.shape[2]
    iqm, low, high = (np.full(points, np.nan) for _ in range(3))
    valid = ~np.isnan(scores).any(axis=(0, 1))
    if not valid.any():
        return iqm, low, high
    data = scores[:, :, valid]

    iqm[valid] = [metrics.aggregate_iqm(data[:, :, k]) for k in range(data.shape[2])]

    def aggregate(sample: np.ndarray) -> np.ndarray:
        """``aggregate_iqm`` at every point at once: the 25 % trimmed mean of the flattened runs x tasks."""
        return scipy_stats.trim_mean(sample.reshape(-1, sample.shape[2]), proportiontocut=0.25, axis=0)

    if scores.shape[0] < 2:
        return iqm, low, high
    # rliable's StratifiedBootstrap draws its resamples from numpy's global generator (np.random.choice), not
    # from the random_state it is given: the global generator is seeded here and put back as it was
    global_state = np.random.get_state()
    try:
        np.random.seed(seed)
        with warnings.catch_warnings():
            # arch deprecates the RandomState argument that rliable passes on (and does not draw from)
            warnings.filterwarnings("ignore", message="random_state is deprecated", category=FutureWarning)
            _, intervals = library.get_interval_estimates(
                {"scores": data}, aggregate, reps=reps, confidence_interval_size=confidence,
                random_state=np.random.RandomState(seed))
    finally:
        np.random.set_state(global_state)
    low[valid], high[valid] = intervals["scores"]
    return iqm, low, high
