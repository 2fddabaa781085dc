"""Bug2's memory around a fused controller (facl_nav.agents.supervisor)."""

import math

import gymnasium as gym
import numpy as np
import pytest

import facl_nav  # noqa: F401
from facl_nav.agents import supervisor as sup
from facl_nav.agents.rule import ReactiveRule
from facl_nav.agents.supervisor import BugSupervisor

FUSED = "facl_nav/FusedNavigation-v1"


class Recorder:
    """A controller that drives straight on and keeps every row it was shown."""

    def __init__(self, rotation=0.0):
        self.seen, self.rotation = [], rotation

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        self.seen.append(np.array(observation, copy=True))
        return np.full((len(observation), 1), self.rotation, dtype=np.float32), state


def _obs(groups=(5, 5, 5, 5), theta=0.0, rho=5.0):
    return np.array([*groups, theta, rho], dtype=np.float32)


@pytest.fixture
def env():
    return gym.make(FUSED)


def test_an_open_way_leaves_the_observation_alone(env):
    rec = Recorder()
    agent = BugSupervisor(rec, env)
    action, state = agent.predict(_obs(theta=0.3))
    assert np.array_equal(rec.seen[-1][0], _obs(theta=0.3))
    rows, _ = state
    assert rows[0, sup._MODE] == sup.GO
    # the robot at the origin of the goal frame is 5 m behind the goal, heading it
    assert (rows[0, sup._SX], rows[0, sup._SY]) == pytest.approx(
        (-5 * math.cos(0.3), -5 * math.sin(0.3))
    )


def test_a_wall_across_the_way_starts_following_with_the_goal_at_the_wall_side(env):
    rec = Recorder()
    agent = BugSupervisor(rec, env)
    _, state = agent.predict(_obs())
    # a wall ahead, nearer on the right: the robot turns left and keeps it on its right
    _, state = agent.predict(_obs(groups=(0.6, 0.5, 0.6, 1.5), rho=4.0), state, [False])
    rows, _ = state
    assert rows[0, sup._MODE] == sup.FOLLOW and rows[0, sup._SIDE] == 1.0
    assert rows[0, sup._HIT_D] == pytest.approx(4.0)
    assert rec.seen[-1][0, 4] == pytest.approx(-math.radians(sup.FOLLOW_SIDE_DEG))
    # an inner corner while following: away from the wall at the top rate, whatever the
    # controller says
    action, state = agent.predict(_obs(groups=(0.5, 0.4, 0.4, 2.0), rho=4.0), state, [False])
    assert action[0] == pytest.approx(1.0)


def test_a_goal_nearer_than_the_wall_is_no_hit(env):
    agent = BugSupervisor(Recorder(), env)
    _, state = agent.predict(_obs())
    _, state = agent.predict(_obs(groups=(0.6, 0.5, 0.6, 1.5), rho=0.4), state, [False])
    assert state[0][0, sup._MODE] == sup.GO


def test_the_m_line_nearer_the_goal_than_the_hit_point_leaves():
    env = gym.make(FUSED)
    agent = BugSupervisor(Recorder(), env)
    s = np.zeros(sup.STATE_WIDTH)
    s[sup._STARTED], s[sup._SX], s[sup._SY] = 1.0, -6.0, 0.0  # the m-line: the x axis
    s[sup._MODE], s[sup._HIT_D], s[sup._SIDE] = sup.FOLLOW, 4.0, 1.0
    s[sup._HX], s[sup._HY] = -4.0, 0.0
    # off the m-line (1 m to the left of it), nearer: keep following
    off = _obs(theta=math.atan2(-1.0, 3.0), rho=math.hypot(3, 1))
    agent._supervise(off, s)
    assert s[sup._MODE] == sup.FOLLOW
    # on the m-line 1 m nearer than the hit point, the way free: leave
    on = _obs(theta=0.0, rho=3.0)
    agent._supervise(on, s)
    assert s[sup._MODE] == sup.GO
    # on the m-line but the wall in the goal's way: keep following
    s[sup._MODE] = sup.FOLLOW
    agent._supervise(_obs(groups=(5, 0.6, 0.6, 5), theta=0.0, rho=3.0), s)
    assert s[sup._MODE] == sup.FOLLOW


def test_the_heading_is_dead_reckoned_from_the_commanded_turns(env):
    agent = BugSupervisor(Recorder(rotation=0.5), env)  # 10 deg/s on the v1 action
    state = None
    for _ in range(9):
        _, state = agent.predict(_obs(), state, None if state is None else [False])
    assert state[0][0, sup._PHI] == pytest.approx(math.radians(10.0) * 0.1 * 9)


def test_rows_are_independent_and_an_episode_start_clears_one(env):
    agent = BugSupervisor(Recorder(), env)
    batch = np.stack([_obs(), _obs()])
    _, state = agent.predict(batch)
    hit = np.stack([_obs(groups=(0.6, 0.5, 0.6, 1.5), rho=4.0), _obs()])
    _, state = agent.predict(hit, state, [False, False])
    assert list(state[0][:, sup._MODE]) == [sup.FOLLOW, sup.GO]
    _, state = agent.predict(batch, state, [True, False])
    assert state[0][0, sup._MODE] == sup.GO and state[0][0, sup._STARTED] == 1.0


def test_bad_input_is_refused_with_what_is_allowed(env):
    with pytest.raises(ValueError, match="goal and sonar groups"):
        BugSupervisor(Recorder(), gym.make("facl_nav/ObstacleAvoidance-v1"))
    with pytest.raises(ValueError, match="continuous rotation action"):
        BugSupervisor(Recorder(), gym.make(FUSED, action_type="discrete"))
    with pytest.raises(TypeError, match="SB3 predict"):
        BugSupervisor(object(), env)
    agent = BugSupervisor(Recorder(), env)
    with pytest.raises(ValueError, match="pair predict returned"):
        agent.predict(_obs(), state=np.zeros(3))
    with pytest.raises(ValueError, match=r"shape \(1, 11\)"):
        agent.predict(_obs(), state=(np.zeros((2, sup.STATE_WIDTH)), None))


def test_the_rule_with_the_memory_leaves_the_u_that_traps_the_rule():
    from facl_nav.evaluation import batch_policy, run_episodes

    env = gym.make(FUSED, scenario="u_dead_end", max_episode_steps=1000)
    alone = run_episodes([env], batch_policy(ReactiveRule(env)), [0], True)[0]
    memory = BugSupervisor(ReactiveRule(env), env)
    with_it = run_episodes([env], batch_policy(memory), [0], True)[0]
    assert alone.outcome == "timeout"
    # out of the U: the path leaves its mouth (x < 4) and ends past its bottom (x > 6.8)
    poses = env.unwrapped.poses
    assert poses[:, 0].max() > 6.8 or with_it.outcome == "success"
