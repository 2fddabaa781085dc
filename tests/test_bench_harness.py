"""The harness: run records, exact budgets, crashed runs, resume after an interrupted sweep.

A scripted agent (registered for the test only, run in-process) drives the real envs, so
these tests exercise the real evaluation path in a few seconds.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import facl_nav  # noqa: F401  (registers the env ids)
from facl_nav.bench import agents as bench_agents
from facl_nav.bench.benchmark import run_benchmark
from facl_nav.bench.records import RecordWarning
from facl_nav.bench.runner import RunSpec, execute_run
from facl_nav.bench.sweep import load_record, runs_dir, write_json_atomic

AVOID = "facl_nav/ObstacleAvoidance-v0"
GOAL = "facl_nav/GoalSeeking-v0"


class ScriptedAgent:
    """Takes random actions while 'learning'; predicts a fixed gentle left turn."""

    def __init__(self, env: Any, seed: int, behaviour: dict[int, str]) -> None:
        self.env = env
        self.seed = seed
        self.behaviour = behaviour

    def learn(self, total_timesteps: int) -> None:
        what = self.behaviour.get(self.seed)
        if what == "crash":
            raise ValueError(f"scripted crash of seed {self.seed}")
        if what == "interrupt":
            raise KeyboardInterrupt
        self.env.action_space.seed(self.seed)
        self.env.reset(seed=self.seed)
        for _ in range(total_timesteps):
            _, _, term, trunc, _ = self.env.step(self.env.action_space.sample())
            if term or trunc:
                self.env.reset()

    def predict(self, obs: Any, state: Any = None, episode_start: Any = None,
                deterministic: bool = False) -> tuple[np.ndarray, None]:  # fmt: skip
        one = np.array([0.3, 0.5], dtype=np.float32)[: self.env.action_space.shape[0]]
        obs = np.asarray(obs)
        return (one if obs.ndim == 1 else np.tile(one, (len(obs), 1))), None


@pytest.fixture
def scripted(monkeypatch: pytest.MonkeyPatch) -> dict[int, str]:
    """Register agent 'scripted'; fill the returned dict with {seed: 'crash'|'interrupt'}."""
    behaviour: dict[int, str] = {}
    entry = bench_agents.AgentEntry(
        "scripted",
        action_type=lambda env_id: "continuous",
        build=lambda make_env, seed, env_id, threads: ScriptedAgent(make_env(), seed, behaviour),
        learn=lambda agent, steps: agent.learn(steps),
    )
    monkeypatch.setitem(bench_agents.AGENTS, "scripted", entry)
    return behaviour


def _numbers(record: dict[str, Any]) -> list[dict[str, Any]]:
    """The evaluation results without the wall times (which vary between runs)."""
    return [{k: v for k, v in e.items() if k != "wall_time_s"} for e in record["evals"]]


def test_run_schedule_budget_and_determinism(scripted: dict[int, str]) -> None:
    spec = RunSpec(AVOID, "scripted", 0, steps=250, eval_every=100, eval_episodes=2)
    rec = execute_run(spec)
    assert rec["status"] == "ok", rec["error"]
    assert [e["env_steps"] for e in rec["evals"]] == [0, 100, 200, 250]
    assert rec["env_steps"] == 250 and rec["budget_exact"]
    assert rec["eval_seeds"] == [spec.eval_seed_base, spec.eval_seed_base + 1]
    walls = [e["wall_time_s"] for e in rec["evals"]]
    assert walls == sorted(walls) and walls[-1] <= rec["train_wall_time_s"] + 1e-9
    assert not rec["goal_directed"]
    assert len(rec["final_episodes"]) == 2
    again = execute_run(spec)
    assert _numbers(again) == _numbers(rec)


def test_goal_task_records_spl(scripted: dict[int, str]) -> None:
    rec = execute_run(RunSpec(GOAL, "scripted", 0, steps=50, eval_every=50, eval_episodes=2))
    assert rec["status"] == "ok", rec["error"]
    assert rec["goal_directed"]
    for ep in rec["final_episodes"]:
        assert ep["shortest_path_m"] > 0  # the planner ran on the episode's map
        assert ep["spl"] is not None


@pytest.mark.parametrize("algo, steps", [("ppo", 200), ("dqn", 130)])
def test_sb3_stops_at_the_exact_budget(algo: str, steps: int) -> None:
    rec = execute_run(RunSpec(AVOID, algo, 0, steps=steps, eval_every=100, eval_episodes=1))
    assert rec["status"] == "ok", rec["error"]
    assert rec["env_steps"] == steps and rec["budget_exact"]
    assert rec["agent_info"]["torch_threads"] == 1
    assert rec["env_kwargs"] == {"action_type": "discrete"}


def test_run_id_follows_the_configuration() -> None:
    a = RunSpec(AVOID, "ppo", 0, steps=100, eval_every=50, eval_episodes=2)
    assert a.run_id == RunSpec(AVOID, "ppo", 0, steps=100, eval_every=50, eval_episodes=2).run_id
    assert a.run_id != RunSpec(AVOID, "ppo", 0, steps=200, eval_every=50, eval_episodes=2).run_id
    assert a.run_id != RunSpec(AVOID, "dqn", 0, steps=100, eval_every=50, eval_episodes=2).run_id
    assert a.run_id.startswith("facl_nav_ObstacleAvoidance-v0__ppo__seed0__")


def test_run_spec_validation() -> None:
    with pytest.raises(ValueError, match="steps must be a positive integer"):
        RunSpec(AVOID, "ppo", 0, steps=0, eval_every=1, eval_episodes=1)
    with pytest.raises(ValueError, match="evaluation seed"):
        RunSpec(AVOID, "ppo", 1_000_000, steps=1, eval_every=1, eval_episodes=1)
    with pytest.raises(ValueError, match="unknown agent 'nope'; allowed: facl, ppo"):
        _ = RunSpec(AVOID, "nope", 0, steps=1, eval_every=1, eval_episodes=1).run_id


def test_atomic_write_keeps_the_old_file(tmp_path: Path) -> None:
    path = tmp_path / "r.json"
    write_json_atomic(path, {"a": 1})
    with pytest.raises(ValueError):
        write_json_atomic(path, {"a": float("nan")})
    assert json.loads(path.read_text()) == {"a": 1}
    assert [p.name for p in tmp_path.iterdir()] == ["r.json"]


def _bench(out: Path, seeds: int = 3, **kw: Any) -> Any:
    return run_benchmark(
        env_ids=[AVOID],
        agents=["scripted"],
        seeds=range(seeds),
        steps=60,
        eval_every=30,
        eval_episodes=1,
        out=out,
        progress=False,
        bootstrap_reps=200,
        **kw,
    )


def test_crashed_run_is_reported_and_the_others_go_on(
    scripted: dict[int, str], tmp_path: Path
) -> None:
    scripted[1] = "crash"
    outcome = _bench(tmp_path)
    runs = outcome.summary["runs"]
    assert runs["ok"] == 2 and len(runs["failed"]) == 1
    failed = runs["failed"][0]
    assert failed["seed"] == 1 and failed["error_type"] == "ValueError"
    assert "scripted crash of seed 1" in failed["error"]
    record = load_record(runs_dir(tmp_path) / f"{failed['run_id']}.json")
    assert record["status"] == "error" and "Traceback" in record["error"]["traceback"]
    assert outcome.summary["final"][AVOID]["scripted"]["n_seeds"] == 2
    report = (tmp_path / "report.md").read_text()
    assert "## Failed runs" in report and "scripted crash of seed 1" in report
    # A crashed run is not finished: the next sweep executes it again.
    scripted.clear()
    with pytest.warns(RecordWarning, match="its status is 'error'.*scripted crash of seed 1"):
        again = _bench(tmp_path)
    assert len(again.sweep.skipped) == 2 and again.sweep.executed == [failed["run_id"]]
    assert again.summary["runs"]["failed"] == []


def test_resume_after_an_interrupted_sweep(scripted: dict[int, str], tmp_path: Path) -> None:
    scripted[2] = "interrupt"  # the third run is interrupted
    first = _bench(tmp_path, seeds=4)
    assert first.interrupted
    done = sorted(p.name for p in runs_dir(tmp_path).glob("*.json"))
    assert len(done) == 2  # seeds 0 and 1 finished, 2 was interrupted, 3 never started
    saved = {name: (runs_dir(tmp_path) / name).read_bytes() for name in done}
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["interrupted"] and summary["runs"]["ok"] == 2
    assert len(summary["runs"]["missing"]) == 2
    # A half-written leftover from a killed writer is ignored; a corrupt record is redone.
    (runs_dir(tmp_path) / ".leftover.json.tmp").write_text("{")
    corrupt = done[0]
    (runs_dir(tmp_path) / corrupt).write_text('{"status": "ok", ')

    scripted.clear()
    with pytest.warns(RecordWarning, match=f"run {corrupt[:-5]}: .*does not parse") as caught:
        second = _bench(tmp_path, seeds=4)
    # the leftover and the runs without a record are no warning
    assert len([w for w in caught if issubclass(w.category, RecordWarning)]) == 1
    assert not second.interrupted
    assert len(second.sweep.skipped) == 1 and len(second.sweep.executed) == 3
    assert second.summary["runs"]["ok"] == 4
    kept = done[1]
    assert (runs_dir(tmp_path) / kept).read_bytes() == saved[kept]  # untouched
    assert load_record(runs_dir(tmp_path) / corrupt)["status"] == "ok"
    # A third call has nothing left to do.
    third = _bench(tmp_path, seeds=4)
    assert third.sweep.executed == [] and len(third.sweep.skipped) == 4
