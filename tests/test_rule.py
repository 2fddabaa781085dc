"""The hand-written reactive rule: its decisions on hand-made observations, and its drives."""

from __future__ import annotations

import json
import math

import gymnasium as gym
import numpy as np
import pytest

import facl_nav  # noqa: F401
from facl_nav.agents.rule import ReactiveRule
from facl_nav.evaluation import run_episodes, summarize

CLEAR = 5.0


def _fused(groups, theta_deg, rho):
    return np.array([*groups, math.radians(theta_deg), rho], dtype=np.float32)


@pytest.fixture(scope="module")
def fused_rule():
    return ReactiveRule(gym.make("facl_nav/FusedNavigation-v0"))


def test_steers_at_the_goal_in_the_open(fused_rule):
    assert fused_rule.command(_fused([CLEAR] * 4, 10.0, 4.0))[0] == pytest.approx(10.0)
    assert fused_rule.command(_fused([CLEAR] * 4, -90.0, 4.0))[0] == pytest.approx(-20.0)
    action, _ = fused_rule.predict(_fused([CLEAR] * 4, 5.0, 4.0))
    assert action.shape == (1,) and action[0] == pytest.approx(0.25)


def test_turns_away_from_the_nearer_side(fused_rule):
    # Obstacle ahead, nearer on the right: turn left (+) even though the goal is right.
    assert fused_rule.command(_fused([2.0, 0.5, 0.55, 2.0], -30.0, 4.0))[0] == 20.0
    # A side group under 0.45 m on the left: turn right.
    assert fused_rule.command(_fused([CLEAR, CLEAR, CLEAR, 0.4], 30.0, 4.0))[0] == -20.0


def test_a_goal_before_the_obstacle_is_steered_at(fused_rule):
    # Obstacle ahead at 0.5 m, nearer on the right: avoiding turns left at +20 deg/s.
    # A goal 0.3 m away at 10 deg, before the obstacle: steered at (+10 deg/s), not avoided.
    assert fused_rule.command(_fused([2.0, 0.5, 0.55, 2.0], 10.0, 0.3))[0] == pytest.approx(10.0)
    # The same goal farther than the obstacle: the obstacle counts (+20, not +10).
    assert fused_rule.command(_fused([2.0, 0.5, 0.55, 2.0], 10.0, 2.0))[0] == 20.0
    # The same goal behind the robot, on the right (-120 deg): steering at it would turn
    # right (-20 deg/s); the obstacle counts, and the rule turns left, away from it.
    assert fused_rule.command(_fused([2.0, 0.5, 0.55, 2.0], -120.0, 0.3))[0] == 20.0


def test_goal_seeking_drives_only_when_aligned():
    rule = ReactiveRule(gym.make("facl_nav/GoalSeeking-v0"))
    rot, trans = rule.command(np.array([math.radians(5.0), 3.0]))
    assert (rot, trans) == (pytest.approx(5.0), 350.0)
    rot, trans = rule.command(np.array([math.radians(60.0), 3.0]))
    assert (rot, trans) == (20.0, 0.0)
    action, _ = rule.predict(np.array([math.radians(60.0), 3.0]))
    assert action.tolist() == [1.0, -1.0]


def test_batches_and_bad_input(fused_rule):
    batch = np.stack([_fused([CLEAR] * 4, 10.0, 4.0), _fused([CLEAR] * 4, -10.0, 4.0)])
    actions, state = fused_rule.predict(batch, state="s")
    assert actions.shape == (2, 1) and state == "s"
    assert actions[0, 0] == -actions[1, 0]
    with pytest.raises(ValueError, match="shape"):
        fused_rule.predict(np.zeros(4))
    with pytest.raises(TypeError, match="facl-nav env"):
        ReactiveRule(gym.make("CartPole-v1"))
    with pytest.raises(ValueError, match="front_m"):
        ReactiveRule(gym.make("facl_nav/FusedNavigation-v0"), front_m=-1.0)


def test_the_rule_drives_every_behaviour():
    """Held-out episodes: the rule reaches goals and avoids obstacles on the real envs."""
    for env_id, goal_directed, floor in (
        ("facl_nav/GoalSeeking-v0", True, 1.0),
        ("facl_nav/ObstacleAvoidance-v0", False, 1.0),
        ("facl_nav/FusedNavigation-v0", True, 0.7),
    ):
        envs = [gym.make(env_id) for _ in range(10)]
        rule = ReactiveRule(envs[0])
        seeds = range(100_000, 100_010)
        episodes = run_episodes(envs, lambda b, r=rule: r.predict(b)[0], seeds, goal_directed)
        metrics = summarize(episodes, goal_directed)
        assert metrics["success_rate"] >= floor, (env_id, metrics)
        assert metrics["collision_rate"] == 0.0


def test_bench_and_eval_take_the_rule(tmp_path, capsys):
    from facl_nav.cli import main

    out = tmp_path / "bench"
    argv = ["bench", "--env", "facl_nav/FusedNavigation-v0", "--agents", "facl,rule"]
    argv += ["--seeds", "1", "--steps", "200", "--eval-every", "200", "--eval-episodes", "2"]
    assert main([*argv, "--out", str(out), "--workers", "1"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["agents"] == ["facl", "rule"]
    records = [json.loads(p.read_text()) for p in (out / "runs").glob("*.json")]
    rule = [r for r in records if r["spec"]["agent"] == "rule"]
    assert len(rule) == 1 and rule[0]["status"] == "ok"
    assert [e["env_steps"] for e in rule[0]["evals"]] == [0]  # the rule learns nothing
    assert main(["eval", "--agent", "rule", "--env", "facl_nav/GoalSeeking-v0",
                 "--episodes", "3"]) == 0  # fmt: skip
    assert "success 100.0%" in capsys.readouterr().out
    with pytest.raises(SystemExit) as exc:  # a usage error: exit 2, the message on stderr
        main(["eval", "--agent", "rule"])
    assert exc.value.code == 2 and "needs --env" in capsys.readouterr().err
