"""The committed greedy readout: a turn direction held while the front is closed."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import facl_nav  # noqa: F401  (registers the env ids)
from facl_nav.agents.commitment import COMMIT_FRONT_M, committed_turn
from facl_nav.agents.facl import FACL, FACLParams
from facl_nav.evaluation import AgentPolicy, batch_policy, run_episodes

FUSED = "facl_nav/FusedNavigation-v1"


def _turn(rot: float, front: float, goal: float | None, held: float) -> tuple[float, float]:
    return committed_turn(rot, front, goal, held, 0.4, 10.0, 20.0)


def test_an_open_front_passes_the_readout_through_and_holds_nothing() -> None:
    assert _turn(3.0, 0.4, 0.5, 1.0) == (3.0, 0.0)  # at the distance: open
    assert _turn(-17.5, 2.0, None, -1.0) == (-17.5, 0.0)


def test_a_closing_front_takes_the_readouts_turn_or_else_the_goals_side() -> None:
    assert _turn(12.0, 0.39, -1.0, 0.0) == (20.0, 1.0)  # the readout turns left: left
    assert _turn(-10.0, 0.3, 1.0, 0.0) == (-20.0, -1.0)  # the smallest turn still counts
    assert _turn(9.9, 0.3, -0.2, 0.0) == (-20.0, -1.0)  # under it: the goal's side (right)
    assert _turn(0.0, 0.3, 0.2, 0.0) == (20.0, 1.0)
    assert _turn(0.0, 0.3, 0.0, 0.0) == (20.0, 1.0)  # a tie: left
    assert _turn(0.0, 0.3, None, 0.0) == (20.0, 1.0)  # no goal, no sides: left
    # no goal: away from the nearer side (right, left readings in m), whatever the rules
    # elect; left on a tie
    assert committed_turn(0.0, 0.3, None, 0.0, 0.4, 10.0, 20.0, (0.5, 0.9)) == (20.0, 1.0)
    assert committed_turn(5.0, 0.3, None, 0.0, 0.4, 10.0, 20.0, (0.9, 0.5)) == (-20.0, -1.0)
    assert committed_turn(0.0, 0.3, None, 0.0, 0.4, 10.0, 20.0, (0.7, 0.7)) == (20.0, 1.0)
    assert committed_turn(10.0, 0.3, None, 0.0, 0.4, 10.0, 20.0, (0.9, 0.5)) == (-20.0, -1.0)
    assert committed_turn(-20.0, 0.3, None, 0.0, 0.4, 10.0, 20.0, (0.5, 0.9)) == (20.0, 1.0)


def test_a_closed_front_keeps_the_held_turn_whatever_the_rules_elect() -> None:
    assert _turn(-20.0, 0.26, 1.0, 1.0) == (20.0, 1.0)
    assert _turn(20.0, 0.26, 1.0, -1.0) == (-20.0, -1.0)
    # a hold of the weighted sum (4): opposite turns cancelled into no turn
    rot, held = 0.0, 0.0
    for front in (0.5, 0.38, 0.3, 0.3, 0.35, 0.41):
        out, held = _turn(rot, front, math.radians(16), held)
        rot = -out  # the rules now elect the other way
    assert held == 0.0 and out == pytest.approx(-20.0)  # open again: the readout's own


def _boxed_obs(front: float, goal_angle: float) -> np.ndarray:
    """A fused observation: sides 0.35 and 0.3 m, both fronts at ``front``, goal 2 m."""
    return np.array([0.35, front, front, 0.3, goal_angle, 2.0], dtype=np.float32)


def test_facl_predict_holds_the_turn_across_calls_and_forgets_it_at_an_episode_start() -> None:
    agent = FACL(gym.make(FUSED), seed=0, greedy_readout="committed")
    agent.arrays.q[:] = 0.0
    agent.arrays.q[:, 0] = 1.0  # every rule elects -20 deg/s (the first candidate): right
    weighted = FACL(gym.make(FUSED), seed=0, greedy_readout="weighted")
    weighted.arrays.q[:] = agent.arrays.q
    obs = np.stack([_boxed_obs(0.3, 0.3), _boxed_obs(1.5, 0.3)])
    action, state = agent.predict(obs, deterministic=True)
    np.testing.assert_array_equal(state, [-1.0, 0.0])  # closed: held right; open: none
    np.testing.assert_allclose(action, weighted.predict(obs, deterministic=True)[0])
    agent.arrays.q[:, 0], agent.arrays.q[:, -1] = 0.0, 1.0  # now every rule elects +20: left
    action, state = agent.predict(
        obs, state=state, episode_start=[False, False], deterministic=True
    )
    np.testing.assert_allclose(action[:, 0], [-1.0, 1.0])  # row 0 still turns right
    np.testing.assert_array_equal(state, [-1.0, 0.0])
    action, state = agent.predict(obs, state=state, episode_start=[True, False], deterministic=True)
    np.testing.assert_allclose(action[:, 0], [1.0, 1.0])  # a new episode: the rules' turn
    np.testing.assert_array_equal(state, [1.0, 0.0])
    # exploration and the other readouts pass the state through untouched
    assert agent.predict(obs, state="kept", deterministic=False)[1] == "kept"
    assert weighted.predict(obs, state="kept", deterministic=True)[1] == "kept"
    with pytest.raises(ValueError, match="one direction .* per observation row"):
        agent.predict(obs, state=np.zeros(3), deterministic=True)
    for bad in (np.array([0.5, 0.0]), "kept", [None, 1]):
        with pytest.raises(ValueError, match="one direction"):
            agent.predict(obs, state=bad, deterministic=True)


@pytest.mark.parametrize(
    ("env_id", "readout", "same_as", "seed", "steps", "episodes"),
    [
        # no sonar groups: the committed readout is the weighted sum (and keeps no state)
        ("facl_nav/GoalSeeking-v1", "committed", "weighted", 2, 500, 5),
        # no goal: the escape readout is the committed one
        ("facl_nav/ObstacleAvoidance-v1", "escape", "committed", 1, 300, 4),
    ],
)
def test_a_readout_without_what_it_needs_is_the_simpler_one(
    env_id: str, readout: str, same_as: str, seed: int, steps: int, episodes: int
) -> None:
    agent = FACL(gym.make(env_id), seed=seed, greedy_readout=readout).learn(steps)
    simpler = FACL(gym.make(env_id), seed=seed, greedy_readout=same_as).learn(steps)
    obs = np.stack([gym.make(env_id).reset(seed=k)[0] for k in range(episodes)])
    a, state = agent.predict(obs, deterministic=True)
    b, simpler_state = simpler.predict(obs, deterministic=True)
    np.testing.assert_array_equal(a, b)
    if same_as == "weighted":
        assert state is None
    else:
        np.testing.assert_array_equal(state, simpler_state)


def test_the_readout_and_its_distance_are_parameters_a_saved_model_keeps(tmp_path) -> None:
    agent = FACL(gym.make(FUSED), seed=1, greedy_readout="committed", commit_front_m=0.5)
    path = agent.save(tmp_path / "m.npz")
    params = FACL.load(path).params
    assert (params.greedy_readout, params.commit_front_m) == ("committed", 0.5)
    assert FACLParams().commit_front_m == COMMIT_FRONT_M
    for bad in (0.0, -1.0, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="commit_front_m must be a finite number > 0"):
            FACLParams(commit_front_m=bad)


class _CountingAgent:
    """A stateful agent: it turns left on its first step, then by its state: -1 per step."""

    def __init__(self) -> None:
        self.calls: list[tuple[int, list[bool]]] = []

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        n = len(obs)
        state = np.zeros(n) if state is None else np.array(state)
        starts = np.asarray(episode_start, dtype=bool)
        self.calls.append((n, starts.tolist()))
        state[starts] = 0.0
        state += 1.0
        return np.where(state[:, None] == 1.0, 1.0, -1.0).astype(np.float32), state


def test_the_evaluation_carries_a_policy_state_row_by_row_to_the_episodes_end() -> None:
    agent = _CountingAgent()
    envs = [gym.make(FUSED) for _ in range(3)]
    policy = batch_policy(agent)
    assert isinstance(policy, AgentPolicy)
    results = run_episodes(envs, policy, [100000, 100001, 100002], True)
    longest = max(r.steps for r in results)
    assert len(agent.calls) == longest  # one call per step, every episode in its row
    assert agent.calls[0] == (3, [True, True, True])
    assert all(call == (3, [False] * 3) for call in agent.calls[1:])
    # each episode ran on its own, the same steps: the state did not leak across rows
    for env, result in zip(envs, results, strict=True):
        single = run_episodes([env], batch_policy(_CountingAgent()), [result.seed], True)[0]
        assert single == result
    # a second evaluation with the same policy starts afresh
    run_episodes(envs[:1], policy, [100000], True)
    assert agent.calls[longest] == (1, [True])
