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
* With ``keep_inf=True`` a score of ``+inf`` stands for an event that never happened (the
  env steps to a success rate a run never reached, :func:`first_reach`) and is kept: it
  sorts above every finite score, so the IQM is ``+inf`` when more than a quarter of the
  runs never got there, and an interval's upper end is ``+inf`` when enough resamples are.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from typing import Any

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

    def to_dict(self, infinite: Any = None) -> dict:
        """The interval as a JSON-friendly dict: NaN becomes ``None``, ``+inf`` becomes
        ``infinite`` (default ``None`` too; the report passes ``"never"``)."""
        out = asdict(self)
        for key, value in out.items():
            if isinstance(value, float) and not np.isfinite(value):
                out[key] = infinite if value == math.inf else None
        return out


NAN_INTERVAL = Interval(float("nan"), float("nan"), float("nan"), 0)


def iqm(x: np.ndarray | Sequence[float], axis: int | None = None) -> float | np.ndarray:
    """Interquartile mean: the 25 %-trimmed mean of ``x`` along ``axis`` (all values if None)."""
    return _sps.trim_mean(np.asarray(x, dtype=float), proportiontocut=0.25, axis=axis)


def first_reach(xs: Sequence[float], values: Sequence[float | None], threshold: float) -> float:
    """The first ``xs[i]`` at which ``values[i] >= threshold``; ``+inf`` if there is none.

    ``xs`` is where each value was measured, in increasing order (env steps, or training
    wall time in seconds); ``values`` the measurements (a success rate in [0, 1], say).
    A ``None`` or NaN value does not reach the threshold. Example: the env steps at which
    a run's held-out success rate first reaches 0.8 is
    ``first_reach([e["env_steps"] for e in evals], [e["success_rate"] for e in evals], 0.8)``.
    """
    if len(xs) != len(values):
        raise ValueError(f"xs and values differ in length ({len(xs)} != {len(values)})")
    for x, v in zip(xs, values, strict=True):
        if v is not None and not math.isnan(v) and v >= threshold:
            return float(x)
    return math.inf


def _clean_strata(
    scores: Sequence[np.ndarray | Sequence[float]], keep_inf: bool = False
) -> list[np.ndarray]:
    """Each stratum as a float array with NaNs (and infinities, unless ``keep_inf``: then
    ``+inf`` is kept and ``-inf`` is an error) removed; empty strata are dropped."""
    out = []
    for s in scores:
        a = np.asarray(s, dtype=float).ravel()
        if keep_inf:
            if np.any(a == -np.inf):
                raise ValueError("-inf is not a score (keep_inf keeps +inf: never reached)")
            a = a[~np.isnan(a)]
        else:
            a = a[np.isfinite(a)]
        if a.size:
            out.append(a)
    return out


def _percentile_interval(boot: np.ndarray, confidence: float) -> tuple[float, float]:
    """The ``confidence`` percentile interval of the bootstrap values ``boot`` (numpy's
    linear interpolation between order statistics; an end that puts any weight on a
    ``+inf`` value is ``+inf``, where numpy would give NaN)."""
    alpha = 1.0 - confidence
    qs = (alpha / 2.0, 1.0 - alpha / 2.0)
    if np.all(np.isfinite(boot)):
        low, high = np.quantile(boot, qs)
        return float(low), float(high)
    s = np.sort(boot)
    ends = []
    for q in qs:
        h = (s.size - 1) * q
        i, j = math.floor(h), math.ceil(h)
        t = h - i
        ends.append(float(s[i]) if t == 0 or s[i] == s[j] else float(s[i] + (s[j] - s[i]) * t))
    return ends[0], ends[1]


def stratified_bootstrap_ci(
    scores: Sequence[np.ndarray | Sequence[float]],
    statistic: Callable[..., np.ndarray] = iqm,
    reps: int = DEFAULT_REPS,
    confidence: float = DEFAULT_CONFIDENCE,
    seed: int = 0,
    keep_inf: bool = False,
) -> Interval:
    """Point estimate and stratified-bootstrap percentile interval of ``statistic``.

    Args:
        scores: one array of per-run scores per stratum (task).
        statistic: a function ``f(x, axis=1)`` reducing a ``(reps, n)`` array row-wise;
            it is also called as ``f(x, axis=None)`` for the point estimate. Default: IQM.
        reps: number of bootstrap resamples.
        confidence: confidence level of the interval, in (0, 1).
        seed: seed of the resampling generator (the result is deterministic).
        keep_inf: keep ``+inf`` scores ("never reached", see the module docstring)
            instead of dropping them; ``statistic`` must handle them (the IQM does).

    Returns:
        An :class:`Interval`; all NaN with ``n == 0`` if there is no score left.
    """
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must be in (0, 1), got {confidence}")
    if reps < 1:
        raise ValueError(f"reps must be a positive integer, got {reps}")
    strata = _clean_strata(scores, keep_inf)
    if not strata:
        return NAN_INTERVAL
    pooled = np.concatenate(strata)
    point = float(statistic(pooled, axis=None))
    rng = np.random.default_rng(seed)
    resampled = [s[rng.integers(0, s.size, size=(reps, s.size))] for s in strata]
    boot = np.asarray(statistic(np.concatenate(resampled, axis=1), axis=1), dtype=float)
    low, high = _percentile_interval(boot, confidence)
    return Interval(point, low, high, int(pooled.size))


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
