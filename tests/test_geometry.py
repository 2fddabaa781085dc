"""Sonar geometry and map kernels against hand-computed distances."""

import math

import numpy as np
import pytest
from numba import njit

from facl_nav.envs import geometry
from facl_nav.envs.pioneer import SONAR_MOUNTS, SONAR_MOUNTS_MM_DEG
from facl_nav.envs.scenarios import get_scenario
from facl_nav.envs.world import World


def test_ray_hits_first_segment():
    segs = np.array([[3.0, -1.0, 3.0, 1.0], [2.0, -1.0, 2.0, 1.0]])
    assert geometry.ray_segments_hit(0.0, 0.0, 1.0, 0.0, segs) == pytest.approx(2.0)
    assert geometry.ray_segments_hit(0.0, 0.0, -1.0, 0.0, segs) == math.inf
    # A ray that passes beside a segment's end misses it.
    assert geometry.ray_segments_hit(0.0, 1.5, 1.0, 0.0, segs) == math.inf


def test_single_ray_sonar_matches_hand_computed_ranges():
    world = World(get_scenario("open_field"), rays_per_beam=1)  # walls at x, y = 0 and 10
    world.set_pose(5.0, 5.0, 0.0)
    ranges = world.read_sonar()
    for i, (mx, my, heading) in enumerate(SONAR_MOUNTS_MM_DEG):
        ox, oy, a = 5.0 + mx / 1000, 5.0 + my / 1000, math.radians(heading)
        candidates = []
        if math.cos(a) > 1e-9:
            candidates.append((10.0 - ox) / math.cos(a))
        if math.sin(a) > 1e-9:
            candidates.append((10.0 - oy) / math.sin(a))
        if math.sin(a) < -1e-9:
            candidates.append(-oy / math.sin(a))
        assert ranges[i] == pytest.approx(min(min(candidates), 5.0), abs=1e-9)
    # The front sonars see the x = 10 wall: (10 - 5.166) / cos(10 deg).
    assert ranges[3] == pytest.approx(4.834 / math.cos(math.radians(10)), abs=1e-9)


def test_cone_reports_the_nearest_ray():
    world = World(get_scenario("open_field"))  # 5 rays over +-15 deg
    world.set_pose(5.0, 5.0, 0.0)
    ranges = world.read_sonar()
    # Sonar 3 points at 10 deg; its rays are at -5, 2.5, 10, 17.5 and 25 deg.
    assert ranges[3] == pytest.approx(4.834 / math.cos(math.radians(2.5)), abs=1e-9)
    # Sonar 0 points at 90 deg straight at the y = 10 wall from y = 5.136.
    assert ranges[0] == pytest.approx(10.0 - 5.136, abs=1e-9)


def test_ranges_are_clamped_to_sensor_limits():
    world = World(get_scenario({"bounds": [0, 0, 20, 20], "obstacles": []}), rays_per_beam=1)
    world.set_pose(10.0, 10.0, 0.0)
    assert np.all(world.read_sonar() == 5.0)  # no echo within 5 m
    world.set_pose(0.26, 10.0, math.pi)  # front sonars 0.094 m from the x = 0 wall
    ranges = world.read_sonar()
    assert ranges[3] == pytest.approx(0.1) and ranges[4] == pytest.approx(0.1)


def test_sonar_is_cast_from_its_mount_and_turns_with_the_robot():
    world = World(get_scenario("open_field"), rays_per_beam=1)
    world.set_pose(5.0, 5.0, math.pi / 2)  # facing +y: sonar 0 now looks at -x
    ranges = world.read_sonar()
    mx, my, _ = SONAR_MOUNTS[0]
    assert ranges[0] == pytest.approx(5.0 - my, abs=1e-9)  # mount y maps to -x offset
    assert ranges[7] == pytest.approx(min(5.0, 10.0 - 5.0 - my), abs=1e-9)


def test_point_distance_and_polygon_inside():
    square = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 2.0], [0.0, 2.0]])
    segs = np.hstack([square, np.roll(square, -1, axis=0)])
    assert geometry.point_segments_distance(1.0, 3.0, segs) == pytest.approx(1.0)
    assert geometry.point_segments_distance(3.0, 3.0, segs) == pytest.approx(math.sqrt(2))
    u = np.array([[0, 0], [3, 0], [3, 3], [0, 3], [0, 2], [2, 2], [2, 1], [0, 1]], float)
    assert geometry.point_in_polygon(2.5, 1.5, u)
    assert not geometry.point_in_polygon(1.0, 1.5, u)  # inside the U's mouth: free


