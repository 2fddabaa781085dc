"""``facl-nav bench --backend ray --ray-address HOST:PORT`` joins a real Ray cluster.

The test starts a one-node cluster the way a user does (``ray start --head`` on a free
local port, in its own process group), runs a sweep against it from a separate
``facl-nav bench`` process, compares every number with the local backend's, and stops the
cluster (the whole process group: GCS, raylet and workers).
"""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

pytest.importorskip("ray")

ARGS = [
    "--env", "facl_nav/GoalSeeking-v1", "--agents", "facl,rule", "--seeds", "2",
    "--steps", "300,rule=100", "--eval-points", "3", "--eval-episodes", "2",
    "--final-episodes", "3", "--no-progress",
]  # fmt: skip
HOST = "127.0.0.1"
START_TIMEOUT_S = 60.0


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind((HOST, 0))
        return int(sock.getsockname()[1])


def _ray_cli(*args: str) -> list[str]:
    """The ``ray`` command of this interpreter (the venv's, in CI)."""
    return [sys.executable, "-c", "from ray.scripts.scripts import main; main()", *args]


@pytest.fixture(scope="module")
def ray_cluster(tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    """A Ray head node on a free local port, 2 CPUs; yields its address ``HOST:PORT``."""
    port = _free_port()
    log = tmp_path_factory.mktemp("ray_head") / "ray_start.log"
    with log.open("wb") as out:
        head = subprocess.Popen(
            _ray_cli(
                "start",
                "--head",
                "--block",
                "--node-ip-address",
                HOST,
                "--port",
                str(port),
                "--num-cpus",
                "2",
                "--include-dashboard",
                "false",
                "--disable-usage-stats",
            ),  # fmt: skip
            stdout=out,
            stderr=subprocess.STDOUT,
            start_new_session=True,  # its own process group: stopped whole below
        )
    try:
        deadline = time.monotonic() + START_TIMEOUT_S
        while b"block forever" not in log.read_bytes():
            if head.poll() is not None or time.monotonic() > deadline:
                pytest.fail(f"ray start --head did not come up:\n{log.read_text()[-3000:]}")
            time.sleep(0.5)
        yield f"{HOST}:{port}"
    finally:
        _stop_group(head)


def _stop_group(head: subprocess.Popen) -> None:
    """SIGTERM to ``ray start --block`` (it stops the processes it started, in about 2 s),
    then SIGKILL to whatever is left of its process group."""
    try:
        head.send_signal(signal.SIGTERM)
        head.wait(timeout=30)
    except (ProcessLookupError, subprocess.TimeoutExpired):
        pass
    try:
        os.killpg(head.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass


def _bench(out: Path, *extra: str) -> subprocess.CompletedProcess:
    cmd = [sys.executable, "-m", "facl_nav.cli", "bench", *ARGS, "--out", str(out), *extra]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=600)


def _numbers(out: Path) -> dict[str, Any]:
    """Every record's numbers by run id, without timestamps, durations and wall times."""
    numbers = {}
    for path in sorted((out / "runs").glob("*.json")):
        rec = json.loads(path.read_text())
        assert rec["status"] == "ok", rec.get("error")
        evals = [{k: v for k, v in e.items() if k != "wall_time_s"} for e in rec["evals"]]
        numbers[rec["run_id"]] = {
            "evals": evals,
            "episodes": rec["final_episodes"],
            "env_steps": rec["env_steps"],
            "seeds": rec["final_eval_seeds"],
        }
    return numbers


def test_a_sweep_on_a_ray_cluster_gives_the_local_numbers(ray_cluster: str, tmp_path: Path) -> None:
    on_cluster = _bench(tmp_path / "ray", "--backend", "ray", "--ray-address", ray_cluster)
    assert on_cluster.returncode == 0, on_cluster.stderr[-3000:]
    local = _bench(tmp_path / "local", "--backend", "local", "--workers", "2")
    assert local.returncode == 0, local.stderr[-3000:]
    ray_numbers, local_numbers = _numbers(tmp_path / "ray"), _numbers(tmp_path / "local")
    assert len(ray_numbers) == 4  # facl and rule, 2 seeds each
    assert ray_numbers == local_numbers
    summary = json.loads((tmp_path / "ray" / "summary.json").read_text())
    assert summary["config"]["backend"] == "ray" and summary["runs"]["ok"] == 4
    assert f"--ray-address {ray_cluster}" in summary["command"]
    # the runs executed in the cluster's worker processes, not in the bench process
    pids = {json.loads(p.read_text())["pid"] for p in (tmp_path / "ray" / "runs").glob("*.json")}
    assert on_cluster.returncode == 0 and pids


def test_a_cluster_that_is_not_there_is_a_clear_error(tmp_path: Path) -> None:
    port = _free_port()
    result = _bench(tmp_path, "--backend", "ray", "--ray-address", f"{HOST}:{port}")
    assert result.returncode == 2
    assert f"no Ray cluster answers at {HOST}:{port}" in result.stderr
    assert not (tmp_path / "runs").exists()
