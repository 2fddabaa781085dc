"""The report of a sweep and the RESULTS.md section written by benchmarks/bench_converged.py."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path
from typing import Any

import pytest
from helpers import run_record

from facl_nav.bench.report import render_markdown, summarize
from facl_nav.bench.runner import RunSpec

AVOID = "facl_nav/ObstacleAvoidance-v0"
GOAL = "facl_nav/GoalSeeking-v0"


def _record(spec: RunSpec, success: list[float], ret: list[float]) -> dict[str, Any]:
    evals = [
        {"env_steps": i * 10, "wall_time_s": float(i), "success_rate": s, "collision_rate": 1 - s,
         "timeout_rate": 0.0, "mean_time_to_goal_s": 5.0 if s else None,
         "spl": s / 2 if spec.env_id == GOAL else None, "mean_return": r}
        for i, (s, r) in enumerate(zip(success, ret, strict=True))
    ]  # fmt: skip
    return run_record(spec, evals, {"torch_threads": 1} if spec.agent != "facl" else {})


@pytest.fixture
def sweep() -> tuple[list[RunSpec], dict[str, dict[str, Any]]]:
    specs, records = [], {}
    for env_id in (GOAL, AVOID):
        for agent in ("facl", "ppo"):
            for seed in range(4):
                spec = RunSpec(env_id, agent, seed, steps=20, eval_every=10, eval_episodes=2)
                specs.append(spec)
                good = agent == "facl"
                final = 1.0 if good else 0.5 * (seed % 2)
                records[spec.run_id] = _record(spec, [0.0, 0.5, final], [0.0, 1.0, 10.0 + seed])
    return specs, records


def test_summary_statistics(sweep: Any) -> None:
    specs, records = sweep
    missing = specs[-1]
    del records[missing.run_id]
    s = summarize(specs, records, reps=300)
    assert s["reference_agent"] == "facl"
    assert s["runs"] == {"total": 16, "ok": 15, "failed": [], "missing": [missing.run_id]}
    facl_goal = s["final"][GOAL]["facl"]
    assert facl_goal["success_rate"] == {"point": 1.0, "low": 1.0, "high": 1.0, "n": 4}
    assert facl_goal["mean_return"]["point"] == pytest.approx(11.5)  # IQM of 10..13
    assert facl_goal["env_steps"]["point"] == 20
    assert s["final"][AVOID]["ppo"]["n_seeds"] == 3
    assert s["final"][AVOID]["facl"]["spl"]["point"] is None  # undefined on avoidance
    # FACL's success (1.0) beats PPO's (0 or 0.5) in every pair.
    poi = s["probability_of_improvement"]["success_rate"]["ppo"]
    assert poi["per_env"][GOAL]["point"] == 1.0 and poi["all"]["point"] == 1.0
    # Returns 10..13 against 10..13 on goal seeking (0.5) and against 10..12 on avoidance
    # (7.5 wins of 12 pairs): the average over envs is 0.5625.
    ret = s["probability_of_improvement"]["mean_return"]["ppo"]
    assert ret["per_env"][GOAL]["point"] == 0.5
    assert ret["per_env"][AVOID]["point"] == pytest.approx(7.5 / 12)
    assert ret["all"]["point"] == pytest.approx(0.5625)
    curve = s["curves"][GOAL]["ppo"]
    assert curve["env_steps"] == [0, 10, 20] and curve["wall_time_s"] == [0.0, 1.0, 2.0]
    assert curve["success_rate"]["iqm"][:2] == [0.0, 0.5]
    assert s["torch_threads"] == [1]
    md = render_markdown(s, ["curves_steps.png"])
    assert "| facl | 4 | 1.00 [1.00, 1.00] |" in md
    assert "![curves_steps](curves_steps.png)" in md and "1 missing" in md


def _load_script(name: str) -> Any:
    """``benchmarks/<name>.py`` as a module."""
    path = Path(__file__).resolve().parents[1] / "benchmarks" / f"{name}.py"
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_bench_converged_puts_the_competence_tables_at_the_top(
    sweep: Any, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from facl_nav.bench.benchmark import write_outputs

    specs, records = sweep
    out = tmp_path / "converged"
    write_outputs(out / "v1", specs, records, extra={"command": "facl-nav bench v1"}, reps=200)
    (out / "recording.json").write_text(
        json.dumps([{"hardware": {"facl_nav_commit": "abcdef1234567", "cpu_count": 2}}])
    )
    bc = _load_script("bench_converged")
    runs = [  # two finished run records of 30 and 90 min
        {**_record(RunSpec(GOAL, "ppo", seed, 20, 10, 2), [1.0], [1.0]), "duration_s": 60.0 * m}
        for seed, m in ((0, 30), (1, 90))
    ]
    assert bc.recording_cost(runs) == {"ppo": 7200.0}
    results = tmp_path / "RESULTS.md"
    results.write_text("# Recorded results\n\nIntro.\n\n## Issue 12\n\nkept\n")
    monkeypatch.setattr(bc, "RESULTS", results)
    bc.record(out)
    notes = "\n\n### Reading the tables\n\nnotes\n"
    text = results.read_text()
    results.write_text(text.replace(bc.END, bc.END + notes))  # hand-written, after the section
    bc.record(out)  # idempotent, and the notes stay where they were
    text = results.read_text()
    assert text.startswith("# Recorded results\n\nIntro.\n\n" + bc.START)
    assert text.count(bc.START) == 1 and text.index(bc.END) < text.index("## Issue 12")
    assert bc.END + notes in text and text.count("### Reading the tables") == 1
    assert text.endswith("## Issue 12\n\nkept\n")
    assert "### v1 (" in text and "| env | agent | seeds |" in text
    assert "### v0: not recorded yet" in text and "`abcdef1234`" in text
    for command in bc.COMMANDS.values():  # every recorded command parses
        from facl_nav.cli import build_parser

        args = build_parser().parse_args(command.format(out="o").split()[1:])
        assert args.eval_points == 20 and args.final_episodes == 50
    # A recording under way: `record` rebuilds v0 from the run records on disk (two PPO
    # runs of its planned sweep, 30 and 90 min) and says what they cost.
    from facl_nav.bench.commands import budgets_and_seeds
    from facl_nav.bench.sweep import plan_runs, write_json_atomic

    args = build_parser().parse_args(bc.COMMANDS["v0"].format(out=out).split()[1:])
    steps, seeds = budgets_and_seeds(args)
    planned = plan_runs(
        args.env, args.agents, seeds, steps, None, args.eval_episodes,
        torch_threads=args.torch_threads, final_episodes=args.final_episodes,
        eval_points=args.eval_points, eval_spacing=args.eval_spacing,
    )  # fmt: skip
    done = [spec for spec in planned if spec.agent == "ppo" and spec.env_id == GOAL][:2]
    for spec, minutes in zip(done, (30, 90), strict=True):
        evals = _record(spec, [0.0, 1.0], [0.0, 1.0])["evals"]
        evals[1]["env_steps"] = spec.steps
        run = {**run_record(spec, evals), "identity": spec.identity(), "duration_s": 60.0 * minutes}
        write_json_atomic(out / "v0" / "runs" / f"{spec.run_id}.json", run)
    import facl_nav.bench.benchmark as benchmark

    monkeypatch.setattr(benchmark, "write_plots", lambda summary, out: [])  # time: no plots
    bc.record(out)
    text = results.read_text()
    assert "### v0: not recorded yet" not in text
    assert f"### v0 (2 of {len(planned)} runs; the recording is under way)" in text
    assert (
        "Cost of the recording (each run's duration, training and evaluations, summed):"
        " 2.0 core-hours; ppo 2.00." in text
    )
    assert "Report and plots: [results/converged/v0/report.md]" in text
    assert (out / "v0" / "report.md").exists() and (out / "v0" / "summary.json").exists()
    assert bc.END + notes in text and text.count(bc.START) == 1  # still in place, once
