"""``facl-nav train`` and ``facl-nav eval`` end to end, on tiny budgets."""

from __future__ import annotations

import json

import numpy as np
import pytest

from facl_nav.agents.facl import FACL
from facl_nav.agents.monitor import read_monitor
from facl_nav.cli import main


def test_train_writes_every_artefact_and_eval_reads_the_model(tmp_path, capsys) -> None:
    out = tmp_path / "run"
    code = main(["train", "--env", "facl_nav/GoalSeeking-v0", "--agent", "facl",
                 "--steps", "1500", "--seed", "3", "--out", str(out), "--eval-episodes", "2",
                 "--no-progress", "--params", '{"gamma": 0.85}'])  # fmt: skip
    assert code == 0
    for name in ("model.npz", "monitor.csv", "learning_curve.png", "trajectories.png",
                 "memberships.png", "summary.json"):  # fmt: skip
        assert (out / name).stat().st_size > 0, name
    rows = read_monitor(out / "monitor.csv")
    assert rows and sum(r["l"] for r in rows) <= 1500
    assert set(rows[0]) == {"r", "l", "t", "is_success", "collision"}
    summary = json.loads((out / "summary.json").read_text())
    assert summary["steps"] == 1500 and summary["params"]["gamma"] == 0.85
    assert summary["eval"]["episodes"] == 2
    agent = FACL.load(out / "model.npz")
    assert agent.num_timesteps == 1500 and agent.env_id == "facl_nav/GoalSeeking-v0"

    capsys.readouterr()
    assert main(["eval", "--model", str(out / "model.npz"), "--episodes", "3",
                 "--json", str(tmp_path / "eval.json")]) == 0  # fmt: skip
    printed = capsys.readouterr().out
    assert "success" in printed and "collision" in printed and "timeout" in printed
    record = json.loads((tmp_path / "eval.json").read_text())
    assert record["episodes"] == 3
    total = record["success_rate"] + record["collision_rate"] + record["timeout_rate"]
    assert total + record["other_rate"] == pytest.approx(1.0)


def test_monitor_csv_is_read_by_sb3(tmp_path) -> None:
    pytest.importorskip("pandas")  # SB3's load_results needs it
    monitor = pytest.importorskip("stable_baselines3.common.monitor")
    out = tmp_path / "run"
    main(["train", "--env", "facl_nav/GoalSeeking-v0", "--steps", "1300", "--out", str(out),
          "--eval-episodes", "0", "--no-progress"])  # fmt: skip
    frame = monitor.load_results(str(out))
    assert len(frame) >= 1 and np.all(frame["l"] > 0)


def test_bad_inputs_give_clear_errors(tmp_path) -> None:
    with pytest.raises(SystemExit, match="unknown FACL parameter"):
        main(["train", "--env", "facl_nav/GoalSeeking-v0", "--steps", "10", "--out",
              str(tmp_path / "x"), "--params", '{"nope": 1}', "--no-progress"])  # fmt: skip
    junk = tmp_path / "junk.npz"
    junk.write_bytes(b"not a model")
    with pytest.raises(SystemExit, match="not a (readable )?FACL model"):
        main(["eval", "--model", str(junk)])
    model = FACL(__import__("gymnasium").make("facl_nav/GoalSeeking-v0")).save(tmp_path / "g")
    with pytest.raises(SystemExit, match="goal_seeking"):
        main(["eval", "--model", str(model), "--env", "facl_nav/FusedNavigation-v0"])
