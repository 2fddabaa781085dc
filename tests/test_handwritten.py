"""The hand-written agents' table, in `facl-nav eval --agent` and `facl-nav bench --agents`."""

import json
from pathlib import Path

import pytest

from facl_nav.agents.handwritten import HANDWRITTEN, get_handwritten
from facl_nav.bench.agents import AGENTS
from facl_nav.cli import main


def test_every_hand_written_agent_is_in_eval_and_bench():
    assert set(HANDWRITTEN) == {"rule", "bug2", "rule+map", "oracle"}
    assert set(HANDWRITTEN) <= set(AGENTS)
    assert all(not AGENTS[name].learns for name in HANDWRITTEN)
    with pytest.raises(ValueError, match="unknown hand-written agent 'tangent'; allowed: rule"):
        get_handwritten("tangent")
    # a run's identity holds the agent's constants: a changed constant makes new runs
    described = AGENTS["bug2"].describe("facl_nav/IndoorNavigation-v1")
    assert described["action_type"] == "continuous" and "front_hit_m" in described


@pytest.mark.parametrize("agent", ["bug2", "rule+map", "oracle"])
def test_eval_drives_a_hand_written_agent_on_a_named_scenario(agent, tmp_path: Path, capsys):
    out = tmp_path / "m.json"
    code = main(["eval", "--agent", agent, "--env", "facl_nav/FusedNavigation-v1",
                 "--scenario", "u_dead_end", "--episodes", "1", "--json", str(out)])  # fmt: skip
    assert code == 0
    record = json.loads(out.read_text())
    assert record["model"] == agent and record["episodes"] == 1
    assert f"{agent} on facl_nav/FusedNavigation-v1: success" in capsys.readouterr().out


@pytest.mark.parametrize("agent", ["bug2", "rule+map", "oracle"])
def test_eval_refuses_a_task_the_agent_cannot_drive_in_one_line(agent, capsys):
    with pytest.raises(SystemExit) as exc:
        main(
            ["eval", "--agent", agent, "--env", "facl_nav/ObstacleAvoidance-v1", "--episodes", "1"]
        )
    assert exc.value.code != 0
    assert f"--agent {agent} cannot drive facl_nav/ObstacleAvoidance-v1" in str(exc.value)


def test_eval_of_a_hand_written_agent_takes_no_model_and_needs_an_env(capsys):
    for argv, message in ((["--agent", "bug2"], "--agent bug2 needs --env ID"),
                          (["--agent", "oracle", "--model", "m.npz", "--env", "x"],
                           "--agent oracle takes no --model")):  # fmt: skip
        with pytest.raises(SystemExit) as exc:
            main(["eval", *argv])
        assert exc.value.code == 2 and message in capsys.readouterr().err


def test_bench_evaluates_bug2_and_the_oracle_on_their_wrapped_envs(tmp_path: Path):
    argv = ["bench", "--env", "facl_nav/FusedNavigation-v1", "--agents", "bug2,oracle",
            "--seeds", "1", "--steps", "8", "--eval-every", "8", "--eval-episodes", "2",
            "--final-episodes", "2", "--out", str(tmp_path), "--bootstrap-reps", "20",
            "--no-progress"]  # fmt: skip
    assert main(argv) == 0
    records = [json.loads(p.read_text()) for p in (tmp_path / "runs").glob("*.json")]
    assert {r["spec"]["agent"] for r in records} == {"bug2", "oracle"}
    for r in records:
        assert r["status"] == "ok"
        assert [e["env_steps"] for e in r["evals"]] == [0]  # evaluated once: it learns nothing
