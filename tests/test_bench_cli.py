"""``facl-nav bench`` end to end on the real envs and agents, on a tiny budget."""

from __future__ import annotations

import json
from dataclasses import asdict
from pathlib import Path

import pytest

from facl_nav.agents.baselines import action_type, describe_hyperparameters, hyperparameters
from facl_nav.agents.facl import FACLParams, preset
from facl_nav.bench import stats
from facl_nav.bench.commands import BENCH_ENV_IDS, ENV_GROUPS
from facl_nav.cli import build_parser, main

TINY = ["--seeds", "2", "--steps", "320", "--eval-every", "320", "--eval-episodes", "1"]


@pytest.mark.parametrize(
    "argv, message",
    [
        (
            ["--env", "facl_nav/Nope-v0"],
            "unknown env id 'facl_nav/Nope-v0'; allowed: facl_nav/Goal",
        ),
        (
            ["--env", "facl_nav/GoalSeeking-v1,facl_nav/GoalSeeking-v9"],
            "unknown env id 'facl_nav/GoalSeeking-v9'; allowed: facl_nav/GoalSeeking-v0, "
            "facl_nav/ObstacleAvoidance-v0, facl_nav/FusedNavigation-v0, "
            "facl_nav/GoalSeeking-v1, facl_nav/ObstacleAvoidance-v1, "
            "facl_nav/FusedNavigation-v1, facl_nav/IndoorNavigation-v1, "
            "facl_nav/FusedNavigation-v2, facl_nav/IndoorNavigation-v2 "
            "(or 'all', 'all-v0', 'all-v1', 'all-v2')",
        ),
        (["--env", "facl_nav/P2OS-v0"], "unknown env id 'facl_nav/P2OS-v0'; allowed:"),
        (["--env", "all-v3"], "unknown env id 'all-v3'; allowed:"),
        (["--env", "all,facl_nav/FusedNavigation-v1"], "env id listed twice"),
        (["--env", "all", "--agents", "facl,ddpg"], "unknown agent 'ddpg'; allowed: facl, ppo"),
        (["--env", "all", "--agents", "ppo,ppo"], "agent listed twice"),
        (["--env", "all", "--steps", "0"], "--steps: expected a positive integer (>= 1), got 0"),
        (["--env", "all", "--seeds", "-2"], "--seeds: expected a positive integer (>= 1), got -2"),
        (["--env", "all", "--eval-every", "x"], "--eval-every: expected a positive integer, got"),
        (["--env", "all", "--workers", "0"], "--workers: expected a positive integer"),
        (["--env", "all", "--backend", "slurm"], "invalid choice: 'slurm'"),
        (["--env", "all", "--ray-address", "auto"], "--ray-address needs --backend ray"),
        (["--env", "all", "--steps", "100"], "--steps must be a multiple of 8: ppo steps 8"),
    ],
)
def test_bad_arguments_say_what_is_allowed(
    argv: list[str], message: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    base = {"--steps": "16", "--eval-every": "8", "--out": str(tmp_path)}
    for flag, value in base.items():
        if flag not in argv:
            argv = [*argv, flag, value]
    with pytest.raises(SystemExit) as exc:
        main(["bench", *argv])
    assert exc.value.code == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "runs").exists()


V0 = ["facl_nav/GoalSeeking-v0", "facl_nav/ObstacleAvoidance-v0", "facl_nav/FusedNavigation-v0"]
V1 = [env_id.replace("-v0", "-v1") for env_id in V0]
V2 = ["facl_nav/FusedNavigation-v2"]
INDOOR = ["facl_nav/IndoorNavigation-v1", "facl_nav/IndoorNavigation-v2"]


@pytest.mark.parametrize(
    "env, expected",
    [
        ("all", V1),  # every behaviour at the latest version all have
        ("all-v0", V0),
        ("all-v1", V1),
        ("all-v2", V2),  # only the fusion has a v2
        ("facl_nav/IndoorNavigation-v1", INDOOR[:1]),  # in no group: named alone
        ("all-v0,all-v1", V0 + V1),
        ("facl_nav/ObstacleAvoidance-v1,facl_nav/GoalSeeking-v0", [V1[1], V0[0]]),
        (" facl_nav/FusedNavigation-v1 , ", [V1[2]]),
    ],
)
def test_env_ids_and_groups(env: str, expected: list[str], tmp_path: Path) -> None:
    argv = ["bench", "--env", env, "--steps", "8", "--eval-every", "8", "--out", str(tmp_path)]
    assert build_parser().parse_args(argv).env == expected
    assert set(BENCH_ENV_IDS) == set(V0 + V1 + V2 + INDOOR)
    assert set(ENV_GROUPS) == {"all", "all-v0", "all-v1", "all-v2"}


