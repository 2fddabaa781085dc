"""Per-agent budgets and seeds, evaluation points, the last evaluation's episodes, and the
sweep's progress file and time-left estimate of ``facl-nav bench``."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from facl_nav.bench.commands import canonical_command, per_agent_int, resolve_per_agent
from facl_nav.bench.runner import RunSpec, log_eval_steps
from facl_nav.bench.sweep import PROGRESS_FILE, TimeLeft, eval_interval, plan_runs
from facl_nav.cli import build_parser, main

GOAL = "facl_nav/GoalSeeking-v1"


def test_per_agent_values_parse_and_resolve() -> None:
    assert per_agent_int("1000") == {"*": 1000}
    assert per_agent_int("1000,dqn=300") == {"*": 1000, "dqn": 300}
    values = per_agent_int("facl=10, rule=10")
    assert resolve_per_agent(values, ["facl", "rule"], "--seeds") == {"facl": 10, "rule": 10}
    with pytest.raises(ValueError, match="--seeds has no value for ppo"):
        resolve_per_agent({"facl": 10}, ["facl", "ppo"], "--seeds")
    with pytest.raises(ValueError, match="--steps names rule, not in --agents"):
        resolve_per_agent(values, ["facl"], "--steps")


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--steps", "ppo=0", "--eval-every", "8"], "expected a positive integer (>= 1), got 0"),
        (["--steps", "ddpg=8", "--eval-every", "8"], "unknown agent 'ddpg'"),
        (["--steps", "8,8", "--eval-every", "8"], "'*' given twice"),
        (["--steps", "8", "--eval-every", "8", "--eval-points", "2"], "not allowed with"),
        (["--steps", "8"], "one of the arguments --eval-every --eval-points is required"),
        (["--steps", "facl=8", "--eval-every", "8"], "--steps has no value for ppo"),
        (["--steps", "8", "--eval-points", "4", "--seeds", "rule=2"], "--seeds names rule"),
        (
            ["--steps", "8", "--eval-points", "4", "--eval-episodes", "5", "--final-episodes", "2"],
            "--final-episodes (2) must be at least --eval-episodes (5)",
        ),
    ],
)
def test_bad_budgets_say_what_is_allowed(
    argv: list[str], message: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["bench", "--env", GOAL, "--agents", "facl,ppo", "--out", str(tmp_path), *argv])
    assert exc.value.code == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "runs").exists()


def test_plan_gives_each_agent_its_budget_seeds_and_evaluation_points() -> None:
    specs = plan_runs(
        [GOAL],
        ["facl", "ppo", "rule"],
        {"facl": range(3), "ppo": range(2), "rule": range(3)},
        {"facl": 1000, "ppo": 800, "rule": 1000},
        None,
        5,
        final_episodes=10,
        eval_points=20,
    )
    assert [(s.agent, s.seed) for s in specs] == [
        ("facl", 0), ("ppo", 0), ("rule", 0),
        ("facl", 1), ("ppo", 1), ("rule", 1),
        ("facl", 2), ("rule", 2),
    ]  # fmt: skip
    assert {s.agent: (s.steps, s.eval_every) for s in specs} == {
        "facl": (1000, 50), "ppo": (800, 40), "rule": (1000, 50)
    }  # fmt: skip
    assert all(s.last_episodes == 10 for s in specs)
    assert eval_interval(7, None, 20) == 1
    with pytest.raises(ValueError, match="exactly one"):
        eval_interval(100, 10, 5)
    with pytest.raises(ValueError, match="final_episodes must be an integer >= eval_episodes"):
        RunSpec(GOAL, "facl", 0, steps=10, eval_every=5, eval_episodes=3, final_episodes=2)


def test_canonical_command_round_trips() -> None:
    argv = ["bench", "--env", GOAL, "--agents", "facl,ppo", "--seeds", "10,ppo=5",
            "--steps", "1000000,ppo=800000", "--eval-points", "20", "--eval-episodes", "20",
            "--final-episodes", "50", "--eval-spacing", "log", "--out", "o"]  # fmt: skip
    args = build_parser().parse_args(argv)
    command = canonical_command(args)
    again = build_parser().parse_args(command.split()[1:])
    keys = ("seeds", "steps", "eval_points", "eval_every", "eval_episodes", "final_episodes")
    for key in (*keys, "eval_spacing"):
        assert getattr(again, key) == getattr(args, key)


def test_a_sweep_evaluates_at_its_points_and_writes_its_progress(tmp_path: Path) -> None:
    out = tmp_path / "bench"
    argv = ["bench", "--env", GOAL, "--agents", "facl,rule", "--seeds", "2,rule=1",
            "--steps", "400,rule=100", "--eval-points", "4", "--eval-episodes", "2",
            "--final-episodes", "3", "--out", str(out), "--no-progress"]  # fmt: skip
    assert main(argv) == 0
    records = [json.loads(p.read_text()) for p in sorted((out / "runs").glob("*.json"))]
    assert sorted((r["spec"]["agent"], r["spec"]["seed"]) for r in records) == [
        ("facl", 0), ("facl", 1), ("rule", 0)
    ]  # fmt: skip
    for r in records:
        if r["spec"]["agent"] == "facl":
            assert [e["env_steps"] for e in r["evals"]] == [0, 100, 200, 300, 400]
            assert [e["episodes"] for e in r["evals"]] == [2, 2, 2, 2, 3]
        else:  # the rule learns nothing: one evaluation, the final one
            assert [(e["env_steps"], e["episodes"]) for e in r["evals"]] == [(0, 3)]
        assert r["final_eval_seeds"] == [100_000, 100_001, 100_002]
    progress = json.loads((out / PROGRESS_FILE).read_text())
    assert progress["runs_done"] == progress["runs_total"] == 3
    assert progress["eta_s"] == 0.0


def test_time_left_is_estimated_from_finished_runs() -> None:
    specs = [RunSpec(GOAL, agent, seed, steps=steps, eval_every=steps, eval_episodes=1)
             for agent, steps in (("facl", 1000), ("ppo", 2000)) for seed in (0, 1)]  # fmt: skip
    left = TimeLeft(specs, workers=2)
    assert left.seconds() is None  # nothing finished yet
    left.finished(specs[0], {"status": "ok", "duration_s": 10.0})  # facl: 0.01 s per step
    # facl seed 1 (1000 steps at the facl rate), ppo x2 (no ppo rate yet: the mean rate)
    assert left.seconds() == pytest.approx((10.0 + 2 * 20.0) / 2)
    left.finished(specs[2], {"status": "ok", "duration_s": 60.0})  # ppo: 0.03 s per step
    assert left.seconds() == pytest.approx((10.0 + 60.0) / 2)
    left.finished(specs[1], {"status": "error", "duration_s": 0.0})  # no rate from an error
    left.finished(specs[3], {"status": "ok", "duration_s": 50.0})
    assert left.seconds() == 0.0


def test_log_spaced_evaluations() -> None:
    steps = log_eval_steps(1_000_000, 20)
    assert len(steps) == 20 and steps[0] == 10_000 and steps[-1] == 1_000_000
    ratios = [b / a for a, b in zip(steps, steps[1:])]
    assert max(ratios) == pytest.approx(min(ratios), rel=1e-3)  # geometric
    assert log_eval_steps(50, 10) == [1, 2, 4, 6, 9, 14, 21, 32, 50]  # two rounded to 2: one
    assert log_eval_steps(7, 1) == [7]
    spec = RunSpec(GOAL, "facl", 0, steps=400, eval_every=100, eval_episodes=1, eval_spacing="log")
    assert spec.eval_steps() == log_eval_steps(400, 4)[:-1] == [4, 19, 86]
    with pytest.raises(ValueError, match="eval_spacing must be one of linear, log"):
        RunSpec(GOAL, "facl", 0, steps=4, eval_every=1, eval_episodes=1, eval_spacing="exp")


def test_a_log_spaced_sweep_evaluates_there(tmp_path: Path) -> None:
    argv = ["bench", "--env", GOAL, "--agents", "facl", "--seeds", "1", "--steps", "400",
            "--eval-points", "4", "--eval-spacing", "log", "--eval-episodes", "1",
            "--out", str(tmp_path), "--no-progress"]  # fmt: skip
    assert main(argv) == 0
    (record,) = [json.loads(p.read_text()) for p in (tmp_path / "runs").glob("*.json")]
    assert [e["env_steps"] for e in record["evals"]] == [0, 4, 19, 86, 400]


def test_log_spacing_needs_eval_points(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["bench", "--env", GOAL, "--agents", "facl", "--steps", "8", "--eval-every", "4",
              "--eval-spacing", "log", "--out", str(tmp_path)])  # fmt: skip
    assert exc.value.code == 2
    assert "--eval-spacing log needs --eval-points" in capsys.readouterr().err
