"""Bad input gets a clear error naming what was wrong and what is allowed.

Walled-in starts and goals, the polygon check's work on large polygons, every numeric
option's NaN, infinity and sign, discrete actions that are not finite integers, and reset
options that are not a mapping.
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import facl_nav  # noqa: F401  (registers the env ids)
from facl_nav.envs import geometry
from facl_nav.envs.checks import OptionError
from facl_nav.envs.scenarios import (
    ScenarioError,
    UnreachableError,
    check_map_options,
    get_scenario,
    random_cluttered,
)
from facl_nav.envs.task_config import OPTION_FIELDS, VERSION_DEFAULTS, TaskConfig, TaskConfigError
from facl_nav.envs.tasks import ResetOptionsError
from facl_nav.envs.world import World

NAN, INF = float("nan"), float("inf")
GOAL, AVOID, FUSED = (
    "facl_nav/GoalSeeking-v0",
    "facl_nav/ObstacleAvoidance-v0",
    "facl_nav/FusedNavigation-v0",
)


def _rect(x0: float, y0: float, x1: float, y1: float) -> list[list[float]]:
    return [[x0, y0], [x1, y0], [x1, y1], [x0, y1]]


#: Four walls 0.2 m thick round a 0.64 m pocket centred on (5, 5), with 0.02 m slits at the
#: corners: the robot (0.5 m wide) fits in the pocket only at its very centre, and through
#: nothing.
POCKET = [
    _rect(4.48, 4.48, 4.68, 5.52),
    _rect(5.32, 4.48, 5.52, 5.52),
    _rect(4.70, 4.48, 5.30, 4.68),
    _rect(4.70, 5.32, 5.30, 5.52),
]
#: A wall across the whole map at x = 5: two free regions.
SPLIT = [_rect(4.9, 0.0, 5.1, 10.0)]


def _map(obstacles: list, **points: list[float]) -> dict:
    return {"bounds": [0, 0, 10, 10], "obstacles": obstacles, **points}


# --- walled-in starts and goals --------------------------------------------------------------


@pytest.mark.parametrize(
    "data, match",
    [
        (_map(POCKET, start=[1, 1, 0], goal=[5, 5]), r"goal \(5, 5\) cannot be reached from start"),
        (_map(SPLIT, start=[2, 2, 0], goal=[8, 2]), r"goal \(8, 2\) cannot be reached from start"),
        (_map(POCKET, goal=[5, 5]), r"goal \(5, 5\) is walled in: .* no room for a start"),
        (_map(POCKET, start=[5, 5, 0]), r"start \(5, 5\) is walled in: .* no room for a goal"),
    ],
)
def test_walled_in_points_are_refused(data: dict, match: str) -> None:
    with pytest.raises(UnreachableError, match=match) as err:
        get_scenario(data)
    assert isinstance(err.value, ScenarioError) and isinstance(err.value, ValueError)
    assert "allowed:" in str(err.value)


def test_connected_points_beside_the_same_walls_are_accepted() -> None:
    s = get_scenario(_map(SPLIT, start=[2, 2, 0], goal=[2, 8]))
    assert s.grid.connected(s.start[:2], s.goal)
    # A lone goal with room for a start in its region: accepted (starts are drawn there).
    assert get_scenario(_map(SPLIT, goal=[8, 2])).goal == (8.0, 2.0)


def test_the_env_refuses_a_walled_in_goal_at_make_and_at_reset() -> None:
    with pytest.raises(UnreachableError, match="cannot be reached"):
        gym.make(GOAL, scenario=_map(POCKET, start=[1, 1, 0], goal=[5, 5]))
    env = gym.make(GOAL, scenario=_map(POCKET, start=[1, 1, 0], goal=[9, 9]))
    env.reset(seed=0)
    with pytest.raises(UnreachableError, match=r"goal \(5, 5\) cannot be reached"):
        env.reset(options={"goal": [5, 5]})


@pytest.mark.parametrize("points", [{}, {"goal": [8.0, 2.0]}, {"start": [2.0, 8.0, 0.0]}])
def test_drawn_starts_and_goals_are_joined_by_a_path(points: dict) -> None:
    """On a map of two free regions every drawn pair is in one region (redrawn otherwise)."""
    env = gym.make(GOAL, scenario=_map(SPLIT, **points), randomize=not points)
    sides = set()
    for seed in range(16):
        env.reset(seed=seed)
        s = env.unwrapped.scenario
        assert s.grid.connected(s.start[:2], s.goal), (seed, s.start, s.goal)
        sides.add(s.start[0] < 5)
        for key, value in points.items():
            assert tuple(getattr(s, key)) == tuple(value)
    assert sides == ({True, False} if not points else {points.get("goal", [0])[0] < 5})


# --- polygon validation ----------------------------------------------------------------------


def _every_pair(poly: np.ndarray) -> bool:
    """The definition: do any two non-adjacent edges cross or touch?"""
    n = len(poly)
    for i in range(n):
        for j in range(i + 1, n):
            if j == i + 1 or (i == 0 and j == n - 1):
                continue
            a, b, c, d = poly[i], poly[(i + 1) % n], poly[j], poly[(j + 1) % n]
            if geometry.segments_intersect(*a, *b, *c, *d):
                return True
    return False


@given(
    st.lists(st.tuples(st.integers(0, 4), st.integers(0, 4)), min_size=3, max_size=9, unique=True),
    st.sampled_from([1.0, 0.37, 2.5]),
)
@settings(max_examples=400, deadline=None)
def test_the_sweep_agrees_with_testing_every_pair(points: list, scale: float) -> None:
    # Vertices on a small lattice: touching, collinear and overlapping edges are common.
    poly = np.array(points, dtype=np.float64) * scale
    i, j, examined = geometry.polygon_self_intersection(poly)
    assert (i >= 0) == _every_pair(poly)
    if i >= 0:
        n = len(poly)
        assert 0 <= i < j < n and j - i not in (1, n - 1)
        a, b, c, d = poly[i], poly[(i + 1) % n], poly[j], poly[(j + 1) % n]
        assert geometry.segments_intersect(*a, *b, *c, *d)
    assert examined <= len(poly) * (len(poly) - 1) // 2  # never more than every pair


def _circle(n: int, jagged: bool = False) -> np.ndarray:
    t = np.linspace(0.0, 2.0 * np.pi, n, endpoint=False)
    r = 6.0 + (0.5 * np.random.default_rng(0).random(n) if jagged else 0.0)
    return np.column_stack([10 + r * np.cos(t), 10 + r * np.sin(t)])


def test_a_10000_vertex_polygon_is_checked_without_testing_every_pair() -> None:
    n = 10_000
    pairs = n * (n - 3) // 2  # what the old check tested: about 50 million
    i, _, examined = geometry.polygon_self_intersection(_circle(n))
    assert i == -1 and examined <= 3 * n  # each edge meets a couple of others in x
    # Work linear in the vertices: twice the vertices, twice the pairs looked at.
    e1, e2 = (geometry.polygon_self_intersection(_circle(k))[2] for k in (5_000, 10_000))
    assert 1.8 < e2 / e1 < 2.2
    # A star of 10,000 spikes 0.5 m deep: still a few per cent of the pairs.
    i, _, examined = geometry.polygon_self_intersection(_circle(n, jagged=True))
    assert i == -1 and examined < 0.05 * pairs
    s = get_scenario({"bounds": [0, 0, 20, 20], "obstacles": [_circle(n).tolist()]})
    assert len(s.obstacles[0]) == n


def test_a_crossing_in_a_10000_vertex_polygon_is_found_and_named() -> None:
    poly = _circle(10_000)
    poly[[4000, 4001]] = poly[[4001, 4000]]  # two vertices swapped: edges 3999 and 4001 cross
    i, j, _ = geometry.polygon_self_intersection(poly)
    assert (i, j) == (3999, 4001)
    with pytest.raises(ScenarioError, match=r"obstacles\[0\] is self-intersecting: edge 3999"):
        get_scenario({"bounds": [0, 0, 20, 20], "obstacles": [poly.tolist()]})


# --- numeric options: NaN, infinity, sign ------------------------------------------------------


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"sonar_noise_std": NAN}, r"sonar_noise_std must be a finite number >= 0 \(m\), got nan"),
        ({"sonar_noise_std": INF}, r"sonar_noise_std must be a finite number >= 0 \(m\), got inf"),
        ({"sonar_noise_std": -0.01}, r"sonar_noise_std must be .* got -0.01"),
        ({"sonar_noise_std": "0.1"}, r"sonar_noise_std must be .* got '0.1'"),
        ({"sonar_dropout": NAN}, r"sonar_dropout must be a finite number in \[0, 1\]"),
        ({"sonar_dropout": -INF}, r"sonar_dropout must be .* got -inf"),
        ({"sonar_dropout": 1.5}, r"sonar_dropout must be .* got 1.5"),
        ({"rays_per_beam": INF}, r"rays_per_beam must be an integer >= 1, got inf"),
        ({"rays_per_beam": NAN}, r"rays_per_beam must be an integer >= 1, got nan"),
        ({"rays_per_beam": 0}, r"rays_per_beam must be an integer >= 1, got 0"),
        ({"rays_per_beam": 2.5}, r"rays_per_beam must be an integer >= 1, got 2.5"),
        ({"rays_per_beam": True}, r"rays_per_beam must be an integer >= 1, got True"),
        ({"randomize": "no"}, r"randomize must be True or False or None"),
        ({"map_options": [1, 2]}, r"map_options must be a dict of size, n_obstacles"),
        ({"map_options": {"colour": 1}}, r"unknown map_options \['colour'\]; allowed: size"),
        ({"map_options": {"size": NAN}}, r"map_options\['size'\] must be a finite number in"),
        ({"map_options": {"size": 0.5}}, r"map_options\['size'\] .* in \[1, 20\] \(m\)"),
        ({"map_options": {"n_obstacles": -1}}, r"n_obstacles'\] must be an integer >= 0"),
        ({"map_options": {"n_obstacles": INF}}, r"n_obstacles'\] must be an integer >= 0"),
        ({"map_options": {"concave_fraction": NAN}}, r"concave_fraction'\] must be .*\[0, 1\]"),
        ({"map_options": {"min_start_goal": INF}}, r"min_start_goal'\] must be .* diagonal"),
        ({"map_options": {"min_start_goal": -1}}, r"min_start_goal'\] must be"),
        ({"map_options": {"max_tries": 0}}, r"max_tries'\] must be an integer >= 1, got 0"),
    ],
)
def test_env_options_are_checked_at_make(kwargs: dict, match: str) -> None:
    with pytest.raises(OptionError, match=match) as err:
        gym.make(FUSED, **kwargs)
    assert isinstance(err.value, ValueError) and isinstance(err.value, TypeError)


def test_good_env_options_are_normalised() -> None:
    env = gym.make(FUSED, rays_per_beam=3.0, sonar_noise_std=0, sonar_dropout=np.float32(0.5))
    env.reset(seed=0)
    world = env.unwrapped.world
    assert world.ray_offsets.shape == (3,) and world.sonar_noise_std == 0.0
    assert world.sonar_dropout == 0.5
    assert check_map_options(None) == {} and check_map_options({"size": 12}) == {"size": 12}
    with pytest.raises(OptionError, match="sonar_noise_std"):
        World(get_scenario("open_field"), sonar_noise_std=NAN)
    with pytest.raises(OptionError, match=r"n_obstacles must be an integer >= 0, got 2.5"):
        random_cluttered(np.random.default_rng(0), n_obstacles=2.5)


def _numeric_options() -> list[str]:
    """The task options whose value is a number (or None) in some version."""
    return [
        key
        for key in OPTION_FIELDS
        if any(
            isinstance(d[key], float | int | tuple) and not isinstance(d[key], bool)
            for d in VERSION_DEFAULTS.values()
        )
    ]


@pytest.mark.parametrize("key", _numeric_options())
@pytest.mark.parametrize("bad", [NAN, INF, -INF, "1", True])
def test_every_numeric_task_option_refuses_nan_infinity_and_non_numbers(key: str, bad) -> None:
    value = (bad, 0.5) if key == "avoidance_range" else bad
    with pytest.raises(TaskConfigError, match=rf"{key} must be .*finite") as err:
        TaskConfig.make("fused", 1, **{key: value})
    assert isinstance(err.value, ValueError)
    # through the env too
    with pytest.raises(TaskConfigError, match=rf"{key} must be"):
        gym.make(FUSED, **{key: value})


@pytest.mark.parametrize(
    "key, value",
    [
        ("goal_radius", 0.0), ("goal_radius", -0.3), ("close_radius", -1.0),
        ("avoidance_horizon", 0.0), ("min_turn_deg_s", -5.0), ("escape_speed_mm_s", -1.0),
        ("avoidance_range", (0.8, -0.45)), ("avoidance_range", (0.8,)), ("avoidance_range", "12"),
    ],
)  # fmt: skip
def test_task_options_refuse_the_wrong_sign(key: str, value) -> None:
    with pytest.raises(TaskConfigError, match=rf"{key} must be"):
        TaskConfig.make("fused", 1, **{key: value})


@pytest.mark.parametrize(
    "steps, error, match",
    [
        (NAN, TypeError, "max_episode_steps"),
        (INF, TypeError, "max_episode_steps"),
        (2.5, TypeError, "max_episode_steps"),
        (0, ValueError, "max_episode_steps"),
        (-2, ValueError, "max_episode_steps"),
    ],
)
def test_max_episode_steps_is_checked_by_gymnasium(steps, error, match) -> None:
    """``gym.make``'s TimeLimit refuses these; -1 is Gymnasium's "no time limit"."""
    with pytest.raises(error, match=match):
        gym.make(AVOID, max_episode_steps=steps)
    env = gym.make(AVOID, max_episode_steps=-1)
    assert env.spec.max_episode_steps is None


# --- actions and reset options -----------------------------------------------------------------


@pytest.mark.parametrize(
    "action",
    [INF, NAN, -INF, np.float64(INF), np.float32(NAN), np.array([INF]), True, np.bool_(False),
     "2", None, [], [1, 2], 1.5, np.array(2.5), 1 + 0j, np.array([True])],
    ids=repr,
)  # fmt: skip
def test_discrete_actions_that_are_not_finite_integers_are_refused(action) -> None:
    env = gym.make(AVOID, action_type="discrete", disable_env_checker=True)
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"a discrete action must be one integer in \[0, 5\)"):
        env.step(action)


@pytest.mark.parametrize(
    "action", [2, 2.0, np.int64(2), np.float32(2.0), np.array([2.0]), np.array([[2]])], ids=repr
)
def test_discrete_actions_of_any_integer_form_are_taken(action) -> None:
    env = gym.make(AVOID, action_type="discrete", disable_env_checker=True)
    env.reset(seed=0)
    assert env.step(action)[-1]["command"][0] == 0.0  # index 2 is 0 deg/s


def test_discrete_index_out_of_range_says_the_range() -> None:
    env = gym.make(GOAL, action_type="discrete", disable_env_checker=True)
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"action index 1000000000000 out of range: allowed 0..20"):
        env.step(10**12)


def test_continuous_actions_refuse_booleans() -> None:
    env = gym.make(AVOID, disable_env_checker=True)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="the action must be finite numbers"):
        env.step(np.array([True]))


@pytest.mark.parametrize("options", [[1, 2], "scenario", 5, (("goal", [1, 1]),), np.zeros(2)])
def test_reset_options_that_are_not_a_mapping_are_refused(options) -> None:
    env = gym.make(FUSED)
    with pytest.raises(ResetOptionsError, match=r"reset options must be a dict \(or None\)") as e:
        env.reset(seed=0, options=options)
    assert isinstance(e.value, ValueError) and isinstance(e.value, TypeError)
    assert "('scenario', 'start', 'goal')" in str(e.value)
    env.reset(seed=0, options={"scenario": "corridor"})  # the env is still usable


def test_unknown_reset_option_keys_of_any_type_are_named() -> None:
    env = gym.make(FUSED)
    with pytest.raises(ResetOptionsError, match=r"unknown reset options \['x', 1\]; allowed"):
        env.reset(options={1: 2, "x": 3, "goal": [8, 8]})


@pytest.mark.parametrize(
    "options, match",
    [
        ({"start": [1, NAN, 0]}, "start must be 3 finite numbers"),
        ({"goal": [INF, 1]}, "goal must be 2 finite numbers"),
        ({"scenario": 3}, "a scenario must be a dict or a name, got int"),
    ],
)
def test_reset_option_values_are_checked(options: dict, match: str) -> None:
    env = gym.make(FUSED, scenario="open_field")
    with pytest.raises(ScenarioError, match=match):
        env.reset(seed=0, options=options)
    assert math.isfinite(env.reset(seed=0)[0][0])
