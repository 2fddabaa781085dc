"""Scenario validation, the named library, the random generator and the planner."""

import numpy as np
import pytest

from facl_nav.envs.planning import OccupancyGrid, shortest_path_length
from facl_nav.envs.scenarios import (
    SCENARIO_DATA,
    ScenarioError,
    get_scenario,
    random_cluttered,
)

BASE = {"bounds": [0, 0, 10, 10], "obstacles": [[[4, 4], [6, 4], [6, 6], [4, 6]]]}


def with_(**kw):
    return {**BASE, **kw}


@pytest.mark.parametrize("name", sorted(SCENARIO_DATA))
def test_named_scenarios_are_valid_and_reachable(name):
    s = get_scenario(name)
    assert s.start is not None and s.goal is not None
    assert OccupancyGrid(s).connected(s.start[:2], s.goal)


@pytest.mark.parametrize(
    "data, match",
    [
        (with_(start=[5, 5, 0]), r"start .* inside obstacles\[0\]"),
        (with_(start=[11, 5, 0]), "start .* outside the bounds"),
        (with_(start=[3.9, 5, 0]), "start .* within"),
        (with_(goal=[5, 5]), r"goal .* inside obstacles\[0\]"),
        (with_(goal=[6.0, 5.0]), "goal .* in a wall"),
        (with_(goal=[5, -1]), "goal .* outside the bounds"),
        (with_(obstacles=[[[1, 1], [2, 2]]]), r"obstacles\[0\] has 2 vertices"),
        (with_(obstacles=[[[1, 1], [2, 2], [3, 3]]]), r"obstacles\[0\] is degenerate"),
        (with_(obstacles=[[[1, 1], [4, 3], [4, 1], [1, 4]]]), "self-intersecting"),
        (with_(obstacles=[[[1, 1], [1, 1], [3, 1], [1, 3]]]), "repeats a vertex"),
        (with_(obstacles=[[[1, 1], [12, 1], [1, 3]]]), "outside the bounds"),
        (with_(bounds=[0, 0, 10]), "bounds must be 4"),
        (with_(bounds=[0, 0, -1, 10]), "x extent"),
        (with_(bounds=[0, 0, 30, 10]), "exceeds"),
        (with_(start=[1, 1]), "start must be 3"),
        (with_(colour="red"), "unknown scenario keys"),
    ],
)
def test_bad_scenarios_are_refused_with_the_part_named(data, match):
    with pytest.raises(ScenarioError, match=match):
        get_scenario(data)


def test_unknown_name():
    with pytest.raises(ScenarioError, match="unknown scenario 'moon'.*open_field"):
        get_scenario("moon")


def test_concave_polygon_accepted_and_round_trips():
    u = [[0, 0], [3, 0], [3, 3], [0, 3], [0, 2], [2, 2], [2, 1], [0, 1]]
    s = get_scenario({"bounds": [-1, -1, 5, 5], "obstacles": [u], "start": [4, 4, 0]})
    again = get_scenario(s.to_dict())
    assert np.array_equal(again.obstacles[0], s.obstacles[0]) and again.start == s.start
    assert s.inside_obstacle(2.5, 1.5) == 0 and s.inside_obstacle(1.0, 1.5) is None


def test_random_maps_are_seeded_concave_and_reachable():
    for seed in range(15):
        a = random_cluttered(np.random.default_rng(seed))
        b = random_cluttered(np.random.default_rng(seed))
        assert a.start == b.start and a.goal == b.goal
        assert all(np.array_equal(p, q) for p, q in zip(a.obstacles, b.obstacles))
        assert OccupancyGrid(a).connected(a.start[:2], a.goal)
        assert np.hypot(a.start[0] - a.goal[0], a.start[1] - a.goal[1]) >= 5.0
        get_scenario(a.to_dict())  # passes validation
    concave = sum(
        len(p) > 4
        for seed in range(5)
        for p in random_cluttered(np.random.default_rng(seed)).obstacles
    )
    assert concave > 0


def test_shortest_path_length_open_and_around_a_wall():
    s = get_scenario("open_field")
    assert shortest_path_length(s, (2, 2), (8, 2)) == pytest.approx(6.0, abs=0.15)
    wall = get_scenario(
        {"bounds": [0, 0, 10, 10], "obstacles": [[[4.9, 0], [5.1, 0], [5.1, 8], [4.9, 8]]]}
    )
    d = shortest_path_length(wall, (2, 2), (8, 2))
    # Around the end of the wall at y = 8, with the robot's radius of clearance.
    detour = 2 * np.hypot(3.0, 8.25 - 2.0)
    assert detour - 0.2 < d < detour + 0.8
    blocked = get_scenario(
        {"bounds": [0, 0, 10, 10], "obstacles": [[[4.9, 0], [5.1, 0], [5.1, 10], [4.9, 10]]]}
    )
    assert shortest_path_length(blocked, (2, 2), (8, 2)) == float("inf")
    assert not OccupancyGrid(blocked).connected((2, 2), (8, 2))


@pytest.mark.parametrize("name", ["cluttered", "u_dead_end", "office", "random"])
def test_free_grid_matches_brute_force(name):
    from facl_nav.envs import geometry

    s = random_cluttered(np.random.default_rng(7)) if name == "random" else get_scenario(name)
    grid = OccupancyGrid(s)
    for r, y in enumerate(grid.ys):
        for c, x in enumerate(grid.xs):
            free = (
                geometry.point_segments_distance(x, y, s.segments) > 0.25
                and s.inside_obstacle(x, y) is None
            )
            assert grid.free[r, c] == free, (x, y)
