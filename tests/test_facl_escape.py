"""The escape greedy readout: the commitment with a Bug-like escape from concave obstacles."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import facl_nav  # noqa: F401  (registers the env ids)
from facl_nav.agents.commitment import (
    ESCAPE_FRONT_M,
    ESCAPE_GIVE_UP_M,
    ESCAPE_LEAVE_M,
    escape_bearing,
    escape_goes_on,
    escape_starts,
)
from facl_nav.agents.facl import FACL

FUSED = "facl_nav/FusedNavigation-v1"


def test_an_escape_lasts_while_the_goal_is_not_much_nearer_nor_farther_than_at_the_hit() -> None:
    assert (ESCAPE_LEAVE_M, ESCAPE_GIVE_UP_M, ESCAPE_FRONT_M) == (0.3, 3.0, 0.5)
    assert escape_goes_on(2.3, 1.0, 2.5) == 1.0  # 0.2 m nearer: on
    assert escape_goes_on(2.2, -1.0, 2.5) == -1.0  # exactly 0.3 m nearer: still on
    assert escape_goes_on(2.19, -1.0, 2.5) == 0.0  # past the leave margin: over
    assert escape_goes_on(5.5, 1.0, 2.5) == 1.0  # exactly 3 m farther: still on
    assert escape_goes_on(5.51, 1.0, 2.5) == 0.0  # gave up
    assert escape_goes_on(1.0, 0.0, 2.5) == 0.0  # no escape stays none


def test_the_rules_read_the_goal_on_the_obstacles_side_and_an_escape_needs_the_goal_ahead() -> None:
    assert escape_bearing(1.0) == pytest.approx(-math.pi / 2)  # turned left: wall on the right
    assert escape_bearing(-1.0) == pytest.approx(math.pi / 2)
    ahead, wall = math.radians(29.9), (0.3, 0.49)
    assert escape_starts(0.0, 1.0, wall, ahead) and escape_starts(0.0, -1.0, wall, -ahead)
    assert not escape_starts(0.0, 1.0, wall, math.radians(30.1))  # the goal off to the side
    assert not escape_starts(0.0, 1.0, (0.3, 0.5), ahead)  # a corner: one front group open
    assert not escape_starts(1.0, 1.0, wall, 0.0)  # the direction was already held
    assert not escape_starts(0.0, 0.0, wall, 0.0)  # the front is open


def _obs(front: float, goal_angle: float, goal_m: float) -> np.ndarray:
    """A fused observation: sides 1.2 and 1.0 m, both fronts at ``front``."""
    return np.array([1.2, front, front, 1.0, goal_angle, goal_m], dtype=np.float32)


def _agents() -> tuple[FACL, FACL]:
    """An escape agent and a weighted-sum one with the same random rule qualities."""
    agent = FACL(gym.make(FUSED), seed=0, greedy_readout="escape")
    agent.arrays.q[:] = np.random.default_rng(3).normal(size=agent.arrays.q.shape)
    weighted = FACL(gym.make(FUSED), seed=0, greedy_readout="weighted")
    weighted.arrays.q[:] = agent.arrays.q
    return agent, weighted


def test_facl_predict_escapes_along_the_obstacle_and_ends_the_escape_past_it() -> None:
    agent, weighted = _agents()
    # the front closes with the goal 10 deg left, 3 m away: an escape starts
    obs = _obs(0.3, math.radians(10), 3.0)
    action, state = agent.predict(obs[None], deterministic=True)
    held = state[0, 0]
    assert held in (-1.0, 1.0)
    np.testing.assert_array_equal(state, [[held, held, 3.0]])
    assert action[0, 0] == pytest.approx(held)  # the largest turn, the commitment's way
    # the front opens: the rules read the goal at 90 deg on the obstacle's side, as long as
    # the goal is neither 0.3 m nearer nor 3 m farther than at the hit
    for goal_m in (3.5, 2.71, 6.0):
        obs = _obs(1.5, math.radians(10), goal_m)
        seen = obs.copy()
        seen[4] = -held * math.pi / 2
        action, state = agent.predict(obs[None], state, [False], deterministic=True)
        np.testing.assert_allclose(action, weighted.predict(seen[None], deterministic=True)[0])
        np.testing.assert_array_equal(state, [[0.0, held, 3.0]])  # the front is open
    # 0.3 m nearer than at the hit: over, the rules read the real bearing again
    obs = _obs(1.5, math.radians(10), 2.69)
    action, state = agent.predict(obs[None], state, [False], deterministic=True)
    np.testing.assert_allclose(action, weighted.predict(obs[None], deterministic=True)[0])
    np.testing.assert_array_equal(state[0, 1:], [0.0, 3.0])
    # closed again during an escape: the largest turn the escape's way, whatever the rules
    _, state = agent.predict(_obs(1.5, 0.1, 3.0)[None], [[0.0, -held, 3.0]], [False], True)
    action, state = agent.predict(_obs(0.3, 0.1, 3.0)[None], state, [False], True)
    assert action[0, 0] == pytest.approx(-held)
    np.testing.assert_array_equal(state, [[-held, -held, 3.0]])


def test_a_front_closing_with_the_goal_aside_is_the_commitment_alone_and_a_start_forgets() -> None:
    agent, weighted = _agents()
    committed = FACL(gym.make(FUSED), seed=0, greedy_readout="committed")
    committed.arrays.q[:] = agent.arrays.q
    corner = _obs(0.3, 0.1, 3.0)
    corner[1] = 0.8  # one front group open: a corner, no escape
    obs = np.stack([_obs(0.3, math.radians(60), 3.0), _obs(1.5, 0.2, 3.0), corner])
    action, state = agent.predict(obs, deterministic=True)
    c_action, c_state = committed.predict(obs, deterministic=True)
    np.testing.assert_allclose(action, c_action)
    np.testing.assert_array_equal(state[:, 0], c_state)
    np.testing.assert_array_equal(state[:, 1], [0.0, 0.0, 0.0])  # the goal aside; a corner
    assert c_state[2] != 0.0  # the commitment itself turns at the corner
    escaping = np.array([[1.0, 1.0, 3.0], [-1.0, -1.0, 2.0], [1.0, 1.0, 1.0]])
    _, state = agent.predict(obs, escaping, [True, True, True], deterministic=True)
    np.testing.assert_array_equal(state, np.column_stack([c_state, np.zeros(3), np.zeros(3)]))


def test_the_escape_readouts_state_is_refused_in_any_other_shape() -> None:
    agent, _ = _agents()
    obs = np.stack([_obs(1.5, 0.2, 3.0)] * 2)
    for bad in (np.zeros(2), np.zeros((2, 2)), [[0, 0.5, 1.0]] * 2, [[0, 0, -1.0]] * 2,
                [[0, 0, np.nan]] * 2, "kept"):  # fmt: skip
        with pytest.raises(ValueError, match="escape readout's state .* three numbers"):
            agent.predict(obs, state=bad, deterministic=True)
