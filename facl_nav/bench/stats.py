"""Statistics for few-seed RL comparisons: IQM, stratified bootstrap, probability of improvement.

These follow the recommendations of Agarwal et al., "Deep Reinforcement Learning at the
Edge of the Statistical Precipice" (NeurIPS 2021), implemented with numpy and scipy only.

Conventions
-----------
* A *stratum* is one task (env id). Scores are given as a sequence of 1-D arrays, one per
  stratum, each holding one score per run (seed). Strata may have different sizes.
* The **IQM** (interquartile mean) is the mean of the middle 50 % of the pooled scores,
  computed as ``scipy.stats.trim_mean(x, 0.25)``: ``floor(0.25 * n)`` values are cut from
  each end. With fewer than 4 values nothing is cut and the IQM is the plain mean.
* A **stratified bootstrap** resamples runs with replacement *within* each stratum, keeps
  the strata sizes, and recomputes the statistic on the pooled resample. The interval is the
  percentile interval of the bootstrap distribution.
* NaN scores (for example the mean time to goal of a run that never reached the goal) are
  dropped before anything is computed; a stratum left empty is ignored.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass

import numpy as np
from scipy import stats as _sps

#: Default number of bootstrap resamples.
DEFAULT_REPS = 2000
#: Default confidence level of the intervals.
DEFAULT_CONFIDENCE = 0.95


@dataclass(frozen=True)
class Interval:
    """A point estimate with a confidence interval; ``n`` is the number of runs used."""

    point: float
    low: float
    high: float
    n: int

    def to_dict(self) -> dict:
        """The interval as a JSON-friendly dict (NaN becomes ``None``)."""
        out = asdict(self)
        for key, value in out.items():
            if isinstance(value, float) and not np.isfinite(value):
                out[key] = None
        return out


NAN_INTERVAL = Interval(float("nan"), float("nan"), float("nan"), 0)


def iqm(x: np.ndarray | Sequence[float], axis: int | None = None) -> float | np.ndarray:
    """Interquartile mean: the 25 %-trimmed mean of ``x`` along ``axis`` (all values if None)."""
    return _sps.trim_mean(np.asarray(x, dtype=float), proportiontocut=0.25, axis=axis)


def _clean_strata(scores: Sequence[np.ndarray | Sequence[float]]) -> list[np.ndarray]:
    """Each stratum as a float array with NaNs removed; empty strata are dropped."""
    out = []
    for s in scores:
        a = np.asarray(s, dtype=float).ravel()
        a = a[np.isfinite(a)]
        if a.size:
            out.append(a)
    return out


def stratified_bootstrap_ci(
    scores: Sequence[np.ndarray | Sequence[float]],
    statistic: Callable[..., np.ndarray] = iqm,
    reps: int = DEFAULT_REPS,
    confidence: float = DEFAULT_CONFIDENCE,
    seed: int = 0,
) -> Interval:
    """Point estimate and stratified-bootstrap percentile interval of ``statistic``.

    Args:
        scores: one array of per-run scores per stratum (task).
        statistic: a function ``f(x, axis=1)`` reducing a ``(reps, n)`` array row-wise;
            it is also called as ``f(x, axis=None)`` for the point estimate. Default: IQM.
        reps: number of bootstrap resamples.
        confidence: confidence level of the interval, in (0, 1).
        seed: seed of the resampling generator (the result is deterministic).

    Returns:
        An :class:`Interval`; all NaN with ``n == 0`` if there is no finite score.
    """
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must be in (0, 1), got {confidence}")
    if reps < 1:
        raise ValueError(f"reps must be a positive integer, got {reps}")
    strata = _clean_strata(scores)
    if not strata:
        return NAN_INTERVAL
    pooled = np.concatenate(strata)
    point = float(statistic(pooled, axis=None))
    rng = np.random.default_rng(seed)
    resampled = [s[rng.integers(0, s.size, size=(reps, s.size))] for s in strata]
    boot = np.asarray(statistic(np.concatenate(resampled, axis=1), axis=1), dtype=float)
    alpha = 1.0 - confidence
    low, high = np.quantile(boot, [alpha / 2.0, 1.0 - alpha / 2.0])
    return Interval(point, float(low), float(high), int(pooled.size))


def _poi_one(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """P(X > Y) + P(X = Y) / 2 over the last axis pairs; x (..., n), y (..., m)."""
    gt = (x[..., :, None] > y[..., None, :]).mean(axis=(-2, -1))
    eq = (x[..., :, None] == y[..., None, :]).mean(axis=(-2, -1))
    return gt + 0.5 * eq


def _paired_strata(
    x: Sequence[np.ndarray | Sequence[float]],
    y: Sequence[np.ndarray | Sequence[float]],
) -> list[tuple[np.ndarray, np.ndarray]]:
    """(x[k], y[k]) cleaned by :func:`_clean_strata`, for each stratum k where both have a
    finite score; a ValueError if x and y have different numbers of strata."""
    if len(x) != len(y):
        raise ValueError(f"x and y must have the same number of strata ({len(x)} != {len(y)})")
    pairs = []
    for xs, ys in zip(x, y, strict=True):
        a = _clean_strata([xs])
        b = _clean_strata([ys])
        if a and b:
            pairs.append((a[0], b[0]))
    return pairs


def probability_of_improvement(
    x: Sequence[np.ndarray | Sequence[float]],
    y: Sequence[np.ndarray | Sequence[float]],
) -> float:
    """Average over strata of P(X > Y) (ties count one half): how likely X's run beats Y's.

    ``x[k]`` and ``y[k]`` are the per-run scores of the two algorithms on stratum ``k``. This
    is the normalised Mann-Whitney U statistic, averaged over the strata where both have a
    finite score. Returns NaN if there is no such stratum.
    """
    vals = [float(_poi_one(a, b)) for a, b in _paired_strata(x, y)]
    return float(np.mean(vals)) if vals else float("nan")


def probability_of_improvement_ci(
    x: Sequence[np.ndarray | Sequence[float]],
    y: Sequence[np.ndarray | Sequence[float]],
    reps: int = DEFAULT_REPS,
    confidence: float = DEFAULT_CONFIDENCE,
    seed: int = 0,
) -> Interval:
    """:func:`probability_of_improvement` with a stratified-bootstrap percentile interval.

    Runs of X and of Y are resampled independently, with replacement, within each stratum.
    ``n`` of the result is the number of strata used.
    """
    pairs = _paired_strata(x, y)
    if not pairs:
        return NAN_INTERVAL
    point = float(np.mean([_poi_one(a, b) for a, b in pairs]))
    rng = np.random.default_rng(seed)
    boot = np.zeros(reps)
    for a, b in pairs:
        ra = a[rng.integers(0, a.size, size=(reps, a.size))]
        rb = b[rng.integers(0, b.size, size=(reps, b.size))]
        boot += _poi_one(ra, rb)
    boot /= len(pairs)
    alpha = 1.0 - confidence
    low, high = np.quantile(boot, [alpha / 2.0, 1.0 - alpha / 2.0])
    return Interval(point, float(low), float(high), len(pairs))
