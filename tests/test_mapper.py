"""The sonar map and planner around a fused controller (facl_nav.agents.mapper)."""

import gymnasium as gym
import numpy as np
import pytest

import facl_nav  # noqa: F401
from facl_nav.agents import mapper
from facl_nav.agents.handwritten import get_handwritten
from facl_nav.agents.mapper import MappedRule, MapSupervisor, SonarMap, _astar, wrap_env
from facl_nav.agents.rule import ReactiveRule
from facl_nav.envs.pioneer import NUM_SONARS, SONAR_MAX_RANGE
from facl_nav.evaluation import batch_policy, run_episodes

FUSED = "facl_nav/FusedNavigation-v1"
INDOOR = "facl_nav/IndoorNavigation-v1"


def _value(grid: SonarMap, x: float, y: float) -> float:
    return float(grid.log_odds[grid.cell(x, y)])


def test_an_echo_marks_the_obstacle_and_clears_the_way_to_it():
    grid = SonarMap((0.0, 0.0))
    ranges = np.full(NUM_SONARS, SONAR_MAX_RANGE)
    ranges[3] = ranges[4] = 1.0  # the two front sonars (x 0.166 m, +-10 deg) echo at 1 m
    grid.update(np.zeros(3), ranges)
    assert _value(grid, 1.166, 0.0) == pytest.approx(mapper.L_OCCUPIED)
    assert _value(grid, 0.6, 0.0) == pytest.approx(mapper.L_FREE)
    assert _value(grid, 1.6, 0.0) == 0.0  # behind the echo: unknown
    # the side sonars see nothing within range: free out to FREE_RANGE_M, no echo
    assert _value(grid, 0.069, 3.0) == pytest.approx(mapper.L_FREE)
    assert _value(grid, 0.069, mapper.FREE_RANGE_M + 0.5) == 0.0  # beyond it: unknown
    assert (grid.log_odds > 0).sum() < 20  # only the front arc is evidence of an obstacle
    # the arc is only a guess: a cell another sonar saw through is not marked
    ranges[3] = 3.0  # the left front sonar now sees through where the right one echoes
    grid2 = SonarMap((0.0, 0.0))
    grid2.update(np.zeros(3), ranges)
    assert _value(grid2, 1.166, 0.05) <= 0.0


def test_driving_along_a_corridor_maps_both_walls_and_keeps_them():
    env = wrap_env(gym.make(FUSED, scenario="corridor"))
    obs, _ = env.reset(seed=0)
    grid = SonarMap((1.0, 3.0))
    for _ in range(60):  # about 2 m along the corridor, the walls 0.8 m to each side
        grid.update(env.unwrapped.pose, env.unwrapped.reading.sonar)
        obs, *_ = env.step(np.array([0.0], dtype=np.float32))
    x = float(env.unwrapped.pose[0])
    for wall_y in (2.2 - 0.05, 3.8 + 0.05):  # the wall surfaces' cells
        hits = [_value(grid, xs, wall_y) for xs in np.arange(1.5, x, 0.1)]
        assert np.mean(np.array(hits) >= mapper.L_CONFIDENT) > 0.9  # grazing rays spare them
    assert _value(grid, x - 0.5, 3.0) < 0.0  # where the robot drove: free
    cost = grid.costmap((0, grid.shape[0], 0, grid.shape[1]))
    assert np.isinf(cost[grid.cell(x - 0.5, 2.2)])
    assert np.isfinite(cost[grid.cell(x - 0.5, 3.0)])


