"""Statistics of the reproduction: means with 95 % t-intervals (no scipy)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

#: Two-sided 95 % critical values t(0.975, df) of Student's t-distribution, df = 1..30
T_975: tuple[float, ...] = (
    12.706205, 4.302653, 3.182446, 2.776445, 2.570582, 2.446912, 2.364624, 2.306004, 2.262157, 2.228139,
    2.200985, 2.178813, 2.160369, 2.144787, 2.131450, 2.119905, 2.109816, 2.100922, 2.093024, 2.085963,
    2.079614, 2.073873, 2.068658, 2.063899, 2.059539, 2.055529, 2.051831, 2.048407, 2.045230, 2.042272,
)
Z_975 = 1.959964


def t_critical(df: int) -> float:
    """The 97.5 % quantile of Student's t-distribution (the factor of a two-sided 95 % interval).

    :param df: degrees of freedom (at least 1): the number of seeds minus one
    :return: ``t(0.975, df)``: from a table up to 30, beyond it from the Cornish-Fisher expansion around the
        normal quantile (error below 1e-6)
    """
    if df < 1:
        raise ValueError(f"degrees of freedom must be at least 1, got {df}")
    if df <= len(T_975):
        return T_975[df - 1]
    z = Z_975
    return (z + (z**3 + z) / (4 * df) + (5 * z**5 + 16 * z**3 + 3 * z) / (96 * df**2)
            + (3 * z**7 + 19 * z**5 + 17 * z**3 - 15 * z) / (384 * df**3))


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
    factor = np.array([t_critical(int(n) - 1) if n >= 2 else np.nan for n in np.ravel(count)]).reshape(count.shape)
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
