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
    with pytest.raises(ScenarioError, match="unknown scenario 'moon'.*open_field") as info:
        get_scenario("moon")
    assert "random" in str(info.value)  # named as what an env takes, not as a map
    with pytest.raises(ScenarioError, match="'random' is not one map.*open_field"):
        get_scenario("random")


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


# --- the draws of every seed are pinned: the recorded results use these maps -------------

#: What ``reset(seed=s)`` of facl_nav/FusedNavigation-v1 drew before the generator was made
#: faster (issue 9): the number of obstacles, the first obstacle's vertices, start, goal.
PINNED_FUSED_V1 = {
    0: (
        7,
        [[8.63778666924695, 6.0924672288149395], [8.771380893469367, 5.774306117197828],
         [9.064748535917847, 5.897489690468813], [8.93115431169543, 6.215650802085925]],
        (1.1942113110506498, 8.636511016824484, -2.478746263017324),
        (3.45, 2.45),
    ),
    100000: (
        4,
        [[4.742771997574373, 2.284167282835268], [6.932872948621306, 2.4585870808189187],
         [6.916794378929568, 2.660477526630877], [4.928583873694592, 2.502136298338965],
         [4.787135433509462, 4.278232630032889], [4.5852449876975045, 4.2621540603411505]],
        (1.6759286174145194, 2.3472176589168647, -0.24456589493043213),
        (0.65, 9.35),
    ),
    100299: (
        7,
        [[8.592966836436606, 4.157425736168114], [7.155834097270848, 4.104235015821291],
         [8.080110321754288, 2.889243950287824]],
        (0.523086123136903, 2.031693824796197, 0.6303614308073948),
        (7.8500000000000005, 1.1500000000000001),
    ),
}  # fmt: skip


@pytest.mark.parametrize("seed", sorted(PINNED_FUSED_V1))
def test_random_maps_of_pinned_seeds_are_bit_identical(seed):
    import gymnasium as gym

    import facl_nav  # noqa: F401

    n, first, start, goal = PINNED_FUSED_V1[seed]
    for env_id in ("facl_nav/FusedNavigation-v1", "facl_nav/ObstacleAvoidance-v1"):
        env = gym.make(env_id)
        _, info = env.reset(seed=seed)
        scenario = env.unwrapped.scenario
        assert len(scenario.obstacles) == n
        assert scenario.obstacles[0].tolist() == first  # exact floats, not approx
        assert scenario.start == start and scenario.goal == goal
        assert info["pose"].tolist() == list(start)
        assert OccupancyGrid(scenario).connected(start[:2], goal)


def test_random_starts_and_goals_of_pinned_seeds_are_bit_identical():
    import gymnasium as gym

    import facl_nav  # noqa: F401

    env = gym.make("facl_nav/GoalSeeking-v1")
    pinned = {
        0: ((9.326978671376386, 8.20409735239362, -3.03774645687452), (8.55, 6.25)),
        100000: ((5.8012648415214825, 0.5572535917444417, -1.8199754639960868), (1.25, 8.05)),
    }
    for seed, (start, goal) in pinned.items():
        obs, _ = env.reset(seed=seed)
        assert env.unwrapped.scenario.start == start and env.unwrapped.scenario.goal == goal
    assert obs.tolist() == [-2.3465540409088135, 8.76671314239502]


def test_grid_connected_agrees_with_region_labels():
    """The flood fill of OccupancyGrid.connected answers as the regions of labels do, on
    maps with walled-off pockets."""
    from facl_nav.envs import geometry

    rng = np.random.default_rng(11)
    walls = get_scenario(
        {"bounds": [0, 0, 10, 10], "obstacles": [[[4.9, 0], [5.1, 0], [5.1, 10], [4.9, 10]]]}
    )
    for scenario in [walls] + [random_cluttered(rng, n_obstacles=12) for _ in range(20)]:
        grid = OccupancyGrid(scenario)
        labels = grid.labels
        cells = np.argwhere(grid.free)
        for a, b in cells[rng.integers(len(cells), size=(40, 2))]:
            same = labels[tuple(a)] == labels[tuple(b)]
            assert geometry.grid_connected(grid.free, *a, *b) == same
    assert not OccupancyGrid(walls).connected((2, 5), (8, 5))
    assert OccupancyGrid(walls).connected((2, 5), (2, 9))


def test_free_grid_matches_brute_force_on_many_maps_and_both_clearances():
    from facl_nav.envs import geometry
    from facl_nav.envs.scenarios import START_CLEARANCE

    rng = np.random.default_rng(3)
    for scenario in [random_cluttered(rng) for _ in range(8)] + [get_scenario("open_field")]:
        for clearance in (0.25, START_CLEARANCE):
            grid = OccupancyGrid(scenario, clearance=clearance)
            brute = np.array(
                [
                    [
                        geometry.point_segments_distance(x, y, scenario.segments) > clearance
                        and scenario.inside_obstacle(x, y) is None
                        for x in grid.xs
                    ]
                    for y in grid.ys
                ]
            )
            assert np.array_equal(grid.free, brute)


@pytest.mark.parametrize(
    "bit_generator", [np.random.PCG64, np.random.MT19937, np.random.Philox, np.random.SFC64]
)
def test_drawing_ahead_gives_the_maps_and_the_state_of_one_call_at_a_time(
    bit_generator, monkeypatch
):
    """The random maps drawn from doubles drawn ahead are those of one generator call per
    draw, and leave the generator in the same state (the next draws agree)."""
    from facl_nav.envs import scenarios

    if scenarios._uniform_is_affine():
        assert isinstance(scenarios._draws(np.random.default_rng(0), 10), scenarios._DrawnAhead)
    options = [
        {},
        {"n_obstacles": 12, "concave_fraction": 0.9},
        {"size": 6.0, "n_obstacles": 4, "min_start_goal": 2.0},
        {"size": 3.0, "n_obstacles": 3, "min_start_goal": 0.5},  # shapes too large are left out
    ]
    for seed in range(12):
        for option in options:
            ahead, one_by_one = np.random.Generator(bit_generator(seed)), None
            a = random_cluttered(ahead, **option)
            with monkeypatch.context() as patch:
                patch.setattr(scenarios, "_draws", lambda rng, most: scenarios._Direct(rng))
                one_by_one = np.random.Generator(bit_generator(seed))
                b = random_cluttered(one_by_one, **option)
            assert len(a.obstacles) == len(b.obstacles)
            assert all(p.tolist() == q.tolist() for p, q in zip(a.obstacles, b.obstacles))
            assert (a.start, a.goal) == (b.start, b.goal)
            assert ahead.random(3).tolist() == one_by_one.random(3).tolist()
            assert (
                ahead.integers(1000, size=3).tolist() == one_by_one.integers(1000, size=3).tolist()
            )
