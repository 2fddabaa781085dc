"""``facl-nav p2os-sim`` over TCP and a pseudo-terminal, and ``facl-nav run`` end to end."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from helpers import kill_if_running

import facl_nav  # noqa: F401 - registers the env ids
from facl_nav.agents.facl import FACL
from facl_nav.cli import main
from facl_nav.p2os.link import P2OSLink

pytestmark = pytest.mark.timeout(90)


def start_sim(*extra: str) -> tuple[subprocess.Popen, str]:
    """Start ``facl-nav p2os-sim`` in a subprocess; returns it and the URL it printed."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "facl_nav.cli", "p2os-sim", "--duration", "60", *extra],
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
    )
    line = proc.stdout.readline().strip()
    assert line.startswith("P2OS emulator"), line
    return proc, line.split()[-1]


def stop_sim(proc: subprocess.Popen) -> None:
    proc.send_signal(signal.SIGTERM)
    try:
        assert proc.wait(timeout=10) == 0
    finally:
        kill_if_running(proc)


@pytest.fixture
def tcp_sim() -> Iterator[str]:
    proc, url = start_sim("--listen", "127.0.0.1:0", "--start", "2", "2", "0")
    try:
        yield url
    finally:
        stop_sim(proc)


@pytest.mark.parametrize("transport", [["--listen", "127.0.0.1:0"], ["--pty"]])
def test_p2os_sim_serves_tcp_and_pty(transport: list[str]) -> None:
    proc, url = start_sim(*transport)
    try:
        assert url.startswith("socket://127.0.0.1:" if "--listen" in transport else "/dev/")
        with P2OSLink(url) as link:
            assert link.identity.robot_class == "Pioneer"
            assert link.identity.subclass == "p2dx"
            assert link.wait_sip().seq >= 1
    finally:
        stop_sim(proc)


@pytest.fixture(scope="module")
def trained_goal_seeker(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A goal-seeking FACL model trained in simulation with the paper's preset.

    20,000 steps (about 1 s); seed 0 reaches the goal in at least 9 of 10 held-out
    simulated episodes (tests/test_facl.py), and here it must do so on the emulator.
    """
    agent = FACL(gym.make("facl_nav/GoalSeeking-v0"), seed=0).learn(20_000)
    return agent.save(tmp_path_factory.mktemp("model") / "goal.npz")


def test_run_drives_a_trained_facl_policy_to_the_goal_on_the_emulator(
    tcp_sim: str, trained_goal_seeker: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    model = trained_goal_seeker
    code = main(
        ["run", "--model", str(model), "--port", tcp_sim, "--goal", "2.0", "1.0", "--quiet"]
    )
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])["summary"]
    assert code == 0
    (episode,) = summary
    assert episode["is_success"] and not episode["collision"]
    assert episode["distance_to_goal"] < 0.3
    x, y, _ = episode["final_pose"]
    assert np.hypot(x - 2.0, y - 1.0) < 0.3


def test_run_a_freshly_trained_model(
    tcp_sim: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    agent = FACL(gym.make("facl_nav/GoalSeeking-v0"), seed=1).learn(2000)
    model = agent.save(tmp_path / "trained.npz")
    code = main(
        ["run", "--model", str(model), "--port", tcp_sim, "--goal", "1", "0"] + ["--steps", "5"]
    )
    out = capsys.readouterr().out
    summary = json.loads(out.strip().splitlines()[-1])["summary"]
    assert code in (0, 3) and summary[0]["steps"] <= 5


def test_run_reports_errors_clearly(
    tmp_path: Path, trained_goal_seeker: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["run", "--model", str(tmp_path / "none.npz"), "--port", "socket://x:1"]) == 2
    assert "no FACL model" in capsys.readouterr().err
    model = trained_goal_seeker
    assert main(["run", "--model", str(model), "--port", "socket://127.0.0.1:1"]) == 2
    assert "needs --goal" in capsys.readouterr().err
    port = "socket://127.0.0.1:1"  # nothing listens on port 1
    code = main(["run", "--model", str(model), "--port", port, "--goal", "1", "1"])
    assert code == 1
    assert "cannot open robot port" in capsys.readouterr().err
    # a model whose header lacks its task: a clear message, no traceback, nothing connected
    with np.load(model, allow_pickle=False) as data:
        content = {k: data[k] for k in data.files}
    meta = json.loads(str(content["meta"]))
    del meta["task"]
    content["meta"] = np.array(json.dumps(meta))
    np.savez(tmp_path / "no_task.npz", **content)
    code = main(
        ["run", "--model", str(tmp_path / "no_task.npz"), "--port", port, "--goal", "1", "1"]
    )
    err = capsys.readouterr().err
    assert code == 2 and "header lacks ['task']" in err and "Traceback" not in err