def test_segments_intersect():
    assert geometry.segments_intersect(0, 0, 2, 2, 0, 2, 2, 0)
    assert not geometry.segments_intersect(0, 0, 1, 0, 0, 1, 1, 1)
    assert geometry.segments_intersect(0, 0, 2, 0, 1, 0, 3, 0)  # collinear overlap


@pytest.mark.parametrize(
    "poly, pairs",
    [
        ([[0, 0], [2, 0], [2, 2], [0, 2]], set()),  # a square
        ([[0, 0], [3, 0], [3, 3], [0, 3], [0, 2], [2, 2], [2, 1], [0, 1]], set()),  # a U
        ([[0, 0], [2, 2], [2, 0], [0, 2]], {(0, 2)}),  # a bow tie: edges 0 and 2 cross
        ([[0, 0], [4, 0], [4, 2], [2, 0], [0, 2]], {(0, 2), (0, 3)}),  # vertex 3 on edge 0
        ([[0, 0], [2, 1], [4, 0], [4, 3], [2, 1], [0, 3]], {(0, 3), (0, 4), (1, 3), (1, 4)}),
        ([[0, 0], [3, 0], [3, 1], [1, 1], [1, 0.5], [2, 0.5], [2, 2], [0, 2]], {(2, 5)}),
        # vertices 4 and 7 repeat: the four edges that meet there touch
        (
            [[0, 0], [3, 0], [3, 3], [0, 3], [0, 1.5], [2, 2], [2, 1], [0, 1.5]],
            {(3, 6), (3, 7), (4, 6), (4, 7)},
        ),
        # edge 4 runs back along edge 0: a collinear overlap
        (
            [[0, 0], [4, 0], [4, 2], [3, 2], [3, 0], [1, 0], [1, 2], [0, 2]],
            {(0, 3), (0, 4), (0, 5)},
        ),
    ],
)
def test_polygon_self_intersection_finds_a_touching_or_crossing_pair(poly, pairs):
    """One of the pairs of non-adjacent edges that meet (the first the sweep finds), or
    none: touching at a vertex, a repeated vertex and collinear overlaps all count."""
    i, j, examined = geometry.polygon_self_intersection(np.array(poly, dtype=np.float64))
    assert ((i, j) in pairs) if pairs else (i, j) == (-1, -1)
    assert examined <= len(poly) * (len(poly) - 1) // 2


@njit(cache=False)
def _per_ray_sonar_ranges(x, y, theta, mounts, ray_offsets, segs, min_range, max_range):
    """The sonar kernel as it was written before issue 22: ray_segments_hit ray by ray."""
    c, s = np.cos(theta), np.sin(theta)
    out = np.empty(mounts.shape[0])
    for i in range(mounts.shape[0]):
        ox = x + c * mounts[i, 0] - s * mounts[i, 1]
        oy = y + s * mounts[i, 0] + c * mounts[i, 1]
        best = max_range
        for j in range(ray_offsets.shape[0]):
            a = theta + mounts[i, 2] + ray_offsets[j]
            best = min(best, geometry.ray_segments_hit(ox, oy, np.cos(a), np.sin(a), segs))
        out[i] = max(best, min_range)
    return out


def test_sonar_ranges_are_the_nearest_ray_hits_bit_for_bit():
    """The sonar kernel shares the per-mount arithmetic between its rays and tells hits
    behind a mount by sign; its ranges are those of ray_segments_hit, ray by ray, exactly."""
    from facl_nav.envs.pioneer import SONAR_MAX_RANGE, SONAR_MIN_RANGE
    from facl_nav.envs.scenarios import random_cluttered
    from facl_nav.envs.world import _ray_offsets

    rng = np.random.default_rng(5)
    square = np.array([[1.0, -1.0, 1.0, 1.0], [0.0, 0.0, 2.0, 0.0], [0.5, 0.0, 0.5, 3.0]])
    cases = [(square, 0.0, 0.0, a) for a in (0.0, math.pi / 2, math.pi, -math.pi / 2)]
    for k in range(20):
        segs = random_cluttered(np.random.default_rng(k)).segments
        cases += [(segs, *rng.uniform(0.0, 10.0, 2), rng.uniform(-50.0, 50.0)) for _ in range(20)]
    for segs, x, y, theta in cases:
        for n in (1, 5, 6):
            args = (x, y, theta, SONAR_MOUNTS, _ray_offsets(n), segs)
            args += (SONAR_MIN_RANGE, SONAR_MAX_RANGE)
            expected = _per_ray_sonar_ranges(*args)
            assert geometry.sonar_ranges(*args).tobytes() == expected.tobytes(), (x, y, theta, n)
