"""Resuming a sweep trusts no stored record it did not verify; pool workers die with their parent.

A scripted agent (registered for the test, run in this process) drives the real envs on a
tiny budget, so each sweep takes a second or two.
"""

from __future__ import annotations

import json
import os
import queue
import re
import shutil
import signal
import subprocess
import sys
import threading
import time
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import facl_nav  # noqa: F401  (registers the env ids)
from facl_nav.bench import agents as bench_agents
from facl_nav.bench.benchmark import run_benchmark
from facl_nav.bench.records import RecordWarning, record_problem
from facl_nav.bench.report import render_markdown, summarize
from facl_nav.bench.runner import RunSpec
from facl_nav.bench.sweep import plan_runs, runs_dir, write_json_atomic

AVOID = "facl_nav/ObstacleAvoidance-v0"
HELPER = Path(__file__).with_name("orphan_sweep.py")


class TurningAgent:
    """'Learns' by turning on the spot; predicts a turn whose size follows the seed, so
    that every seed's record has its own numbers."""

    def __init__(self, env: Any, seed: int) -> None:
        self.env, self.seed = env, seed

    def learn(self, total_timesteps: int) -> None:
        self.env.reset(seed=self.seed)
        for _ in range(total_timesteps):
            _, _, term, trunc, _ = self.env.step(np.array([0.5], dtype=np.float32))
            if term or trunc:
                self.env.reset()

    def predict(self, obs: Any, **_: Any) -> tuple[np.ndarray, None]:
        turn = np.full((len(obs), 1), 0.2 + 0.2 * self.seed, dtype=np.float32)
        return turn, None


@pytest.fixture
def turning(monkeypatch: pytest.MonkeyPatch) -> str:
    """Register the agent 'turning' for this test; returns its name."""
    entry = bench_agents.AgentEntry(
        "turning",
        action_type=lambda env_id: "continuous",
        build=lambda make_env, seed, env_id, threads: TurningAgent(make_env(), seed),
        learn=lambda agent, steps: agent.learn(steps),
    )
    monkeypatch.setitem(bench_agents.AGENTS, "turning", entry)
    return "turning"


def _bench(out: Path, seeds: int = 3) -> Any:
    return run_benchmark(
        env_ids=[AVOID],
        agents=["turning"],
        seeds=range(seeds),
        steps=40,
        eval_every=20,
        eval_episodes=1,
        out=out,
        progress=False,
        bootstrap_reps=100,
    )


def _numbers(record: dict[str, Any]) -> list[dict[str, Any]]:
    """The evaluation results without the wall times (which vary between runs)."""
    return [{k: v for k, v in e.items() if k != "wall_time_s"} for e in record["evals"]]


def _path(out: Path, spec: RunSpec) -> Path:
    return runs_dir(out) / f"{spec.run_id}.json"


def _specs(seeds: int = 3) -> list[RunSpec]:
    return plan_runs([AVOID], ["turning"], range(seeds), 40, 20, 1)


def test_a_record_copied_from_another_run_is_run_again(turning: str, tmp_path: Path) -> None:
    first = _bench(tmp_path)
    assert first.summary["final"][AVOID][turning]["seeds"] == [0, 1, 2]
    s0, s1, s2 = _specs()
    own = json.loads(_path(tmp_path, s1).read_text())
    shutil.copyfile(_path(tmp_path, s2), _path(tmp_path, s1))  # seed 2's record as seed 1's

    with pytest.warns(RecordWarning, match=rf"run {s1.run_id}: .*its run_id is .*{s2.run_id}"):
        second = _bench(tmp_path)
    assert second.sweep.executed == [s1.run_id]
    assert sorted(second.sweep.skipped) == sorted([s0.run_id, s2.run_id])
    assert set(second.sweep.rejected) == {s1.run_id}
    row = second.summary["final"][AVOID][turning]
    assert row["seeds"] == [0, 1, 2] and row["n_seeds"] == 3  # not [0, 2, 2]
    redone = json.loads(_path(tmp_path, s1).read_text())
    assert redone["spec"]["seed"] == 1 and _numbers(redone) == _numbers(own)
    assert second.summary["rejected_records"] == {s1.run_id: second.sweep.rejected[s1.run_id]}
    assert "## Stored records not reused" in (tmp_path / "report.md").read_text()