def test_bench_on_a_v1_id_end_to_end(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    env_id = "facl_nav/ObstacleAvoidance-v1"
    out = tmp_path / "bench"
    argv = ["bench", "--env", env_id, "--agents", "facl,ppo", "--seeds", "1", "--steps", "320",
            "--eval-every", "160", "--eval-episodes", "1", "--out", str(out),
            "--bootstrap-reps", "50", "--no-progress"]  # fmt: skip
    assert main(argv) == 0
    assert "2/2 runs finished (0 reused, 2 executed)" in capsys.readouterr().out
    records = {}
    for path in (out / "runs").glob("*.json"):
        r = json.loads(path.read_text())
        records[r["spec"]["agent"]] = r
    assert set(records) == {"facl", "ppo"}
    for r in records.values():
        assert r["status"] == "ok" and r["spec"]["env_id"] == env_id
        assert [e["env_steps"] for e in r["evals"]] == [0, 160, 320]
    # PPO gets the project's avoidance entry (as on the v0 twin), not the zoo base.
    ppo = records["ppo"]
    assert ppo["env_kwargs"]["action_type"] == "discrete"
    twin = describe_hyperparameters(hyperparameters("ppo", "facl_nav/ObstacleAvoidance-v0"))
    assert ppo["identity"]["agent_params"]["hyperparameters"] == twin
    assert twin["ent_coef"] == 0.01
    assert ppo["agent_info"]["task"] == "obstacle_avoidance"
    assert ppo["agent_info"]["hyperparameters"]["ent_coef"] == 0.01
    assert ppo["agent_info"]["n_envs"] == 8
    facl = records["facl"]
    assert facl["env_kwargs"]["action_type"] == "continuous"
    v1_preset = json.loads(json.dumps(asdict(preset("obstacle_avoidance", 1))))
    defaults = FACLParams()  # the preset's readout is off the paper's: the identity keeps it
    assert v1_preset["greedy_readout"] != defaults.greedy_readout
    assert v1_preset["commit_front_m"] != defaults.commit_front_m
    assert facl["identity"]["agent_params"]["params"] == v1_preset
    summary = json.loads((out / "summary.json").read_text())
    assert summary["env_ids"] == [env_id]
    assert summary["final"][env_id]["ppo"]["spl"]["point"] is None  # no goal in avoidance
    assert f"## {env_id}" in (out / "report.md").read_text()


def test_bench_end_to_end_and_rerun(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "bench"
    argv = ["bench", "--env", "all-v0", "--agents", "facl,ppo,dqn", *TINY, "--out", str(out),
            "--bootstrap-reps", "200"]  # fmt: skip
    assert main(argv) == 0
    printed = capsys.readouterr().out
    assert "18/18 runs finished (0 reused, 18 executed)" in printed

    records = [json.loads(p.read_text()) for p in sorted((out / "runs").glob("*.json"))]
    assert len(records) == 18 and all(r["status"] == "ok" for r in records)
    for r in records:
        assert [e["env_steps"] for e in r["evals"]] == [0, 320]
        assert r["env_steps"] == 320
        agent, env_id = r["spec"]["agent"], r["spec"]["env_id"]
        expected = "continuous" if agent == "facl" else action_type(agent, env_id)
        assert r["env_kwargs"]["action_type"] == expected
    # Same evaluation seeds for every agent.
    assert len({tuple(r["eval_seeds"]) for r in records}) == 1

    summary = json.loads((out / "summary.json").read_text())
    assert summary["runs"]["ok"] == 18 and summary["runs"]["failed"] == []
    assert summary["agents"] == ["facl", "ppo", "dqn"] and summary["reference_agent"] == "facl"
    assert summary["torch_threads"] == [1]
    goal = summary["final"]["facl_nav/GoalSeeking-v0"]["ppo"]
    assert goal["n_seeds"] == 2 and 0.0 <= goal["success_rate"]["point"] <= 1.0
    # Each run's final rates are its final episodes' outcomes counted, and the summary's
    # point is the IQM across seeds of the runs' final success rates.
    for r in records:
        outcomes = [e["outcome"] for e in r["final_episodes"]]
        assert [e["seed"] for e in r["final_episodes"]] == r["final_eval_seeds"]
        for rate, outcome in (("success_rate", "success"), ("collision_rate", "collision"),
                              ("timeout_rate", "timeout")):  # fmt: skip
            assert r["final"][rate] == outcomes.count(outcome) / len(outcomes), (rate, r)
    for env_id, per_agent in summary["final"].items():
        for agent, final in per_agent.items():
            rates = [r["final"]["success_rate"] for r in records
                     if r["spec"]["env_id"] == env_id and r["spec"]["agent"] == agent]  # fmt: skip
            assert len(rates) == 2
            assert final["success_rate"]["point"] == pytest.approx(stats.iqm(rates))
    assert goal["env_steps"]["point"] == 320
    assert summary["final"]["facl_nav/ObstacleAvoidance-v0"]["facl"]["spl"]["point"] is None
    poi = summary["probability_of_improvement"]["success_rate"]
    assert set(poi) == {"ppo", "dqn"} and set(poi["dqn"]["per_env"]) == set(summary["env_ids"])
    curve = summary["curves"]["facl_nav/FusedNavigation-v0"]["dqn"]
    assert curve["env_steps"] == [0, 320] and len(curve["success_rate"]["iqm"]) == 2
    assert summary["command"] == (
        "facl-nav bench --env facl_nav/GoalSeeking-v0,facl_nav/ObstacleAvoidance-v0,"
        f"facl_nav/FusedNavigation-v0 --agents facl,ppo,dqn {' '.join(TINY)} --out {out} "
        "--workers 1 --backend local --torch-threads 1 --bootstrap-reps 200"
    )

    report = (out / "report.md").read_text()
    for heading in ("## facl_nav/GoalSeeking-v0", "## All envs", "Probability that facl"):
        assert heading in report
    for png in summary["plots"]:
        assert f"]({png})" in report
        assert (out / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert {"curves_steps.png", "curves_walltime.png"} <= set(summary["plots"])

    # The same command again reuses every finished run.
    assert main(argv) == 0
    assert "18/18 runs finished (18 reused, 0 executed)" in capsys.readouterr().out
