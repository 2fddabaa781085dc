"""Statistics of the benchmark on known inputs: IQM, stratified bootstrap, PoI."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import stats as sps

from facl_nav.bench import stats


def test_iqm_known_values() -> None:
    # 8 values: 2 cut at each end, mean of 3, 4, 5, 6.
    assert stats.iqm([1, 2, 3, 4, 5, 6, 7, 8]) == pytest.approx(4.5)
    # Outliers do not move it.
    assert stats.iqm([1, 2, 3, 4, 5, 6, 7, 1e9]) == pytest.approx(4.5)
    # 5 values: floor(1.25) = 1 cut at each end.
    assert stats.iqm([0, 10, 20, 30, 1000]) == pytest.approx(20.0)
    # Fewer than 4 values: nothing cut, the plain mean.
    assert stats.iqm([1.0, 2.0, 6.0]) == pytest.approx(3.0)
    # Row-wise.
    np.testing.assert_allclose(
        stats.iqm(np.array([[1, 2, 3, 4], [4, 4, 4, 100]]), axis=1), [2.5, 4]
    )


@given(st.lists(st.floats(-1e6, 1e6), min_size=1, max_size=40))
@settings(max_examples=60, deadline=None)
def test_iqm_between_quartiles(values: list[float]) -> None:
    x = np.array(values)
    q = stats.iqm(x)
    # floor(n / 4) values cut at each end: the IQM lies between the lowest and the highest
    # value kept, the sample's lower and upper quartiles (order statistics k and n-1-k)
    s, k = np.sort(x), len(x) // 4
    assert s[k] - 1e-6 <= q <= s[len(x) - 1 - k] + 1e-6
    assert stats.iqm(x[::-1]) == pytest.approx(q)


def test_bootstrap_is_deterministic_and_ordered() -> None:
    sample = np.random.default_rng(3).normal(size=12)
    a = stats.stratified_bootstrap_ci([sample], seed=7)
    b = stats.stratified_bootstrap_ci([sample], seed=7)
    assert a == b
    assert a.low <= a.point <= a.high
    assert a.n == 12
    assert a.point == pytest.approx(stats.iqm(sample))


def test_bootstrap_matches_scipy_percentile_interval() -> None:
    sample = np.random.default_rng(11).exponential(size=30)
    ours = stats.stratified_bootstrap_ci([sample], statistic=np.mean, reps=20000, seed=0)
    ref = sps.bootstrap(
        (sample,), np.mean, n_resamples=20000, method="percentile", random_state=1
    ).confidence_interval
    # Two Monte Carlo estimates of the same percentiles.
    assert ours.low == pytest.approx(ref.low, abs=0.03)
    assert ours.high == pytest.approx(ref.high, abs=0.03)


def test_bootstrap_interval_coverage_on_fixed_samples() -> None:
    """Coverage of the true mean by the 95 % interval of the mean over 300 fixed samples."""
    rng = np.random.default_rng(2024)
    hits = 0
    trials = 300
    for t in range(trials):
        sample = rng.normal(loc=1.0, scale=2.0, size=40)
        iv = stats.stratified_bootstrap_ci([sample], statistic=np.mean, reps=1000, seed=t)
        hits += iv.low <= 1.0 <= iv.high
    coverage = hits / trials
    # The percentile bootstrap undercovers slightly at n = 40; binomial sd at 300 trials ~1.3 %.
    assert 0.89 <= coverage <= 0.99, coverage


def test_bootstrap_is_stratified() -> None:
    # Stratum A: three 0s, stratum B: one 1. Resampling within strata keeps one 1 in every
    # resample, so the pooled mean is always 1/4; a pooled bootstrap would vary.
    iv = stats.stratified_bootstrap_ci([[0.0, 0.0, 0.0], [1.0]], statistic=np.mean)
    assert (iv.point, iv.low, iv.high, iv.n) == (0.25, 0.25, 0.25, 4)


def test_bootstrap_drops_nan_and_empty() -> None:
    iv = stats.stratified_bootstrap_ci([[1.0, np.nan, 3.0], [np.nan]], statistic=np.mean)
    assert iv.point == pytest.approx(2.0) and iv.n == 2
    empty = stats.stratified_bootstrap_ci([[np.nan], []])
    assert empty.n == 0 and np.isnan(empty.point)
    assert empty.to_dict() == {"point": None, "low": None, "high": None, "n": 0}


def test_bootstrap_rejects_bad_arguments() -> None:
    with pytest.raises(ValueError, match="confidence"):
        stats.stratified_bootstrap_ci([[1.0]], confidence=1.5)
    with pytest.raises(ValueError, match="reps"):
        stats.stratified_bootstrap_ci([[1.0]], reps=0)


def test_probability_of_improvement_known_values() -> None:
    assert stats.probability_of_improvement([[1, 2, 3]], [[0, 0, 0]]) == 1.0
    assert stats.probability_of_improvement([[0, 0]], [[1, 2]]) == 0.0
    assert stats.probability_of_improvement([[1, 2]], [[1, 2]]) == 0.5
    # x = [0, 2], y = [1]: one win, one loss.
    assert stats.probability_of_improvement([[0, 2]], [[1]]) == 0.5
    # x = [1, 1, 3], y = [1, 2]: pairs (1,1) tie, (1,2) loss, twice; (3,1), (3,2) wins.
    assert stats.probability_of_improvement([[1, 1, 3]], [[1, 2]]) == pytest.approx(3 / 6)
    # Averaged over strata, not pooled.
    assert stats.probability_of_improvement([[1], [0]], [[0], [1]]) == 0.5
    # A stratum without finite scores on one side is ignored.
    assert stats.probability_of_improvement([[1], [np.nan]], [[0], [1]]) == 1.0


def test_probability_of_improvement_interval() -> None:
    rng = np.random.default_rng(0)
    x = [rng.normal(1.0, 1.0, 10), rng.normal(1.0, 1.0, 10)]
    y = [rng.normal(0.0, 1.0, 10), rng.normal(0.0, 1.0, 10)]
    iv = stats.probability_of_improvement_ci(x, y, seed=1)
    assert iv.point == pytest.approx(stats.probability_of_improvement(x, y))
    assert 0.0 <= iv.low <= iv.point <= iv.high <= 1.0
    assert iv.low > 0.5  # a clear improvement is detected
    assert iv.n == 2
    with pytest.raises(ValueError, match="strata"):
        stats.probability_of_improvement_ci([[1.0]], [[1.0], [2.0]])


def test_bootstrap_keeps_never_as_infinity_when_asked() -> None:
    inf = np.inf
    # Dropped by default (an undefined score), kept with keep_inf (never reached).
    assert stats.stratified_bootstrap_ci([[1.0, 3.0, inf]], statistic=np.mean).n == 2
    kept = stats.stratified_bootstrap_ci([[10.0, 20.0, 30.0, 40.0, inf]], keep_inf=True, seed=1)
    assert kept.n == 5
    assert kept.point == pytest.approx(30.0)  # IQM of 10..40, inf: the mean of 20, 30, 40
    assert 10.0 <= kept.low <= kept.point and kept.high == inf
    # More than a quarter never: the IQM is infinite; so is every resample's if all are.
    assert stats.stratified_bootstrap_ci([[1.0, 2.0, inf, inf]], keep_inf=True).point == inf
    never = stats.stratified_bootstrap_ci([[inf, inf]], keep_inf=True)
    assert (never.point, never.low, never.high, never.n) == (inf, inf, inf, 2)
    assert never.to_dict() == {"point": None, "low": None, "high": None, "n": 2}
    assert never.to_dict(infinite="never") == {
        "point": "never", "low": "never", "high": "never", "n": 2
    }  # fmt: skip
    # NaN is still dropped; -inf is not a score.
    assert stats.stratified_bootstrap_ci([[1.0, np.nan, inf]], keep_inf=True).n == 2
    with pytest.raises(ValueError, match="-inf"):
        stats.stratified_bootstrap_ci([[1.0, -inf]], keep_inf=True)


def test_bootstrap_with_finite_scores_is_the_same_with_keep_inf() -> None:
    sample = np.random.default_rng(5).normal(size=9)
    assert stats.stratified_bootstrap_ci([sample], seed=2) == stats.stratified_bootstrap_ci(
        [sample], seed=2, keep_inf=True
    )


def test_percentile_interval_with_infinite_resamples() -> None:
    # Order statistics 1, 2, inf: the 0.25 quantile lies between 1 and 2 (numpy's linear
    # rule: 1.5), the 0.75 quantile between 2 and inf (inf, where numpy gives NaN).
    boot = np.array([2.0, np.inf, 1.0])
    assert stats._percentile_interval(boot, 0.5) == (1.5, np.inf)
    finite = np.array([3.0, 1.0, 2.0, 4.0])
    assert stats._percentile_interval(finite, 0.5) == tuple(np.quantile(finite, [0.25, 0.75]))
