"""Evaluation metrics on a scripted stand-in env whose outcomes are known in advance."""

from __future__ import annotations

import math
from types import SimpleNamespace
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

from facl_nav.evaluation import evaluate, is_goal_directed, run_episode, summarize

FORWARD, STAY, CRASH, ZIGZAG = 0, 1, 2, 3


class Corridor(gym.Env):
    """A point robot on a line; the goal is ``goal`` m ahead, one step moves 1 m.

    Actions: FORWARD (+1 m in x), STAY, CRASH (a collision), ZIGZAG (+1 m in x and
    alternately +1 / -1 m in y, so each step drives sqrt(2) m).
    """

    observation_space = gym.spaces.Box(-100.0, 100.0, shape=(2,), dtype=np.float32)
    action_space = gym.spaces.Discrete(4)

    def __init__(self, goal: float = 3.0, max_steps: int = 10, has_goal: bool = True) -> None:
        self.goal_x = goal
        self.max_steps = max_steps
        self.has_goal = has_goal
        self.scenario = None

    def _info(self, collision: bool = False, success: bool = False) -> dict[str, Any]:
        pose = np.array([self.x, self.y, 0.0])
        return {"pose": pose, "collision": collision, "is_success": success}

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> Any:
        super().reset(seed=seed)
        self.x = self.y = 0.0
        self.t = 0
        goal = (self.goal_x, 0.0) if self.has_goal else None
        self.scenario = SimpleNamespace(start=(0.0, 0.0, 0.0), goal=goal)
        return np.zeros(2, np.float32), self._info()

    def step(self, action: int) -> Any:
        self.t += 1
        if action == CRASH:
            return np.zeros(2, np.float32), -10.0, True, False, self._info(collision=True)
        if action in (FORWARD, ZIGZAG):
            self.x += 1.0
        if action == ZIGZAG:
            self.y = 1.0 if self.y == 0.0 else 0.0
        truncated = self.t >= self.max_steps
        if self.has_goal:
            done = self.x >= self.goal_x
            return (
                np.zeros(2, np.float32),
                1.0,
                done,
                truncated and not done,
                self._info(success=done),
            )
        return np.zeros(2, np.float32), 1.0, False, truncated, self._info(success=True)


def euclid(scenario: Any, start: Any, goal: Any) -> float:
    return math.dist(start[:2], goal[:2])


def const(action: int):
    return lambda obs: np.array(action)


def test_success_time_and_spl_of_a_straight_run() -> None:
    ep = run_episode(Corridor(), const(FORWARD), 0, True, euclid)
    assert ep.outcome == "success"
    assert ep.steps == 3 and ep.time_s == pytest.approx(0.3)
    assert ep.path_length_m == pytest.approx(3.0)
    assert ep.shortest_path_m == pytest.approx(3.0) and ep.spl == pytest.approx(1.0)
    assert ep.episode_return == pytest.approx(3.0)


def test_spl_of_a_detour() -> None:
    ep = run_episode(Corridor(), const(ZIGZAG), 0, True, euclid)
    assert ep.outcome == "success"
    assert ep.path_length_m == pytest.approx(3 * math.sqrt(2))
    assert ep.spl == pytest.approx(1 / math.sqrt(2))


def test_failures_have_zero_spl_and_their_outcome() -> None:
    crash = run_episode(Corridor(), const(CRASH), 0, True, euclid)
    assert crash.outcome == "collision" and crash.spl == 0.0 and crash.steps == 1
    stay = run_episode(Corridor(max_steps=5), const(STAY), 0, True, euclid)
    assert stay.outcome == "timeout" and stay.spl == 0.0 and stay.steps == 5


def test_unreachable_goal_is_left_out_of_spl() -> None:
    ep = run_episode(Corridor(), const(FORWARD), 0, True, lambda *a: float("inf"))
    assert ep.outcome == "success" and ep.spl is None
    summary = summarize([ep], goal_directed=True)
    assert summary["spl"] is None and summary["success_rate"] == 1.0


def test_summary_rates() -> None:
    env = Corridor(max_steps=4)
    actions = [FORWARD, FORWARD, CRASH, STAY]
    episodes = [run_episode(env, const(a), s, True, euclid) for s, a in enumerate(actions)]
    m = summarize(episodes, goal_directed=True)
    assert m["success_rate"] == 0.5
    assert m["collision_rate"] == 0.25
    assert m["timeout_rate"] == 0.25
    assert m["other_rate"] == 0.0
    assert m["mean_time_to_goal_s"] == pytest.approx(0.3)  # successes only
    assert m["spl"] == pytest.approx(0.5)  # (1 + 1 + 0 + 0) / 4
    assert m["mean_return"] == pytest.approx((3 + 3 - 10 + 4) / 4)
    assert m["episodes"] == 4


def test_avoidance_semantics() -> None:
    env = Corridor(max_steps=6, has_goal=False)
    survived = run_episode(env, const(STAY), 0, False)
    crashed = run_episode(env, const(CRASH), 1, False)
    assert survived.outcome == "success" and crashed.outcome == "collision"
    m = summarize([survived, crashed], goal_directed=False)
    assert m["success_rate"] == 0.5 and m["timeout_rate"] == 0.0
    assert m["mean_time_to_goal_s"] is None and m["spl"] is None


def test_evaluate_uses_the_given_seeds_in_lockstep() -> None:
    seen = []

    class Recorder(Corridor):
        def reset(self, *, seed: int | None = None, options: dict | None = None) -> Any:
            seen.append(seed)
            return super().reset(seed=seed, options=options)

    batches = []

    def batch_policy(obs: np.ndarray) -> np.ndarray:
        batches.append(len(obs))
        return np.full(len(obs), FORWARD)

    envs = [Recorder(goal=g) for g in (1.0, 3.0, 2.0)]
    summary, episodes = evaluate(envs, batch_policy, [7, 8, 9], True, euclid)
    assert seen == [7, 8, 9]
    assert [e["seed"] for e in episodes] == [7, 8, 9]
    assert [e["steps"] for e in episodes] == [1, 3, 2]
    assert batches == [3, 2, 1]  # finished episodes leave the batch
    assert summary["success_rate"] == 1.0
    with pytest.raises(ValueError, match="one env per seed"):
        evaluate(envs[:1], batch_policy, [1, 2], True)
    with pytest.raises(ValueError, match="empty"):
        summarize([], goal_directed=True)


def test_goal_directed_lookup() -> None:
    import facl_nav  # noqa: F401  (registers the ids)

    assert is_goal_directed("facl_nav/GoalSeeking-v0", Corridor())
    assert is_goal_directed("facl_nav/FusedNavigation-v0", Corridor())
    assert not is_goal_directed("facl_nav/ObstacleAvoidance-v0", Corridor())
    env = gym.make("facl_nav/ObstacleAvoidance-v0")
    assert not is_goal_directed(None, env)  # from the env's task, before any reset
