"""A saved FACL model carries its task: the header, load, set_env, mismatch errors, format 1
files, and ``facl-nav run`` / ``eval`` / ``train`` rebuilding the task from it."""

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
from facl_nav.agents.facl import FACL, FORMAT_VERSION, FACLFileError
from facl_nav.cli import main
from facl_nav.envs.task_config import TaskConfig

GOAL_V1 = "facl_nav/GoalSeeking-v1"
#: The task of the model the run tests drive: a v1 goal seeker with a wide success radius
#: and the raw sonars in its observation (so the env must be rebuilt exactly to fit).
RUN_TASK = {"goal_radius": 0.6, "include_raw_sonar": True, "success_reward": 7.0}


def rewrite_header(path: Path, out: Path, change) -> Path:
    """A copy of a model file whose JSON header went through ``change(meta)``."""
    with np.load(path, allow_pickle=False) as data:
        content = {k: data[k] for k in data.files}
    meta = json.loads(str(content["meta"]))
    change(meta)
    content["meta"] = np.array(json.dumps(meta))
    np.savez(out, **content)
    return out


def test_the_header_carries_the_task_config_the_env_id_and_its_version(tmp_path: Path) -> None:
    env = gym.make("facl_nav/FusedNavigation-v1", success_reward=3.0)
    agent = FACL(env, seed=0)
    assert agent.task_config == TaskConfig.make("fused", 1, success_reward=3.0)
    path = agent.learn(300).save(tmp_path / "m.npz")
    with np.load(path, allow_pickle=False) as data:
        meta = json.loads(str(data["meta"]))
    assert FORMAT_VERSION == 2 and meta["format_version"] == 2
    assert meta["task_config"] == agent.task_config.to_dict()
    assert meta["env_id"] == "facl_nav/FusedNavigation-v1" and meta["env_version"] == 1
    again = FACL.load(path)
    assert again.task_config == agent.task_config and again.env_id == agent.env_id
    assert FACL.load(path, env=gym.make("facl_nav/FusedNavigation-v1", success_reward=3)).env


def test_load_and_set_env_refuse_another_task_naming_the_fields(tmp_path: Path) -> None:
    path = FACL(gym.make(GOAL_V1, success_reward=3.0, collision_reward=0.0), seed=0).save(
        tmp_path / "g.npz"
    )
    with pytest.raises(FACLFileError) as err:
        FACL.load(path, env=gym.make("facl_nav/GoalSeeking-v0"))
    message = str(err.value)
    assert "goal_seeking v1" in message and "version (model 1, env 0)" in message
    assert "success_reward (model 3.0, env 0.0)" in message
    assert "collision_reward" not in message  # it agrees
    with pytest.raises(FACLFileError, match=r"collision_reward \(model 0.0, env -1.0\)"):
        FACL.load(path, env=gym.make(GOAL_V1, success_reward=3.0, collision_reward=-1.0))
    again = {"success_reward": 3.0, "collision_reward": 0.0}
    FACL.load(path, env=gym.make(GOAL_V1, **again))  # the same task loads
    with pytest.raises(FACLFileError, match="include_raw_sonar"):
        FACL.load(path, env=gym.make(GOAL_V1, include_raw_sonar=True, **again))
    with pytest.raises(FACLFileError, match="task .*'goal_seeking', env 'fused'"):
        FACL.load(path, env=gym.make("facl_nav/FusedNavigation-v1"))
    agent = FACL.load(path)
    with pytest.raises(FACLFileError, match="goal_radius"):
        agent.set_env(gym.make(GOAL_V1, goal_radius=0.5, **again))
    assert agent.env is None  # a refused env is not kept
    agent.set_env(gym.make("facl_nav/GoalSeeking-v0", version=1, **again))  # other id
    assert agent.env is not None


def test_format_1_files_load_as_the_version_0_task(tmp_path: Path) -> None:
    def as_format_1(meta: dict) -> None:
        meta["format_version"] = 1
        del meta["task_config"], meta["env_version"]

    plain = FACL(gym.make("facl_nav/GoalSeeking-v0"), seed=0).save(tmp_path / "plain.npz")
    old = rewrite_header(plain, tmp_path / "old.npz", as_format_1)
    assert FACL.load(old).task_config == TaskConfig.make("goal_seeking", 0)
    raw = FACL(gym.make("facl_nav/FusedNavigation-v0", include_raw_sonar=True), seed=0)
    old_raw = rewrite_header(raw.save(tmp_path / "raw.npz"), tmp_path / "old_raw.npz", as_format_1)
    assert FACL.load(old_raw).task_config == TaskConfig.make("fused", 0, include_raw_sonar=True)
    FACL.load(old_raw, env=gym.make("facl_nav/FusedNavigation-v0", include_raw_sonar=True))
    with pytest.raises(FACLFileError, match="version"):
        FACL.load(old, env=gym.make(GOAL_V1))


