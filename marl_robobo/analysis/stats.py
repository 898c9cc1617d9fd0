"""Summaries over seeds: the interquartile mean with a stratified bootstrap confidence interval.

The reporting practice of rliable (Agarwal et al., 2021, "Deep RL at the edge of the
statistical precipice"): with few seeds, the interquartile mean (the mean of the middle half,
:func:`scipy.stats.trim_mean` at 25 %) is less thrown by one odd seed than the mean and less
coarse than the median, and a percentile bootstrap over seeds says how far it can be trusted.
With ``strata`` (say, the map of each score), the bootstrap resamples within each stratum, so
that every resample keeps the design: as many scores of each map as were measured.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd
from scipy.stats import trim_mean

RESAMPLES = 2000
LEVEL = 0.95


def iqm(values) -> float:
    """The interquartile mean: the mean of the middle 50 % of the values."""
    values = np.asarray(values, dtype=float)
    if values.size == 0:
        return float("nan")
    return float(trim_mean(values, 0.25, axis=None))


@dataclass(frozen=True)
class Estimate:
    """A statistic of ``n`` scores and its bootstrap interval (``low`` = ``high`` = value when
    ``n`` is 1: one score has no spread to resample)."""

    value: float
    low: float
    high: float
    n: int
    statistic: str = "IQM"

    def __str__(self) -> str:
        return self.format()

    def format(self, digits: int = 2, unit: str = "") -> str:
        unit = f" {unit}" if unit else ""
        if self.n < 2:
            return f"{self.value:.{digits}f}{unit} (1 seed, no interval)"
        return f"{self.value:.{digits}f}{unit} [{self.low:.{digits}f}, {self.high:.{digits}f}]"

    @property
    def excludes_zero(self) -> bool:
        return self.n > 1 and (self.low > 0 or self.high < 0)


def bootstrap(values, strata=None, statistic=iqm, resamples: int = RESAMPLES, level: float = LEVEL, seed: int = 0,
              name: str = "IQM") -> Estimate:  # fmt: skip
    """``statistic`` of ``values`` with its percentile bootstrap interval at ``level``.

    ``strata`` (one label per value) makes the bootstrap stratified: each resample draws, with
    replacement, as many values from each stratum as it has. The resamples come from a
    generator seeded with ``seed``: the same scores give the same interval.
    """
    values = np.asarray(values, dtype=float)
    if values.ndim != 1:
        raise ValueError(f"expected a flat sequence of scores, got an array of shape {values.shape}")
    if values.size == 0:
        raise ValueError("expected at least one score, got none")
    if np.isnan(values).any():
        raise ValueError("expected scores without NaN: say what a missing score counts as before summarising")
    point = float(statistic(values))
    if values.size == 1:
        return Estimate(point, point, point, 1, name)
    labels = np.zeros(values.size, dtype=int) if strata is None else np.unique(np.asarray(strata), return_inverse=True)[1]
    if labels.shape != values.shape:
        raise ValueError(f"expected one stratum label per score ({values.size}), got {labels.size}")
    rng = np.random.default_rng(seed)
    groups = [np.flatnonzero(labels == k) for k in range(labels.max() + 1)]
    picks = np.concatenate([group[rng.integers(0, group.size, size=(resamples, group.size))] for group in groups], axis=1)
    resampled = values[picks]
    if statistic is iqm:
        stats = trim_mean(resampled, 0.25, axis=1)
    elif statistic in (np.mean, np.median):
        stats = statistic(resampled, axis=1)
    else:
        stats = np.array([statistic(row) for row in resampled])
    tail = (1.0 - level) / 2.0
    low, high = np.quantile(stats, [tail, 1.0 - tail])
    return Estimate(point, float(low), float(high), int(values.size), name)


def bootstrap_difference(a, b, statistic=iqm, resamples: int = RESAMPLES, level: float = LEVEL, seed: int = 0) -> Estimate:
    """``statistic(a) - statistic(b)`` of two independent groups (two schedules' runs, say),
    with a percentile bootstrap interval from resampling each group on its own."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if a.size == 0 or b.size == 0:
        raise ValueError("expected scores in both groups")
    point = float(statistic(a) - statistic(b))
    if a.size == 1 and b.size == 1:
        return Estimate(point, point, point, 1, f"{statistic.__name__} difference")
    rng = np.random.default_rng(seed)
    draws = [values[rng.integers(0, values.size, size=(resamples, values.size))] for values in (a, b)]
    stats = (trim_mean(draws[0], 0.25, axis=1) - trim_mean(draws[1], 0.25, axis=1)) if statistic is iqm else (
        np.array([statistic(x) - statistic(y) for x, y in zip(*draws)]))  # fmt: skip
    tail = (1.0 - level) / 2.0
    low, high = np.quantile(stats, [tail, 1.0 - tail])
    return Estimate(point, float(low), float(high), int(min(a.size, b.size)), f"{statistic.__name__} difference")


def estimates(table, metric: str, by: list[str], unit: str = "run", strata: str | None = None, digits: int = 2) -> pd.Series:
    """``metric`` summarised per group of ``by``: each ``unit`` (a run, a seed) averaged first,
    then the IQM over units with its interval, as text; ``strata`` names a column the
    bootstrap resamples within (say, the map when a group pools maps)."""
    keys = [*by, unit] + ([strata] if strata else [])
    means = table.groupby(keys)[metric].mean().reset_index()
    rows = {}
    for key, group in means.groupby(by):
        rows[key] = bootstrap(group[metric].to_numpy(), group[strata].to_numpy() if strata else None).format(digits)
    index = pd.MultiIndex.from_tuples(rows, names=by) if len(by) > 1 else pd.Index([k[0] if isinstance(k, tuple) else k for k in rows], name=by[0])
    return pd.Series(list(rows.values()), index=index, name=metric)


def seeds_phrase(n: int) -> str:
    """``"1 seed"``, ``"3 seeds"``."""
    return f"{n} seed" if n == 1 else f"{n} seeds"
