"""FACL's training log: SB3's keys and FACL's, to SB3's logger (CSV, stdout, TensorBoard)
and to the built-in one, with and without Stable-Baselines3 installed."""

from __future__ import annotations

import csv
import subprocess
import sys
import textwrap
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import facl_nav  # noqa: F401
from facl_nav.agents import logger as facl_logger
from facl_nav.agents.facl import FACL

GOAL = "facl_nav/GoalSeeking-v1"
SHORT = {"max_episode_steps": 60}
#: The keys whose values do not depend on the wall clock.
STEADY = [k for k in facl_logger.KEYS if k not in ("time/fps", "time/time_elapsed")]


def read_rows(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def run_logged(logger, seed: int = 0, steps: int = 600, log_interval: int = 2):
    """A 60-step-episode run logged to ``logger``; also the |TD error| of every step."""
    td: list[float] = []
    agent = FACL(gym.make(GOAL, **SHORT), seed=seed)
    agent.set_logger(logger)
    agent.learn(steps, log_interval=log_interval,
                callback=lambda l_, g_: td.append(abs(l_["self"].last_td_error)))  # fmt: skip
    return agent, np.array(td)


def test_builtin_csv_has_every_key_with_the_right_values(tmp_path) -> None:
    agent, td = run_logged(facl_logger.configure(tmp_path, ["csv"]))
    rows = read_rows(tmp_path / "progress.csv")
    assert set(rows[0]) == set(facl_logger.KEYS)
    # dumps at the end of episodes 2, 4, ..., 10 (60 steps each)
    assert [int(r["time/total_timesteps"]) for r in rows] == [120, 240, 360, 480, 600]
    assert [int(r["time/episodes"]) for r in rows] == [2, 4, 6, 8, 10]
    returns = [e["r"] for e in agent.episodes]
    for k, row in enumerate(rows):
        n = 2 * (k + 1)
        assert float(row["rollout/ep_rew_mean"]) == pytest.approx(np.mean(returns[:n]))
        assert float(row["rollout/ep_len_mean"]) == 60.0
        assert float(row["rollout/success_rate"]) == 0.0  # truncated every time
        assert float(row["rollout/collision_rate"]) == 0.0
        assert float(row["train/td_error"]) == pytest.approx(td[120 * k : 120 * (k + 1)].mean())
    assert float(rows[-1]["train/critic_rate"]) == pytest.approx(agent.arrays.beta.mean())
    visited = np.mean(agent.arrays.counts.sum(axis=1) > 0)
    assert float(rows[-1]["train/rules_visited"]) == pytest.approx(visited)
    assert int(rows[-1]["time/fps"]) > 0


def test_sb3_logger_gets_the_same_numbers_as_the_builtin_one(tmp_path) -> None:
    pytest.importorskip("stable_baselines3")
    from stable_baselines3.common.logger import configure

    run_logged(facl_logger.configure(tmp_path / "ours", ["csv"]))
    run_logged(configure(str(tmp_path / "sb3"), ["csv"]))
    ours = read_rows(tmp_path / "ours" / "progress.csv")
    theirs = read_rows(tmp_path / "sb3" / "progress.csv")
    assert len(ours) == len(theirs) == 5
    assert set(ours[0]) == set(theirs[0]) == set(facl_logger.KEYS)
    for key in STEADY:
        np.testing.assert_allclose([float(r[key]) for r in ours],
                                   [float(r[key]) for r in theirs], err_msg=key)  # fmt: skip


def test_verbose_prints_sb3s_table_and_quiet_prints_nothing(capsys) -> None:
    FACL(gym.make(GOAL, **SHORT), seed=0, verbose=1).learn(240, log_interval=2)
    out = capsys.readouterr().out
    assert out.count("| rollout/") == 2 and out.count("|    td_error") == 2
    assert "ep_rew_mean" in out and "total_timesteps | 240" in out
    FACL(gym.make(GOAL, **SHORT), seed=0).learn(240, log_interval=2)
    assert capsys.readouterr().out == ""


def test_log_interval_none_and_log_every_n_timesteps(tmp_path) -> None:
    agent, _ = run_logged(facl_logger.configure(tmp_path / "none", ["csv"]), log_interval=None)
    assert (tmp_path / "none" / "progress.csv").read_text() == ""
    pytest.importorskip("stable_baselines3")
    from stable_baselines3.common.callbacks import LogEveryNTimesteps

    agent = FACL(gym.make(GOAL, **SHORT), seed=0)
    agent.set_logger(facl_logger.configure(tmp_path / "every", ["csv"]))
    agent.learn(100, log_interval=None, callback=LogEveryNTimesteps(n_steps=25))
    rows = read_rows(tmp_path / "every" / "progress.csv")
    assert [int(r["time/total_timesteps"]) for r in rows] == [25, 50, 75, 100]


def test_tensorboard_log(tmp_path) -> None:
    pytest.importorskip("stable_baselines3")
    agent = FACL(gym.make(GOAL, **SHORT), seed=0, tensorboard_log=tmp_path)
    try:
        import tensorboard  # noqa: F401
    except ImportError:
        with pytest.raises(
            ImportError, match=r"needs tensorboard: pip install 'facl-nav\[tensorboard"
        ):
            agent.learn(10)
        return
    agent.learn(240, log_interval=2)
    agent.learn(120, log_interval=2)  # continues the same run, as SB3 does without a reset
    agent.learn(120, log_interval=2, reset_num_timesteps=True)  # a new run
    assert sorted(p.name for p in tmp_path.iterdir()) == ["FACL_0", "FACL_1"]
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    events = EventAccumulator(str(tmp_path / "FACL_0"))
    events.Reload()
    tags = set(events.Tags()["scalars"])
    assert {"rollout/ep_rew_mean", "train/td_error", "time/fps"} <= tags
    assert "time/total_timesteps" not in tags  # excluded from TensorBoard, as in SB3
    assert [e.step for e in events.Scalars("rollout/ep_len_mean")] == [120, 240, 360]


def test_builtin_logger_formats_and_widening_csv(tmp_path) -> None:
    with pytest.raises(ValueError, match="stable_baselines3.common.logger.configure"):
        facl_logger.configure(tmp_path, ["stdout", "tensorboard"])
    with pytest.raises(ValueError, match="needs a folder"):
        facl_logger.configure(None, ["csv"])
    log = facl_logger.configure(tmp_path, ["csv"])
    log.record("a", 1)
    log.record("hidden", 5, exclude="csv")
    log.dump(1)
    log.record_mean("b", 2.0)
    log.record_mean("b", 4.0)
    log.record("a", 2)
    log.dump(2)
    assert (tmp_path / "progress.csv").read_text().splitlines() == ["a,b", "1,", "2,3.0"]
    assert facl_logger.writes_anything(log)
    assert not facl_logger.writes_anything(facl_logger.configure(None, []))


def test_without_sb3_facl_trains_and_logs_csv(tmp_path) -> None:
    script = textwrap.dedent(
        f"""
        import sys
        sys.modules["stable_baselines3"] = None  # as if the baselines extra were missing
        import gymnasium as gym
        from facl_nav import FACL
        from facl_nav.agents.logger import configure
        agent = FACL(gym.make("{GOAL}", max_episode_steps=60), seed=0)
        agent.set_logger(configure({str(tmp_path)!r}, ["csv", "stdout"]))
        agent.learn(240, log_interval=2, callback=lambda l, g: True)
        assert agent.get_env() is agent.env
        assert "torch" not in sys.modules
        try:
            FACL(gym.make("{GOAL}"), tensorboard_log={str(tmp_path)!r}).learn(5)
        except ImportError as exc:
            print("refused:", exc)
        """
    )
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert "refused: tensorboard_log needs Stable-Baselines3" in out.stdout
    assert "pip install 'facl-nav[baselines,tensorboard]'" in out.stdout
    assert out.stdout.count("|    ep_rew_mean") == 2
    rows = read_rows(tmp_path / "progress.csv")
    assert [int(r["time/total_timesteps"]) for r in rows] == [120, 240]
    assert set(rows[0]) == set(facl_logger.KEYS)
