"""One evaluation for everyone: train, eval, bench and the benchmark scripts decide an
episode's outcome by one rule, use one seed convention and one summary."""

from __future__ import annotations

import gymnasium as gym
import pytest

import facl_nav  # noqa: F401
from facl_nav.agents import commands
from facl_nav.agents.facl import FACL
from facl_nav.bench.runner import RunSpec
from facl_nav.evaluation import (
    EVAL_SEED_BASE,
    OUTCOMES,
    batch_policy,
    episode_outcome,
    eval_seeds,
    evaluate_env_id,
)

AVOID = "facl_nav/ObstacleAvoidance-v1"
GOAL = "facl_nav/GoalSeeking-v1"


@pytest.mark.parametrize(
    ("terminated", "truncated", "info", "goal_directed", "expected"),
    [
        (True, False, {"is_success": True, "collision": False}, True, "success"),
        (True, False, {"is_success": False, "collision": True}, True, "collision"),
        (False, True, {"is_success": False, "collision": False}, True, "timeout"),
        (False, False, {}, True, "other"),
        # avoidance: lasting to the time limit without a contact is its success
        (False, True, {"is_success": True, "collision": False}, False, "success"),
        (True, False, {"is_success": False, "collision": True}, False, "collision"),
        (False, True, {"is_success": False, "collision": False}, False, "other"),
    ],
)
def test_one_outcome_rule(terminated, truncated, info, goal_directed, expected) -> None:
    outcome = episode_outcome(terminated, truncated, info, goal_directed)
    assert outcome == expected
    assert outcome in OUTCOMES


def test_one_seed_convention() -> None:
    assert EVAL_SEED_BASE == 100_000
    assert eval_seeds(3) == [100_000, 100_001, 100_002]
    assert eval_seeds(2, 7) == [7, 8]
    assert eval_seeds(0) == []
    with pytest.raises(ValueError, match="integer >= 0"):
        eval_seeds(-1)
    # the benchmark, train and eval start from the same base
    assert RunSpec(GOAL, "rule", 0, steps=1, eval_every=1, eval_episodes=1).eval_seed_base == (
        EVAL_SEED_BASE
    )
    assert commands.EVAL_SEED_BASE is EVAL_SEED_BASE
    with pytest.raises(ValueError, match="never equals an evaluation seed"):
        RunSpec(GOAL, "rule", EVAL_SEED_BASE, steps=1, eval_every=1, eval_episodes=1)


def test_train_eval_and_bench_evaluations_agree_on_avoidance() -> None:
    """The episodes ``facl-nav train``/``eval`` run one by one (with their paths) and the
    lockstep evaluation of ``facl-nav bench`` and the benchmarks give the same outcomes and
    summary; avoidance's survived episodes are successes in both ("timeout" never)."""
    agent = FACL(gym.make(AVOID, max_episode_steps=60), seed=3).learn(400)
    env = gym.make(AVOID, max_episode_steps=60)
    one_by_one, runs = commands.evaluate_agent(agent, env, eval_seeds(4))
    lockstep, episodes = evaluate_env_id(AVOID, batch_policy(agent), 4, max_episode_steps=60)
    assert one_by_one == lockstep
    assert [r.outcome for r, _ in runs] == [e["outcome"] for e in episodes]
    assert lockstep["timeout_rate"] == 0.0
    assert lockstep["success_rate"] + lockstep["collision_rate"] == pytest.approx(1.0)
    # the trajectory plot calls avoidance's success "no collision"
    assert {p.outcome for _, p in runs} <= {"no collision", "collision"}


def test_evaluate_env_id_needs_an_episode() -> None:
    with pytest.raises(ValueError, match="at least one episode"):
        evaluate_env_id(GOAL, lambda batch: batch, 0)
