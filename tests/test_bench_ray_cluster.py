"""``facl-nav bench --backend ray --ray-address HOST:PORT`` joins a real Ray cluster.

The test starts a one-node cluster the way a user does (``ray start --head`` on a free
local port, in its own process group: :class:`helpers.ProcessGroup`), runs a sweep against
it from a separate ``facl-nav bench`` process, compares every number with the local
backend's and checks the runs' pids are the cluster's workers', and stops the cluster (the
whole process group: GCS, raylet and workers) and checks nothing of it is left, also when
the test fails or is interrupted.
"""

from __future__ import annotations

import json
import os
import secrets
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from helpers import ProcessGroup

pytest.importorskip("ray")

ARGS = [
    "--env", "facl_nav/GoalSeeking-v1", "--agents", "facl,rule", "--seeds", "2",
    "--steps", "300,rule=100", "--eval-points", "3", "--eval-episodes", "2",
    "--final-episodes", "3", "--no-progress",
]  # fmt: skip
HOST = "127.0.0.1"
START_TIMEOUT_S = 60.0
#: Ray (2.61) starts a head only with an authentication token, and every process that joins
#: the cluster needs the same one: a fresh one for the test, in the environment of both.
TOKEN_ENV = {"RAY_AUTH_TOKEN": secrets.token_hex(32)}


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind((HOST, 0))
        return int(sock.getsockname()[1])


def _ray_cli(*args: str) -> list[str]:
    """The ``ray`` command of this interpreter (the venv's, in CI)."""
    return [sys.executable, "-c", "from ray.scripts.scripts import main; main()", *args]


@pytest.fixture(scope="module")
def ray_cluster(tmp_path_factory: pytest.TempPathFactory) -> Iterator[ProcessGroup]:
    """A Ray head node on a free local port, 2 CPUs, in a :class:`ProcessGroup` of its own
    (``.address`` is ``HOST:PORT``); stopped whole, and checked gone, on every way out."""
    port = _free_port()
    log = tmp_path_factory.mktemp("ray_head") / "ray_start.log"
    with log.open("wb") as out:
        head = ProcessGroup(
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
            env={**os.environ, **TOKEN_ENV},
            stdout=out,
            stderr=subprocess.STDOUT,
            # ray start --block stops what it started on SIGTERM, in about 2 s
            term_wait_s=30.0,
        )
    # no `ray stop --force`: it stops every Ray node of this machine's user, not this one
    with head:
        deadline = time.monotonic() + START_TIMEOUT_S
        while b"block forever" not in log.read_bytes():
            if head.proc.poll() is not None or time.monotonic() > deadline:
                pytest.fail(f"ray start --head did not come up:\n{log.read_text()[-3000:]}")
            time.sleep(0.5)
        head.address = f"{HOST}:{port}"  # type: ignore[attr-defined]
        yield head


class Sampler:
    """Records, every ``poll_s`` s on a thread, the pids of ``group``'s processes."""

    def __init__(self, group: ProcessGroup, poll_s: float = 0.05) -> None:
        self.group, self.poll_s, self.seen = group, poll_s, set[int]()
        self._done = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        while not self._done.is_set():
            self.seen |= set(self.group.members())
            self._done.wait(self.poll_s)

    def __enter__(self) -> Sampler:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._done.set()
        self._thread.join()


def _bench(out: Path, *extra: str) -> subprocess.CompletedProcess:
    cmd = [sys.executable, "-m", "facl_nav.cli", "bench", *ARGS, "--out", str(out), *extra]
    env = {**os.environ, **TOKEN_ENV}
    return subprocess.run(cmd, capture_output=True, text=True, timeout=600, env=env)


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


def test_a_sweep_on_a_ray_cluster_gives_the_local_numbers(
    ray_cluster: ProcessGroup, tmp_path: Path
) -> None:
    address = ray_cluster.address  # type: ignore[attr-defined]
    with Sampler(ray_cluster) as cluster_processes:
        on_cluster = _bench(tmp_path / "ray", "--backend", "ray", "--ray-address", address)
    assert on_cluster.returncode == 0, on_cluster.stderr[-3000:]
    local = _bench(tmp_path / "local", "--backend", "local", "--workers", "2")
    assert local.returncode == 0, local.stderr[-3000:]
    ray_numbers, local_numbers = _numbers(tmp_path / "ray"), _numbers(tmp_path / "local")
    assert len(ray_numbers) == 4  # facl and rule, 2 seeds each
    assert ray_numbers == local_numbers
    summary = json.loads((tmp_path / "ray" / "summary.json").read_text())
    assert summary["config"]["backend"] == "ray" and summary["runs"]["ok"] == 4
    assert f"--ray-address {address}" in summary["command"]
    # the runs executed in the cluster's worker processes (started by the head, so in its
    # process group or carrying its tag), not in the bench process nor in this one
    pids = {json.loads(p.read_text())["pid"] for p in (tmp_path / "ray" / "runs").glob("*.json")}
    assert pids and pids <= cluster_processes.seen, (pids, sorted(cluster_processes.seen))
    assert os.getpid() not in pids and ray_cluster.pid not in pids


def test_a_cluster_that_is_not_there_is_a_clear_error(tmp_path: Path) -> None:
    port = _free_port()
    result = _bench(tmp_path, "--backend", "ray", "--ray-address", f"{HOST}:{port}")
    assert result.returncode == 2
    assert f"no Ray cluster answers at {HOST}:{port}" in result.stderr
    assert not (tmp_path / "runs").exists()
