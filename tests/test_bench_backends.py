"""Backends give the same numbers: in-process, process pool, and a local Ray instance."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from facl_nav.bench.sweep import plan_runs, run_sweep
from facl_nav.cli import main

AVOID = "facl_nav/ObstacleAvoidance-v0"
FUSED = "facl_nav/FusedNavigation-v0"
# DQN starts learning after 1000 steps and PPO updates every 256: the budget covers both.
STEPS, EVAL_EVERY = 1104, 1104


@pytest.fixture(scope="session")
def local_ray() -> Any:
    """One local Ray instance (2 CPUs) for the whole test session.

    ``ray.init`` installs its own SIGTERM (and other) handlers in this process; they are
    put back as they were, so that the tests that follow (the P2OS stop path's signal
    tests) find the process's own handlers.
    """
    import signal

    ray = pytest.importorskip("ray")
    names = ("SIGTERM", "SIGINT", "SIGHUP", "SIGQUIT")
    signals = [getattr(signal, name) for name in names if hasattr(signal, name)]
    handlers = {sig: signal.getsignal(sig) for sig in signals}
    try:  # "local": never a cluster another test (or a user's `ray start`) left running
        ray.init(address="local", num_cpus=2, include_dashboard=False, log_to_driver=False)
    finally:
        for sig, handler in handlers.items():
            signal.signal(sig, handler)
    yield ray
    ray.shutdown()
    for sig, handler in handlers.items():
        signal.signal(sig, handler)


def _numbers(records: dict[str, dict[str, Any]]) -> dict[str, Any]:
    """Everything measured, by run id, except wall times."""
    out = {}
    for run_id, rec in records.items():
        assert rec["status"] == "ok", rec["error"]
        evals = [{k: v for k, v in e.items() if k != "wall_time_s"} for e in rec["evals"]]
        out[run_id] = {"evals": evals, "episodes": rec["final_episodes"]}
    return out


@pytest.fixture(scope="module")
def in_process(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    specs = plan_runs([FUSED], ["facl", "ppo", "dqn"], [0], STEPS, EVAL_EVERY, 1)
    out = tmp_path_factory.mktemp("in_process")
    return _numbers(run_sweep(specs, out, "local", workers=1, progress=False).records)


def test_process_pool_matches_in_process(in_process: dict[str, Any], tmp_path: Path) -> None:
    specs = plan_runs([FUSED], ["facl", "ppo", "dqn"], [0], STEPS, EVAL_EVERY, 1)
    pooled = run_sweep(specs, tmp_path, "local", workers=2, progress=False)
    assert {r["pid"] for r in pooled.records.values()}.isdisjoint({__import__("os").getpid()})
    assert _numbers(pooled.records) == in_process
    # Learning happened: the numbers moved between the first and the last evaluation.
    dqn = next(v for k, v in in_process.items() if "__dqn__" in k)
    assert dqn["evals"][0] != dqn["evals"][-1]


def test_ray_cli_matches_in_process(
    local_ray: Any, in_process: dict[str, Any], tmp_path: Path
) -> None:
    argv = ["bench", "--env", FUSED, "--agents", "facl,ppo,dqn", "--seeds", "1",
            "--steps", str(STEPS), "--eval-every", str(EVAL_EVERY), "--eval-episodes", "1",
            "--out", str(tmp_path), "--backend", "ray", "--workers", "2", "--no-progress",
            "--bootstrap-reps", "100"]  # fmt: skip
    assert main(argv) == 0
    assert local_ray.is_initialized()  # the CLI used the running instance and left it up
    records = {
        p.stem: json.loads(p.read_text()) for p in sorted((tmp_path / "runs").glob("*.json"))
    }
    assert _numbers(records) == in_process
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["config"]["backend"] == "ray" and summary["runs"]["ok"] == 3


def test_ray_reports_a_crashed_run(local_ray: Any, tmp_path: Path) -> None:
    # An unknown scenario name makes gym.make fail inside the Ray task.
    specs = plan_runs([AVOID], ["ppo"], [0], 8, 8, 1, scenario="no_such_scenario")
    result = run_sweep(specs, tmp_path, "ray", workers=2, progress=False)
    (rec,) = result.records.values()
    assert rec["status"] == "error"
    assert "no_such_scenario" in rec["error"]["message"] + rec["error"]["traceback"]