def test_a_record_of_status_ok_alone_is_run_again_and_reported(
    turning: str, tmp_path: Path
) -> None:
    _bench(tmp_path, seeds=2)
    s0, s1 = _specs(2)
    _path(tmp_path, s0).write_text('{"status": "ok"}')
    with pytest.warns(RecordWarning, match="its run_id is None"):
        again = _bench(tmp_path, seeds=2)
    assert again.sweep.executed == [s0.run_id] and again.summary["runs"]["ok"] == 2
    assert json.loads(_path(tmp_path, s0).read_text())["run_id"] == s0.run_id


def test_verified_records_are_reused_without_a_warning(turning: str, tmp_path: Path) -> None:
    _bench(tmp_path, seeds=2)
    before = {p.name: p.read_bytes() for p in runs_dir(tmp_path).glob("*.json")}
    with warnings.catch_warnings():
        warnings.simplefilter("error", RecordWarning)
        again = _bench(tmp_path, seeds=2)
    assert again.sweep.executed == [] and len(again.sweep.skipped) == 2
    assert again.sweep.rejected == {}
    assert {p.name: p.read_bytes() for p in runs_dir(tmp_path).glob("*.json")} == before


def _good_record(spec: RunSpec) -> dict[str, Any]:
    """A record of ``spec`` as the runner writes it, read back from JSON."""
    evals = [
        {"env_steps": s, "wall_time_s": 0.1 * s, "success_rate": 1.0, "collision_rate": 0.0,
         "timeout_rate": 0.0, "mean_time_to_goal_s": None, "spl": None, "mean_return": 3.0}
        for s in (0, 20, 40)
    ]  # fmt: skip
    record = {
        "run_id": spec.run_id,
        "spec": spec.to_dict(),
        "identity": spec.identity(),
        "status": "ok",
        "evals": evals,
        "final": evals[-1],
        "env_steps": 40,
        "train_wall_time_s": 4.0,
        "agent_info": {},
        "hardware": {"cpu_count": 2},
        "error": None,
    }
    return json.loads(json.dumps(record))


def _with(record: dict[str, Any], path: str, value: Any) -> dict[str, Any]:
    """A deep copy of ``record`` with the field at ``path`` ('a.b.0.c') set (or deleted
    when ``value`` is ``...``)."""
    out = json.loads(json.dumps(record))
    *parents, last = path.split(".")
    node: Any = out
    for key in parents:
        node = node[int(key)] if isinstance(node, list) else node[key]
    key = int(last) if isinstance(node, list) else last
    if value is ...:
        del node[key]
    else:
        node[key] = value
    return out


SPEC = RunSpec(AVOID, "facl", 1, steps=40, eval_every=20, eval_episodes=1)
OTHER = RunSpec(AVOID, "facl", 2, steps=40, eval_every=20, eval_episodes=1)


@pytest.mark.parametrize(
    "change, reason",
    [
        (("run_id", OTHER.run_id), "its run_id is .*another run"),
        (("spec.seed", 2), r"its spec differs: seed=2 \(this run: 1\)"),
        (("identity.agent_params.params.theta", 1.0), "its identity differs: agent_params"),
        (("identity.record_version", 0), "its identity differs: .*record_version=0"),
        (("identity", ...), "it has no identity"),
        (("status", "error"), "its status is 'error', not 'ok'"),
        (("evals", []), r"it has no evaluations"),
        (("evals.1.success_rate", "high"), r"evals\[1\] success_rate is 'high'"),
        (("evals.2.mean_return", ...), r"evals\[2\] has no mean_return"),
        (("evals.1.env_steps", 0), r"not at increasing env steps from 0: \[0, 0, 40\]"),
        (("evals.1.wall_time_s", -1.0), r"evals\[1\] wall_time_s is -1.0"),
        (("final.success_rate", 0.5), r"final != evals\[-1\]"),
        (("env_steps", 41), "env_steps is 41, not the last evaluation's 40"),
        (("train_wall_time_s", None), "train_wall_time_s is None"),
        (("agent_info", ...), "agent_info is None, not an object"),
        (("hardware", "x"), "hardware is 'x', not an object"),
    ],
)
def test_record_problem_names_what_does_not_match(change: tuple[str, Any], reason: str) -> None:
    good = _good_record(SPEC)
    assert record_problem(good, SPEC) is None
    problem = record_problem(_with(good, *change), SPEC)
    assert problem is not None
    assert re.search(reason, problem), problem