def test_astar_goes_round_a_wall_without_cutting_corners():
    cost = np.zeros((5, 5))
    cost[1:4, 2] = np.inf  # a wall in the middle column, open at the top and bottom rows
    path = _astar(cost, 2 * 5 + 0, 2 * 5 + 4)
    cells = [(int(p) // 5, int(p) % 5) for p in path]
    assert cells[0] == (2, 0) and cells[-1] == (2, 4)
    assert all(np.isfinite(cost[c]) for c in cells)
    assert all(max(abs(a[0] - b[0]), abs(a[1] - b[1])) == 1 for a, b in zip(cells, cells[1:]))
    assert {c[0] for c in cells if c[1] == 2} <= {0, 4}  # it passes the wall's ends
    assert len(cells) == 7  # (2,0) (1,1) (0,2)... the cheapest: 2 diagonals each way, 2 straight
    cost[0, 2] = cost[4, 2] = np.inf
    assert len(_astar(cost, 10, 14)) == 0  # shut: no path


def test_the_controller_reads_the_carrot_along_the_path():
    seen = []

    class Recorder:
        def predict(self, observation, state=None, episode_start=None, deterministic=True):
            seen.append(np.array(observation, copy=True))
            return np.zeros((len(observation), 1), dtype=np.float32), state

    env = wrap_env(gym.make(FUSED, scenario="open_field"))
    obs, _ = env.reset(seed=0)
    agent = MapSupervisor(Recorder(), env)
    action, state = agent.predict(obs)
    assert action.shape == (1,)
    shown = seen[-1][0]
    assert shown.shape == (6,)  # the task's observation only
    # nothing mapped between robot and goal: the carrot lies on the straight line, one
    # lookahead away (the goal is 8.5 m off)
    assert obs[5] > 5.0
    assert shown[4] == pytest.approx(obs[4], abs=0.1)
    assert shown[5] == pytest.approx(mapper.LOOKAHEAD_M, abs=0.15)
    memories, _ = state
    assert memories[0].path is not None
    # a new episode forgets the map
    _, state2 = agent.predict(obs, state, episode_start=np.array([True]))
    assert state2[0][0] is not memories[0]


def test_the_supervisor_refuses_what_it_cannot_read():
    env = gym.make(FUSED)
    with pytest.raises(TypeError, match="wrap_env"):
        MapSupervisor(ReactiveRule(env), env)
    with pytest.raises(ValueError, match="fused"):
        MapSupervisor(ReactiveRule(env), wrap_env(gym.make("facl_nav/ObstacleAvoidance-v1")))
    wrapped = wrap_env(env)
    obs, _ = wrapped.reset(seed=0)
    with pytest.raises(ValueError, match="state"):
        MappedRule(wrapped).predict(obs, state=([None, None], None))


def test_the_mapped_rule_crosses_the_office_where_the_rule_alone_times_out():
    entry = get_handwritten("rule+map")
    envs = [entry.wrap(gym.make(INDOOR, scenario="office"))]
    agent = entry.build(envs[0])
    (result,) = run_episodes(envs, batch_policy(agent), [0], True)
    assert result.outcome == "success"
    plain = [gym.make(INDOOR, scenario="office")]
    (alone,) = run_episodes(plain, batch_policy(ReactiveRule(plain[0])), [0], True)
    assert alone.outcome == "timeout"


def test_the_plain_loop_keeps_the_map_as_the_loop_that_passes_the_state():
    """``action, _ = agent.predict(obs)`` with no state: the supervisor keeps the episode's
    map itself, and a reset (the robot and the goal jump) starts a new one."""

    def drive(agent, how):
        env = wrap_env(gym.make(INDOOR, scenario="office"))
        actions, state = [], None
        for seed in (0, 1):
            obs, _ = env.reset(seed=seed)
            for step in range(150):
                if how == "plain":
                    action, _ = agent.predict(obs)
                elif how == "state":
                    action, state = agent.predict(obs, state, episode_start=[step == 0])
                else:  # every call a batch of one and no state: a new map each step
                    action = agent.predict(obs[None, :])[0][0]
                actions.append(np.array(action))
                obs, *_ = env.step(action)
        return actions

    agent = MappedRule(wrap_env(gym.make(INDOOR)))
    with_state = drive(agent, "state")
    agent.reset_state()  # the first call above had no state: it was kept, at the same start
    plain = drive(agent, "plain")
    assert all(np.array_equal(a, b) for a, b in zip(plain, with_state))
    assert agent._plain.state[0][0].map.log_odds.any()  # the second episode's map
    agent.reset_state()
    assert agent._plain.state is None
    forgetful = drive(agent, "forgetful")  # the map matters on this drive
    assert not all(np.array_equal(a, b) for a, b in zip(forgetful, with_state))