def test_bad_task_settings_in_a_header_are_refused(tmp_path: Path) -> None:
    path = FACL(gym.make(GOAL_V1, success_reward=3.0), seed=0).save(tmp_path / "g.npz")

    def unknown_key(meta: dict) -> None:
        meta["task_config"]["speed"] = 1

    def other_task(meta: dict) -> None:
        meta["task_config"]["name"] = "fused"

    def future(meta: dict) -> None:
        meta["format_version"] = 3

    def option_missing(meta: dict) -> None:  # saved before the option existed
        del meta["task_config"]["success_reward"]

    with pytest.raises(FACLFileError, match=r"no valid task settings: unknown .*\['speed'\]"):
        FACL.load(rewrite_header(path, tmp_path / "a.npz", unknown_key))
    with pytest.raises(FACLFileError, match="task config is 'fused' but its task"):
        FACL.load(rewrite_header(path, tmp_path / "b.npz", other_task))
    with pytest.raises(FACLFileError, match=r"model format 3; this version reads \(1, 2\)"):
        FACL.load(rewrite_header(path, tmp_path / "c.npz", future))
    # an option missing from the header takes its paper value, not version 1's default
    assert FACL.load(rewrite_header(path, tmp_path / "d.npz", option_missing)).task_config == (
        TaskConfig.make("goal_seeking", 1, success_reward=0.0)
    )


# --- the commands ---------------------------------------------------------------------------


def test_train_records_the_task_config_and_eval_rebuilds_it(tmp_path: Path, capsys) -> None:
    out = tmp_path / "run"
    kwargs = json.dumps({"success_reward": 2.5})
    assert main(["train", "--env", GOAL_V1, "--steps", "400", "--out", str(out),
                 "--eval-episodes", "1", "--no-progress", "--env-kwargs", kwargs]) == 0  # fmt: skip
    summary = json.loads((out / "summary.json").read_text())
    expected = TaskConfig.make("goal_seeking", 1, success_reward=2.5)
    assert summary["task_config"] == expected.to_dict()
    assert FACL.load(out / "model.npz").task_config == expected
    # eval makes the model's env with the model's task settings (no --env-kwargs needed)
    assert main(["eval", "--model", str(out / "model.npz"), "--episodes", "1"]) == 0
    with pytest.raises(SystemExit, match=r"learned the task goal_seeking v1 \(success_reward"):
        main(["eval", "--model", str(out / "model.npz"), "--episodes", "1",
              "--env-kwargs", '{"success_reward": 1.0}'])  # fmt: skip
    with pytest.raises(SystemExit, match="success_reward"):
        main(["eval", "--model", str(out / "model.npz"), "--env", "facl_nav/GoalSeeking-v0"])


@pytest.fixture(scope="module")
def run_model(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A v1 goal seeker with RUN_TASK's settings; 20,000 steps, about 2 s. Seed 0 reaches
    the goal in 20 of 20 held-out simulated episodes."""
    agent = FACL(gym.make(GOAL_V1, **RUN_TASK), seed=0).learn(20_000)
    return agent.save(tmp_path_factory.mktemp("model") / "goal_v1.npz")


@pytest.fixture
def tcp_sim() -> Iterator[str]:
    proc = subprocess.Popen(
        [sys.executable, "-m", "facl_nav.cli", "p2os-sim", "--duration", "60",
         "--listen", "127.0.0.1:0", "--start", "2", "2", "0"],
        stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True,
    )  # fmt: skip
    line = proc.stdout.readline().strip()
    try:
        assert line.startswith("P2OS emulator"), line
        yield line.split()[-1]
    finally:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(timeout=10)
        finally:
            kill_if_running(proc)


@pytest.mark.timeout(90)
def test_run_rebuilds_the_models_task_on_the_emulator(
    tcp_sim: str, run_model: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = ["run", "--model", str(run_model), "--port", tcp_sim, "--goal", "2.0", "1.0"]
    code = main([*argv, "--task", "goal_seeking", "--version", "1"])
    lines = capsys.readouterr().out.strip().splitlines()
    assert "task goal_seeking v1 (" in lines[0] and "goal_radius=0.6" in lines[0]
    record = json.loads(lines[-1])
    assert code == 0
    assert record["task_config"] == TaskConfig.make("goal_seeking", 1, **RUN_TASK).to_dict()
    (episode,) = record["summary"]
    assert episode["is_success"] and not episode["collision"]
    # the episode ended on the model's 0.6 m radius (v0's 0.3 m would have driven on)
    assert 0.3 < episode["distance_to_goal"] < 0.6
    x, y, _ = episode["final_pose"]
    assert 0.3 < np.hypot(x - 2.0, y - 1.0) < 0.6


def test_run_refuses_options_that_differ_from_the_models_task(
    run_model: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = ["run", "--model", str(run_model), "--port", "socket://127.0.0.1:1", "--goal", "1", "0"]
    assert main([*argv, "--version", "0"]) == 2
    err = capsys.readouterr().err
    assert "learned the task goal_seeking v1" in err and "version=0 (task_config has 1)" in err
    assert main([*argv, "--task", "fused"]) == 2
    assert "task='fused' (task_config has 'goal_seeking')" in capsys.readouterr().err
    assert main([*argv, "--env-kwargs", '{"goal_radius": 0.3}']) == 2
    assert "goal_radius=0.3 (task_config has 0.6)" in capsys.readouterr().err
    assert main([*argv, "--env-kwargs", '{"task_config": {}}']) == 2
    assert "may not set 'task_config'" in capsys.readouterr().err
    # options that agree are accepted: it then gets as far as the (closed) port
    assert main([*argv, "--env-kwargs", '{"goal_radius": 0.6}', "--version", "1"]) == 1
    assert "cannot open robot port" in capsys.readouterr().err