@pytest.mark.parametrize("agent", ["facl", "ppo", "dqn", "rule"])
def test_real_agents_records_match_after_a_json_round_trip(agent: str, tmp_path: Path) -> None:
    """The identity (agent parameters with tuples, floats) compares equal once written."""
    spec = RunSpec(AVOID, agent, 0, steps=64, eval_every=32, eval_episodes=1)
    path = tmp_path / "r.json"
    write_json_atomic(path, {**_good_record(spec), "identity": spec.identity()})
    from facl_nav.bench.sweep import stored_record

    runs_dir(tmp_path).mkdir()
    path.replace(_path(tmp_path, spec))
    record, problem = stored_record(tmp_path, spec)
    assert problem is None and record is not None


@pytest.mark.parametrize(
    "text, reason",
    [
        ('{"run_id": "x", ', "does not parse"),
        ('{"status": "ok"} {"status": "ok"}', "does not parse"),
        ('{"status": "ok", "x": NaN}', "NaN is not allowed"),
        ("[1, 2]", "it is a JSON list, not a run record object"),
        (b"\xff\xfe{}", "does not parse"),
    ],
)
def test_files_that_do_not_parse_whole_are_refused(
    text: str | bytes, reason: str, tmp_path: Path
) -> None:
    from facl_nav.bench.sweep import load_record, stored_record

    runs_dir(tmp_path).mkdir()
    path = _path(tmp_path, SPEC)
    path.write_bytes(text if isinstance(text, bytes) else text.encode())
    record, problem = stored_record(tmp_path, SPEC)
    assert record is None and reason in problem
    assert load_record(path) is None


def test_the_report_counts_an_unusable_record_as_failed_not_as_a_run() -> None:
    specs = [SPEC, OTHER]
    records = {SPEC.run_id: {"status": "ok"}, OTHER.run_id: _good_record(OTHER)}
    summary = summarize(specs, records, reps=50)  # no KeyError: 'spec'
    assert summary["runs"]["ok"] == 1
    (failed,) = summary["runs"]["failed"]
    assert failed["run_id"] == SPEC.run_id and failed["error_type"] == "InvalidRecord"
    assert "its run_id is None" in failed["error"]
    assert summary["final"][AVOID]["facl"]["seeds"] == [2]
    # A record filed under another run's id is not that run either.
    copied = {SPEC.run_id: _good_record(OTHER), OTHER.run_id: _good_record(OTHER)}
    summary = summarize(specs, copied, reps=50)
    assert summary["final"][AVOID]["facl"]["seeds"] == [2]
    assert "InvalidRecord" in render_markdown(summary)


# --- parent death ----------------------------------------------------------------------------


def _alive(pid: int) -> bool:
    """Is the process running (a zombie awaiting its reaper counts as ended)?"""
    try:
        with open(f"/proc/{pid}/stat", encoding="utf-8") as fh:
            return fh.read().rsplit(")", 1)[1].split()[0] != "Z"
    except FileNotFoundError:
        return False
    except OSError:  # no /proc: ask the kernel
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return False
        return True


def _first_line(stream: Any, timeout: float) -> str:
    lines: queue.Queue[str] = queue.Queue()
    threading.Thread(target=lambda: lines.put(stream.readline()), daemon=True).start()
    try:
        return lines.get(timeout=timeout)
    except queue.Empty:
        return ""


@pytest.mark.skipif(not hasattr(signal, "SIGKILL"), reason="needs POSIX kill -9")
@pytest.mark.parametrize("pdeathsig", [True, False], ids=["prctl", "watcher-thread"])
@pytest.mark.timeout(240)
def test_pool_workers_end_when_their_parent_is_killed(pdeathsig: bool) -> None:
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    if not pdeathsig:
        env["FACL_NAV_TEST_NO_PDEATHSIG"] = "1"  # the helper switches prctl off
    parent = subprocess.Popen(
        [sys.executable, str(HELPER)], stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
        text=True, env=env,
    )  # fmt: skip
    workers: list[int] = []
    try:
        line = _first_line(parent.stdout, timeout=180)
        assert line.startswith("workers "), f"the sweep did not start: {line!r}"
        workers = [int(p) for p in line.split()[1:]]
        assert len(workers) == 2 and all(_alive(p) for p in workers)
        time.sleep(0.5)  # the workers are inside their never-ending runs
        assert all(_alive(p) for p in workers)
        parent.send_signal(signal.SIGKILL)
        parent.wait(timeout=10)
        deadline = time.monotonic() + 10.0
        while any(_alive(p) for p in workers) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert not [p for p in workers if _alive(p)], "pool workers outlived their parent"
    finally:
        if parent.poll() is None:
            parent.kill()
            parent.wait()
        for pid in workers:  # never leave a sleeping worker behind if the test failed
            if _alive(pid):
                os.kill(pid, signal.SIGKILL)
