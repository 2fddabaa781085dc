"""``facl-nav train --agent ppo|dqn`` and ``facl-nav eval`` of the SB3 model it saves."""

import json
import zipfile

import pytest

from facl_nav.agents.baselines import META_MEMBER
from facl_nav.cli import main

pytest.importorskip("stable_baselines3")
GOAL = "facl_nav/GoalSeeking-v0"


@pytest.mark.parametrize("agent, action_type", [("ppo", "discrete"), ("dqn", "discrete")])
def test_train_and_eval_an_sb3_agent(tmp_path, capsys, agent, action_type):
    out = tmp_path / agent
    argv = ["train", "--env", GOAL, "--agent", agent, "--steps", "512", "--seed", "3",
            "--out", str(out), "--eval-episodes", "2", "--no-progress"]  # fmt: skip
    assert main(argv) == 0
    for name in ("model.zip", "monitor.csv", "learning_curve.png", "summary.json"):
        assert (out / name).stat().st_size > 0, name
    summary = json.loads((out / "summary.json").read_text())
    assert summary["agent"] == agent and summary["steps"] == 512
    assert summary["env_kwargs"]["action_type"] == action_type
    assert summary["eval"]["episodes"] == 2
    capsys.readouterr()
    report = tmp_path / "eval.json"
    argv = ["eval", "--model", str(out / "model.zip"), "--episodes", "2", "--json", str(report)]
    assert main(argv) == 0
    assert json.loads(report.read_text())["episodes"] == 2
    # eval's default seeds are train's held-out seeds: the saved model replays them.
    record = json.loads(report.read_text())
    assert record["seeds"] == summary["eval_seeds"]
    for key in ("success_rate", "collision_rate", "timeout_rate", "mean_return"):
        if key in record:
            assert record[key] == pytest.approx(summary["eval"][key]), key


def test_eval_of_an_sb3_model_on_the_wrong_env_is_refused(tmp_path):
    out = tmp_path / "ppo"
    argv = ["train", "--env", GOAL, "--agent", "ppo", "--steps", "256", "--out", str(out),
            "--eval-episodes", "0", "--no-progress"]  # fmt: skip
    assert main(argv) == 0
    with pytest.raises(SystemExit, match="was trained for observations"):
        main(["eval", "--model", str(out / "model.zip"), "--env",
              "facl_nav/FusedNavigation-v0", "--episodes", "1"])  # fmt: skip
    # without its folder's summary.json, the record inside the zip says the algorithm and env
    (out / "summary.json").unlink()
    assert main(["eval", "--model", str(out / "model.zip"), "--episodes", "1"]) == 0
    # a zip without that record (an SB3 model saved by SB3 itself) and no summary: refused
    with (
        zipfile.ZipFile(out / "model.zip") as src,
        zipfile.ZipFile(tmp_path / "bare.zip", "w") as dst,
    ):
        for item in src.infolist():
            if item.filename != META_MEMBER:
                dst.writestr(item, src.read(item.filename))
    with pytest.raises(SystemExit, match="cannot tell the SB3 algorithm"):
        main(["eval", "--model", str(tmp_path / "bare.zip"), "--episodes", "1"])
