"""The oracle: its plan on the true map, its carrot, its safety layer, its drive."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import facl_nav  # noqa: F401
from facl_nav.agents.oracle import (
    CANDIDATES,
    PLAN_OBSERVATION_NAMES,
    Oracle,
    PlannedPath,
    plan_path,
    wrap_env,
)
from facl_nav.envs import geometry
from facl_nav.envs.pioneer import CONTROL_PERIOD, RADIUS
from facl_nav.envs.planning import OccupancyGrid
from facl_nav.envs.scenarios import get_scenario, random_cluttered
from facl_nav.evaluation import batch_policy, run_episodes

FUSED = "facl_nav/FusedNavigation-v1"
#: A wall with a 0.8 m door (x 2.65 to 3.45) at y = 4, as on the indoor floors.
DOOR = {
    "bounds": [0, 0, 6, 8],
    "obstacles": [
        [[0, 3.95], [2.65, 3.95], [2.65, 4.05], [0, 4.05]],
        [[3.45, 3.95], [6, 3.95], [6, 4.05], [3.45, 4.05]],
    ],
    "start": [1.0, 6.5, 0.0],
    "goal": [3.0, 1.0],
}


def _maps():
    rng = np.random.default_rng(3)
    return [get_scenario("office"), get_scenario(DOOR), *(random_cluttered(rng) for _ in range(3))]


def _samples(points, step=0.02):
    for p, q in zip(points[:-1], points[1:]):
        n = max(2, int(math.ceil(math.hypot(*(q - p)) / step)) + 1)
        yield from (p + t * (q - p) for t in np.linspace(0.0, 1.0, n))


@pytest.mark.parametrize("k", range(5))
def test_the_plan_joins_start_to_goal_in_free_space(k):
    scenario = _maps()[k]
    start, goal = scenario.start[:2], scenario.goal
    points = plan_path(scenario, start, goal)
    assert points.shape[1] == 2 and len(points) >= 2
    assert points[0].tolist() == list(start) and points[-1].tolist() == list(goal)
    grid = scenario.grid
    for p in _samples(points):
        assert grid.free[grid.cell(p)], p
        assert geometry.point_segments_distance(p[0], p[1], scenario.segments) > RADIUS
    # Never much longer than the shortest path: the clearance costs a detour, not a tour.
    length = float(np.sum(np.hypot(*np.diff(points, axis=0).T)))
    assert length < 1.3 * grid.shortest_path_length(start, goal)


def test_the_plan_keeps_to_the_middle_of_a_door():
    scenario = get_scenario(DOOR)
    points = plan_path(scenario, scenario.start[:2], scenario.goal)
    crossing = [p for p in _samples(points) if abs(p[1] - 4.0) < 0.05]
    assert crossing and all(abs(p[0] - 3.05) < 0.1 for p in crossing)


def test_path_waypoints_are_the_shortest_path():
    grid = OccupancyGrid(get_scenario("office"))
    a, b = (1.5, 1.5), (10.5, 6.5)
    waypoints = grid.path_waypoints(a, b)
    assert waypoints[0].tolist() == list(a) and waypoints[-1].tolist() == list(b)
    length = float(np.sum(np.hypot(*np.diff(waypoints, axis=0).T)))
    assert length == pytest.approx(grid.shortest_path_length(a, b), rel=1e-12)
    for p, q in zip(waypoints[:-1], waypoints[1:]):
        assert grid.line_of_sight(tuple(p), tuple(q))
    walled = get_scenario(
        {"bounds": [0, 0, 10, 10], "obstacles": [[[4.9, 0], [5.1, 0], [5.1, 10], [4.9, 10]]]}
    )
    assert OccupancyGrid(walled).path_waypoints((2, 2), (8, 2)) is None


def _carrot_world(env, obs):
    """The carrot (m, map frame) from the pose and the observation's bearing and distance."""
    n = env.task_size
    x, y, theta = env.unwrapped.pose
    bearing, distance = float(obs[n]), float(obs[n + 1])
    return np.array(
        [x + distance * math.cos(theta + bearing), y + distance * math.sin(theta + bearing)]
    )


