"""Bug2: its mode switches on hand-made observations, its state, its bad input, its drives."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import facl_nav  # noqa: F401
from facl_nav.agents import bug2 as B
from facl_nav.agents.bug2 import Bug2, wrap_env
from facl_nav.agents.rule import ReactiveRule
from facl_nav.envs.wrappers import PoseObservation
from facl_nav.evaluation import batch_policy, run_episodes, summarize

CLEAR = 5.0


def _obs(groups, theta_deg, rho, pose):
    """A fused observation with the pose appended (what ``wrap_env(env)`` returns)."""
    return np.array([*groups, math.radians(theta_deg), rho, *pose], dtype=np.float32)


@pytest.fixture(scope="module")
def env():
    return wrap_env(gym.make("facl_nav/FusedNavigation-v1"))


@pytest.fixture(scope="module")
def bug2(env):
    return Bug2(env)


def _following(bug2, side=-1.0):
    """The state after a hit at (2, 0) facing a goal at (7, 0) from a start at (0, 0)."""
    _, st = bug2.predict(_obs([CLEAR] * 4, 0.0, 7.0, (0.0, 0.0, 0.0)))
    _, st = bug2.predict(_obs([2.0, 0.4, 0.48, 2.0], 0.0, 5.0, (2.0, 0.0, 0.0)), st)
    assert st[0, B._MODE] == B.MODE_FOLLOW and st[0, B._SIDE] == side
    return st


def test_wrap_env_appends_the_pose(env):
    assert isinstance(env, PoseObservation)
    obs, info = env.reset(seed=0)
    assert obs.shape == (9,) and np.allclose(obs[-3:], info["pose"])


def test_the_first_step_draws_the_m_line_and_steers_at_the_goal(bug2):
    action, st = bug2.predict(_obs([CLEAR] * 4, 10.0, 4.0, (1.0, 2.0, math.pi / 2)))
    assert action.shape == (1,) and action[0] == pytest.approx(0.5)  # 10 deg/s of 20
    assert st.shape == (1, B.STATE_WIDTH) and st[0, B._MODE] == B.MODE_GO
    heading = math.pi / 2 + math.radians(10.0)
    assert st[0, [B._SX, B._SY]] == pytest.approx([1.0, 2.0])
    goal = [1.0 + 4.0 * math.cos(heading), 2.0 + 4.0 * math.sin(heading)]
    assert st[0, [B._GX, B._GY]] == pytest.approx(goal, abs=1e-5)


def test_an_obstacle_ahead_is_a_hit(bug2):
    st = _following(bug2)  # nearer on the right: turn left, the wall on the right
    assert st[0, [B._HX, B._HY]] == pytest.approx([2.0, 0.0])
    assert st[0, B._HIT_D] == pytest.approx(5.0) and st[0, B._HITS] == 1
    action, _ = bug2.predict(_obs([2.0, 0.4, 0.48, 2.0], 0.0, 5.0, (2.0, 0.0, 0.0)), st)
    assert action[0] == 1.0  # front blocked: away from the wall at the top rate
    # nearer on the left: the mirror image
    _, st = bug2.predict(_obs([2.0, 0.48, 0.4, 2.0], 0.0, 5.0, (0.0, 0.0, 0.0)))
    assert st[0, B._MODE] == B.MODE_FOLLOW and st[0, B._SIDE] == 1.0


def test_the_side_rule_and_fixed_sides(env, bug2):
    assert bug2.choose_side([1.0, 0.5, 0.9, 1.0], 0.0) == -1.0  # right nearer: wall right
    assert bug2.choose_side([1.0, 0.9, 0.5, 1.0], 0.0) == 1.0
    assert bug2.choose_side([1.0, 0.5, 0.5, 1.0], -0.2) == 1.0  # tie: towards the goal
    assert bug2.choose_side([1.0, 0.5, 0.5, 1.0], 0.2) == -1.0
    assert Bug2(env, turn="left").choose_side([1.0, 0.9, 0.5, 1.0], 0.0) == -1.0
    assert Bug2(env, turn="right").choose_side([1.0, 0.5, 0.9, 1.0], 0.0) == 1.0


def test_only_an_obstacle_in_the_way_is_a_hit(bug2):
    # the goal in view, nearer than the wall ahead: steer at it
    action, st = bug2.predict(_obs([2.0, 0.4, 0.48, 2.0], 5.0, 0.2, (0.0, 0.0, 0.0)))
    assert st[0, B._MODE] == B.MODE_GO and action[0] == pytest.approx(0.25)
    # the goal far to the left (still turning from the start): turn to it, no hit
    action, st = bug2.predict(_obs([2.0, 0.4, 0.48, 2.0], 120.0, 4.0, (0.0, 0.0, 0.0)))
    assert st[0, B._MODE] == B.MODE_GO and action[0] == 1.0
    # an obstacle on the right front, the goal on the open left front: turn to it, no hit
    action, st = bug2.predict(_obs([2.0, 0.4, 2.0, 2.0], 30.0, 4.0, (0.0, 0.0, 0.0)))
    assert st[0, B._MODE] == B.MODE_GO and action[0] == 1.0


def test_the_orbit_guard(bug2):
    """A goal abeam inside the top-rate turning circle (1 m at full speed) is circled for
    ever by a turn at it: the robot drives on until it can reach it by turning."""
    action, _ = bug2.predict(_obs([CLEAR] * 4, 90.0, 0.8, (0.0, 0.0, 0.0)))
    assert action[0] == 0.0
    action, _ = bug2.predict(_obs([CLEAR] * 4, 90.0, 3.0, (0.0, 0.0, 0.0)))
    assert action[0] == 1.0
    action, _ = bug2.predict(_obs([CLEAR] * 4, 170.0, 0.8, (0.0, 0.0, 0.0)))
    assert action[0] == 1.0  # behind: the circle reaches it


def test_the_wall_law(bug2):
    st = _following(bug2)  # the wall on the right, set at 0.5 m
    far = _obs([0.7, 0.6, 1.5, CLEAR], 90.0, 5.0, (2.3, 0.5, 0.0))
    action, st = bug2.predict(far, st)
    assert st[0, B._MODE] == B.MODE_FOLLOW and action[0] < 0.0  # too far: towards it
    near = _obs([0.4, 0.6, 1.5, CLEAR], 90.0, 5.0, (2.3, 0.5, 0.0))
    assert bug2.predict(near, st)[0][0] > 0.0  # too close: away
    lost = _obs([CLEAR, CLEAR, CLEAR, CLEAR], 90.0, 5.0, (2.3, 0.5, 0.0))
    assert bug2.predict(lost, st)[0][0] == -1.0  # lost: round the corner at the top rate


def test_a_door_on_the_wall_side_is_turned_into(bug2):
    st = _following(bug2)
    along = _obs([0.5, 0.6, 1.5, CLEAR], 90.0, 5.0, (2.3, 0.5, 0.0))
    _, st = bug2.predict(along, st)
    door = _obs([0.5, 1.4, 1.5, CLEAR], 90.0, 5.0, (2.3, 0.5, 0.0))  # the front ray passed a jamb
    action, st = bug2.predict(door, st)
    assert action[0] == -1.0 and st[0, B._TURN_IN] > 0.0  # towards the wall, committed


def test_meeting_the_m_line_nearer_the_goal_leaves(bug2):
    st = _following(bug2)
    # off the m-line: keep following
    _, st = bug2.predict(_obs([0.5, 1.5, 1.5, CLEAR], -20.6, 4.27, (3.0, 1.5, 0.0)), st)
    assert st[0, B._MODE] == B.MODE_FOLLOW and st[0, B._AWAY] == 1.0
    # back on the m-line 1 m past the hit point, the goal 1 m nearer, the way free: leave
    row = _obs([0.5, 2.0, 2.0, CLEAR], -20.0, 4.0, (3.0, 0.05, 0.35))
    action, left = bug2.predict(row, st)
    assert left[0, B._MODE] == B.MODE_GO and action[0] == pytest.approx(-1.0)
    # the same point no nearer the goal than the hit point: no leave
    farther = row.copy()
    farther[5] = 5.1
    _, kept = bug2.predict(farther, st)
    assert kept[0, B._MODE] == B.MODE_FOLLOW
    # the way to the goal blocked: no leave
    blocked = row.copy()
    blocked[1] = 0.7
    _, kept = bug2.predict(blocked, st)
    assert kept[0, B._MODE] == B.MODE_FOLLOW


def test_the_loop_guard_drives_at_the_goal_and_switches_side(bug2):
    st = _following(bug2)
    st[0, B._NET_TURN] = math.radians(B.LOOP_TURN_DEG) + 0.1
    _, st = bug2.predict(_obs([0.5, 1.5, 1.5, CLEAR], -60.0, 6.0, (1.0, 1.5, 0.0)), st)
    assert st[0, B._MODE] == B.MODE_GO and st[0, B._NEXT_SIDE] == 1.0 and st[0, B._LOOPS] == 1
    # the next hit follows the other side whatever the side rule says
    _, st = bug2.predict(_obs([2.0, 0.4, 0.48, 2.0], 0.0, 6.0, (1.0, 1.5, 0.0)), st)
    assert st[0, B._MODE] == B.MODE_FOLLOW and st[0, B._SIDE] == 1.0
    assert st[0, B._NEXT_SIDE] == 0.0


def test_episode_start_resets_a_row_and_rows_are_independent(bug2):
    st = _following(bug2)
    row = _obs([CLEAR] * 4, 0.0, 3.0, (5.0, 5.0, 0.0))
    _, fresh = bug2.predict(row, st, episode_start=[True])
    assert fresh[0, B._MODE] == B.MODE_GO and fresh[0, B._HITS] == 0
    assert fresh[0, [B._SX, B._SY, B._GX, B._GY]] == pytest.approx([5.0, 5.0, 8.0, 5.0])
    assert st[0, B._MODE] == B.MODE_FOLLOW  # the state given is not changed
    # a batch: each row as it would be alone, whatever the others are
    other = _obs([0.5, 1.5, 1.5, CLEAR], -60.0, 3.5, (3.0, 1.5, 0.0))
    both = np.stack([other, row])
    states = np.concatenate([st, bug2.initial_state(1)])
    actions, out = bug2.predict(both, states, episode_start=np.array([False, True]))
    alone0, st0 = bug2.predict(other, st)
    alone1, st1 = bug2.predict(row, None)
    assert actions.shape == (2, 1) and out.shape == (2, B.STATE_WIDTH)
    assert actions[0] == pytest.approx(alone0) and actions[1] == pytest.approx(alone1)
    assert out[0] == pytest.approx(st0[0]) and out[1] == pytest.approx(st1[0])


def test_bad_input(env, bug2):
    with pytest.raises(TypeError, match="facl-nav env"):
        Bug2(gym.make("CartPole-v1"))
    for env_id in ("facl_nav/GoalSeeking-v1", "facl_nav/ObstacleAvoidance-v1"):
        with pytest.raises(ValueError, match="goal and sonar"):
            Bug2(gym.make(env_id))
    with pytest.raises(ValueError, match="continuous"):
        Bug2(gym.make("facl_nav/FusedNavigation-v1", action_type="discrete"))
    with pytest.raises(ValueError, match="turn must be one of"):
        Bug2(env, turn="sideways")
    with pytest.raises(TypeError, match="unknown Bug2 parameters"):
        Bug2(env, wall_distance=0.5)
    bad = (("wall_m", -0.5), ("kp", math.nan), ("front_hit_m", "0.6"),
           ("hit_bearing_deg", 200.0), ("lookahead_m", 0.0), ("kd", True))  # fmt: skip
    for name, value in bad:
        with pytest.raises(ValueError, match=name):
            Bug2(env, **{name: value})
    with pytest.raises(ValueError, match="return_m"):
        Bug2(env, return_m=2.0, away_m=1.0)
    with pytest.raises(ValueError, match="wrap the env"):
        bug2.predict(np.zeros(6))  # the fused observation without the pose
    row = _obs([CLEAR] * 4, 0.0, 3.0, (0.0, 0.0, 0.0))
    with pytest.raises(ValueError, match="NaN"):
        bug2.predict(np.full(9, np.nan))
    for state in (np.zeros((2, B.STATE_WIDTH)), np.zeros(3), "s", np.full((1, B.STATE_WIDTH), 7.0)):
        with pytest.raises(ValueError, match="state"):
            bug2.predict(row, state)
    with pytest.raises(ValueError, match="episode_start"):
        bug2.predict(np.stack([row] * 3), None, episode_start=[True, False])


def test_bug2_leaves_the_u_dead_end_where_the_rule_stays():
    """The U's bottom faces the goal: the reactive rule turns about inside it until the time
    limit; Bug2 follows the U out and round to the goal, without touching it."""
    seeds = [0, 1]
    envs = [wrap_env(gym.make("facl_nav/FusedNavigation-v1", scenario="u_dead_end")) for _ in seeds]
    metrics = summarize(run_episodes(envs, batch_policy(Bug2(envs[0])), seeds, True), True)
    assert metrics["success_rate"] == 1.0 and metrics["collision_rate"] == 0.0
    plain = [gym.make("facl_nav/FusedNavigation-v1", scenario="u_dead_end")]
    rule = summarize(run_episodes(plain, batch_policy(ReactiveRule(plain[0])), [0], True), True)
    assert rule["success_rate"] == 0.0


def test_bug2_follows_a_wall_through_a_door():
    """The goal behind a wall whose only door, 0.8 m wide, is 0.8 m off the m-line: Bug2
    follows the wall, turns into the door, and drives at the goal once it is in view.
    Without the door manoeuvre it drives past the door (the side group never loses the
    wall over it) and round the room until the time limit."""
    wall = 0.1
    scenario = {
        "bounds": [0, 0, 8, 6],
        "obstacles": [
            [[4, 0], [4 + wall, 0], [4 + wall, 3.4], [4, 3.4]],
            [[4, 4.2], [4 + wall, 4.2], [4 + wall, 6], [4, 6]],
        ],  # fmt: skip
        "start": [1.5, 2.6, 0.0],
        "goal": [6.5, 2.6],
    }
    envs = [wrap_env(gym.make("facl_nav/FusedNavigation-v1", scenario=scenario)) for _ in range(2)]
    for agent, reached in ((Bug2(envs[0]), True), (Bug2(envs[0], turn_in_deg=0.0), False)):
        (episode,) = run_episodes(envs[:1], batch_policy(agent), [0], True)
        assert (episode.outcome == "success") is reached, (agent, episode)


def test_the_plain_loop_keeps_bug2_s_state_as_the_loop_that_passes_it():
    """``action, _ = bug2.predict(obs)`` with no state: Bug2 keeps its m-line and mode
    itself, and a reset (the robot and the goal jump) starts afresh."""

    def drive(agent, how):
        env = wrap_env(gym.make("facl_nav/FusedNavigation-v1", scenario="u_dead_end"))
        actions, state = [], None
        for seed in (0, 1):
            obs, _ = env.reset(seed=seed)
            for step in range(200):
                if how == "plain":
                    action, _ = agent.predict(obs)
                elif how == "state":
                    action, state = agent.predict(obs, state, episode_start=[step == 0])
                else:  # every call a batch of one and no state
                    action = agent.predict(obs[None, :])[0][0]
                actions.append(np.array(action))
                obs, _, terminated, truncated, _ = env.step(action)
                if terminated or truncated:
                    break
        return actions

    agent = Bug2(wrap_env(gym.make("facl_nav/FusedNavigation-v1")))
    with_state = drive(agent, "state")
    agent.reset_state()  # the first call above had no state: it was kept, at the same start
    plain = drive(agent, "plain")
    assert len(plain) == len(with_state)
    assert all(np.array_equal(a, b) for a, b in zip(plain, with_state))
    forgetful = drive(agent, "forgetful")
    assert len(forgetful) != len(with_state) or not all(
        np.array_equal(a, b) for a, b in zip(forgetful, with_state)
    )
