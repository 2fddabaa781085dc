"""Fuzzy inference: strong partitions, the grid rule base, the numba twin, the presets."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from facl_nav.agents.fis import (
    BREAKPOINTS,
    GridFIS,
    Partition,
    fire_kernel,
    make_fis,
    plot_partitions,
)

TASKS = ("goal_seeking", "obstacle_avoidance", "fused")


def _kernel_fire(fis: GridFIS, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    rules = np.zeros(fis.n_slots, dtype=np.int64)
    phi = np.zeros(fis.n_slots)
    fire_kernel(np.asarray(x, float), fis.peaks_flat, fis.offsets, fis.strides, rules, phi)
    return rules, phi


@pytest.mark.parametrize("task", TASKS)
def test_memberships_sum_to_one_inside_at_and_beyond_the_edges(task: str) -> None:
    for part in make_fis(task).partitions:
        c = np.asarray(part.peaks)
        span = c[-1] - c[0]
        xs = np.concatenate(
            [np.linspace(c[0] - 10 * span, c[-1] + 10 * span, 2001), c, [-1e9, 1e9]]
        )
        sums = np.array([part.memberships(x).sum() for x in xs])
        np.testing.assert_allclose(sums, 1.0, rtol=0, atol=1e-12)
        # shoulders: the first set is 1 below its peak, the last above its peak
        assert part.memberships(c[0] - span)[0] == 1.0
        assert part.memberships(c[-1] + span)[-1] == 1.0
        # at a peak that set alone is 1
        for k, ck in enumerate(c):
            mu = part.memberships(ck)
            assert mu[k] == 1.0 and mu.sum() == 1.0


def test_triangle_and_shoulder_values() -> None:
    part = Partition("d", (0.0, 1.0, 3.0), ("near", "medium", "far"), "m")
    np.testing.assert_allclose(part.memberships(0.25), [0.75, 0.25, 0.0])
    np.testing.assert_allclose(part.memberships(2.5), [0.0, 0.25, 0.75])
    np.testing.assert_allclose(part.memberships(-4.0), [1.0, 0.0, 0.0])
    np.testing.assert_allclose(part.memberships(7.0), [0.0, 0.0, 1.0])


def test_rule_counts_follow_the_paper() -> None:
    assert make_fis("goal_seeking").n_rules == 6
    assert make_fis("obstacle_avoidance").n_rules == 81
    fused = make_fis("fused")
    assert fused.n_rules == 216
    assert tuple(int(m) for m in fused.sizes) == (3, 2, 2, 3, 3, 2)


def test_only_the_expected_rules_fire_worked_by_hand() -> None:
    fis = make_fis("goal_seeking")  # theta: right/ahead/left at -1/0/1 deg; rho 0.2/0.4 m
    # theta = 0.5 deg: ahead 0.5, left 0.5; rho = 0.25 m: near 0.75, far 0.25
    rules, phi = fis.active([math.radians(0.5), 0.25])
    got = dict(zip(rules.tolist(), phi.tolist()))
    # rule index = 2 * theta_set + rho_set
    expected = {2: 0.375, 3: 0.125, 4: 0.375, 5: 0.125}
    assert set(got) == set(expected)
    for r, p in expected.items():
        assert got[r] == pytest.approx(p, abs=1e-12)
    assert fis.rule_label(5) == "theta_rb is left AND rho_b is far"
    # on a peak of both inputs exactly one rule fires, with truth value 1
    rules, phi = fis.active([0.0, 0.2])
    assert rules.tolist() == [2] and phi.tolist() == [1.0]
    # clipped beyond the ranges: goal far behind on the left, far away
    rules, phi = fis.active([3.0, 25.0])
    assert rules.tolist() == [5] and phi.tolist() == [1.0]


@pytest.mark.parametrize("task", TASKS)
def test_truth_values_match_brute_force_and_at_most_2n_fire(task: str) -> None:
    fis = make_fis(task)
    rng = np.random.default_rng(1)
    lows = np.array([p.peaks[0] for p in fis.partitions])
    highs = np.array([p.peaks[-1] for p in fis.partitions])
    for _ in range(50):
        x = rng.uniform(lows - 0.3 * (highs - lows), highs + 0.3 * (highs - lows))
        mus = [p.memberships(xj) for p, xj in zip(fis.partitions, x)]
        brute = np.array([np.prod([mu[k] for mu, k in zip(mus, ks)]) for ks in
                          itertools.product(*[range(p.size) for p in fis.partitions])])  # fmt: skip
        brute /= brute.sum()
        np.testing.assert_allclose(fis.truth_values(x), brute, atol=1e-12)
        rules, phi = fis.fire(x)
        assert len(rules) == 2**fis.n_inputs and len(set(rules.tolist())) == len(rules)
        assert np.count_nonzero(phi) <= 2**fis.n_inputs
        assert phi.sum() == pytest.approx(1.0, abs=1e-12)


@pytest.mark.parametrize("task", TASKS)
def test_numba_kernel_is_bit_identical_to_numpy(task: str) -> None:
    fis = make_fis(task)
    rng = np.random.default_rng(2)
    lows = np.array([p.peaks[0] for p in fis.partitions]) - 1.0
    highs = np.array([p.peaks[-1] for p in fis.partitions]) + 1.0
    for _ in range(200):
        x = rng.uniform(lows, highs)
        r1, p1 = fis.fire(x)
        r2, p2 = _kernel_fire(fis, x)
        assert np.array_equal(r1, r2) and np.array_equal(p1, p2)


def test_bad_inputs_are_refused_clearly() -> None:
    fis = make_fis("goal_seeking")
    with pytest.raises(ValueError, match="2 inputs"):
        fis.fire([0.0, 1.0, 2.0])
    with pytest.raises(ValueError, match="finite"):
        fis.fire([float("nan"), 1.0])
    with pytest.raises(ValueError, match="strictly increase"):
        Partition("a", (0.0, 0.0), ("x", "y"))
    with pytest.raises(ValueError, match="at least 2"):
        Partition("a", (0.0,), ("x",))
    with pytest.raises(ValueError, match="labels"):
        Partition("a", (0.0, 1.0), ("x",))
    with pytest.raises(ValueError, match="no input"):
        make_fis("fused", {"nope": (0, 1)})
    with pytest.raises(ValueError, match="unknown task"):
        make_fis("dance")


def test_overrides_and_round_trip() -> None:
    fis = make_fis("fused", {"rho_b": (0.4, 1.0, 4.0)})
    assert fis.n_rules == 324
    again = GridFIS.from_dict(fis.to_dict())
    assert again.to_dict() == fis.to_dict()
    assert BREAKPOINTS["fused"]["rho_b"] == (0.5, 3.0)  # the table is not changed


def test_membership_plot_is_written(tmp_path) -> None:
    out = tmp_path / "memberships.png"
    plot_partitions(make_fis("fused"), out)
    assert out.stat().st_size > 10_000