def test_the_carrot_lies_ahead_on_the_path():
    env = wrap_env(gym.make(FUSED, scenario="office"))
    agent = Oracle(env)
    obs, _ = env.reset(seed=0)
    assert env.observation_space.shape == (6 + len(PLAN_OBSERVATION_NAMES),)
    for step in range(150):
        if step % 10 == 0:
            path = env.path
            carrot = _carrot_world(env, obs)
            s_carrot, off = path.project(carrot, 0.0, 0.0, path.length)
            assert abs(off) < 1e-4  # on the path (float32 observation)
            s_robot, _ = path.project(env.unwrapped.pose[:2], 0.0, 0.0, path.length)
            assert s_robot + 0.35 < s_carrot <= path.length + 1e-6  # ahead of the robot
            assert env.observation_space.contains(obs)
        obs, *_ = env.step(agent.predict(obs)[0])


def test_the_safe_times_are_the_envs():
    """Each candidate rotation held from a pose in a door: the reported safe time is the
    time the env takes to touch (within the one step of the safety margin), or the horizon
    when it does not touch."""
    env = wrap_env(gym.make(FUSED, scenario=DOOR))
    start = [2.96, 4.13, -2.0]
    obs, _ = env.reset(seed=0, options={"start": start})
    safe = obs[-len(CANDIDATES) :]
    assert (safe < env.horizon_s).any() and (safe == np.float32(env.horizon_s)).any()
    for k, fraction in enumerate(CANDIDATES):
        env.reset(seed=0, options={"start": start})
        touched = None
        for step in range(env.horizon_steps):
            *_, info = env.step(np.array([fraction], np.float32))
            if info["collision"]:
                touched = step
                break
        if touched is None:
            assert safe[k] == pytest.approx(env.horizon_s)
        else:
            assert touched - 1 <= round(safe[k] / CONTROL_PERIOD) <= touched


def test_batch_rows_are_independent():
    envs = [wrap_env(gym.make(FUSED)) for _ in range(3)]
    agent = Oracle(envs[0])
    batch = np.stack([env.reset(seed=100_000 + k)[0] for k, env in enumerate(envs)])
    actions, state = agent.predict(batch, state="s", episode_start=np.ones(3, bool))
    assert actions.shape == (3, 1) and state == "s"
    for row, action in zip(batch, actions):
        single, _ = agent.predict(row)
        assert single.shape == (1,) and single[0] == action[0]
    reordered, _ = agent.predict(batch[::-1])
    assert np.array_equal(reordered, actions[::-1])


def test_the_safety_layer_keeps_the_nearest_safe_turn():
    agent = Oracle(wrap_env(gym.make(FUSED)))
    h = agent.horizon_s
    assert agent._safe(0.6, np.full(len(CANDIDATES), h)) == 0.6
    right_unsafe = np.array([1.0, 1.2, 1.5, 2.9, h, h, h, h, h])
    assert agent._safe(-1.0, right_unsafe) == 0.0
    assert agent._safe(-0.1, right_unsafe) == 0.0  # -0.25 below it is not safe
    assert agent._safe(0.3, right_unsafe) == 0.3  # both neighbours safe
    # Nothing safe: the candidate that touches last.
    assert agent._safe(0.0, np.linspace(0.1, 0.9, 9)) == 1.0


def test_bad_input():
    avoidance = gym.make("facl_nav/ObstacleAvoidance-v1")
    with pytest.raises(ValueError, match="goal"):
        wrap_env(avoidance)
    with pytest.raises(ValueError, match="goal"):
        Oracle(avoidance)
    with pytest.raises(ValueError, match="frontal law"):
        Oracle(gym.make("facl_nav/GoalSeeking-v1"))
    with pytest.raises(TypeError, match="wrap_env"):
        Oracle(gym.make(FUSED))
    with pytest.raises(TypeError, match="facl-nav"):
        Oracle(gym.make("CartPole-v1"))
    with pytest.raises(TypeError, match="simulated facl-nav env"):
        PlannedPath(gym.make("CartPole-v1"))
    with pytest.raises(ValueError, match="lookahead_time"):
        wrap_env(gym.make(FUSED), lookahead_time=float("nan"))
    with pytest.raises(TypeError, match="unknown"):
        wrap_env(gym.make(FUSED), lookahead=1.0)
    env = wrap_env(gym.make(FUSED))
    agent = Oracle(env)
    with pytest.raises(ValueError, match="shape"):
        agent.predict(np.zeros(6))
    obs, _ = env.reset(seed=0)
    obs[0] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        agent.predict(obs)


def test_the_oracle_reaches_the_office_goal():
    envs = [wrap_env(gym.make(FUSED, scenario="office", max_episode_steps=1500))]
    (result,) = run_episodes(envs, batch_policy(Oracle(envs[0])), [100_000], goal_directed=True)
    assert result.outcome == "success"
    assert result.time_s < 90.0  # about 26 m at up to 0.35 m/s, doors included
