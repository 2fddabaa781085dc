"""FACL.learn with Stable-Baselines3's own callbacks, SB3's call order and locals, the
callable form, and the package-level imports."""

from __future__ import annotations

import os
import subprocess
import sys
import warnings
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import facl_nav
from facl_nav.agents.callbacks import STEP_LOCALS, as_callback
from facl_nav.agents.facl import FACL

pytest.importorskip("stable_baselines3")
from stable_baselines3.common.callbacks import (  # noqa: E402
    BaseCallback,
    CallbackList,
    CheckpointCallback,
    EvalCallback,
    StopTrainingOnMaxEpisodes,
    StopTrainingOnRewardThreshold,
)
from stable_baselines3.common.monitor import Monitor  # noqa: E402
from stable_baselines3.common.vec_env import DummyVecEnv  # noqa: E402

GOAL = "facl_nav/GoalSeeking-v1"
#: Episodes of at most 60 steps, so that a few hundred steps hold several of them.
SHORT = {"max_episode_steps": 60}


class Recorder(BaseCallback):
    """Records every call SB3 makes, and stops at ``stop_at`` calls of on_step."""

    def __init__(self, stop_at: int | None = None) -> None:
        super().__init__()
        self.stop_at = stop_at
        self.calls: list[str] = []
        self.steps: list[dict[str, Any]] = []
        self.start_locals: dict[str, Any] = {}

    def _init_callback(self) -> None:
        self.calls.append("init")

    def _on_training_start(self) -> None:
        self.calls.append("training_start")
        self.start_locals = dict(self.locals)

    def _on_rollout_start(self) -> None:
        self.calls.append("rollout_start")

    def _on_step(self) -> bool:
        self.calls.append("step")
        self.steps.append(
            {
                "n_calls": self.n_calls,
                "num_timesteps": self.num_timesteps,
                "keys": set(self.locals),
                **{k: self.locals[k] for k in ("new_obs", "rewards", "dones", "infos",
                                               "actions", "reward", "obs", "action")},
            }
        )  # fmt: skip
        return self.stop_at is None or self.n_calls < self.stop_at

    def _on_rollout_end(self) -> None:
        self.calls.append("rollout_end")

    def _on_training_end(self) -> None:
        self.calls.append("training_end")


def test_facl_is_importable_from_the_package_and_import_stays_light() -> None:
    from facl_nav.agents import FACL as from_agents

    assert facl_nav.FACL is FACL and from_agents is FACL
    code = (
        "import sys, facl_nav; "
        "print(sorted(m for m in ('numba', 'torch', 'stable_baselines3') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_callbacks_are_called_in_sb3_order_with_sb3_locals() -> None:
    env = gym.make(GOAL, **SHORT)
    agent = FACL(env, seed=0)
    agent.learn(100)  # callbacks see the step count carried over
    rec = Recorder()
    agent.learn(150, callback=rec)
    assert rec.model is agent and rec.training_env.num_envs == 1
    assert isinstance(agent.get_env(), DummyVecEnv) and agent.get_env().envs[0] is env
    assert rec.calls[:4] == ["init", "training_start", "rollout_start", "step"]
    assert rec.calls[-2:] == ["rollout_end", "training_end"]
    assert rec.calls.count("step") == rec.n_calls == 150
    assert rec.start_locals["total_timesteps"] == 250 and rec.start_locals["self"] is agent
    assert [s["num_timesteps"] for s in rec.steps] == list(range(101, 251))
    # one rollout per episode: 60-step episodes, 150 steps -> 3 episodes, the last unfinished
    assert rec.calls.count("rollout_start") == rec.calls.count("rollout_end") == 3
    ends = [i for i, c in enumerate(rec.calls) if c == "rollout_end"]
    assert all(rec.calls[i - 1] == "step" for i in ends)
    for s in rec.steps:
        assert set(STEP_LOCALS) <= s["keys"]
        assert s["new_obs"].shape == (1, 2) and s["rewards"].shape == (1,)
        assert s["dones"].shape == (1,) and len(s["infos"]) == 1
        assert s["actions"].shape == (1, 2) and s["rewards"][0] == np.float32(s["reward"])
        assert np.array_equal(s["new_obs"][0], s["obs"])
    done = [s for s in rec.steps if s["dones"][0]]
    assert len(done) == 2 and all(s["action"] is None for s in done)
    info = done[0]["infos"][0]
    assert info["TimeLimit.truncated"]
    assert np.array_equal(info["terminal_observation"], done[0]["obs"])
    assert "terminal_observation" not in rec.steps[0]["infos"][0]


def test_the_executed_action_is_the_one_in_actions() -> None:
    rec = Recorder()
    agent = FACL(gym.make(GOAL, **SHORT), seed=1)
    agent.learn(30, callback=rec)
    for before, now in zip(rec.steps, rec.steps[1:]):
        assert np.array_equal(now["actions"][0], before["action"])


def test_on_step_false_stops_without_rollout_end_as_in_sb3() -> None:
    rec = Recorder(stop_at=37)
    agent = FACL(gym.make(GOAL, **SHORT), seed=0).learn(1000, callback=rec)
    assert agent.num_timesteps == 37 and rec.n_calls == 37
    assert rec.calls[-2:] == ["step", "training_end"]


def test_lists_and_callback_list_call_every_callback_and_stop_if_one_says_so() -> None:
    a, b = Recorder(stop_at=20), Recorder()
    seen: list[int] = []
    agent = FACL(gym.make(GOAL, **SHORT), seed=0)
    agent.learn(500, callback=[a, b, lambda locals_, globals_: seen.append(1)])
    assert agent.num_timesteps == 20 and a.n_calls == b.n_calls == len(seen) == 20
    c = Recorder(stop_at=5)
    agent.learn(500, callback=CallbackList([Recorder(), c]))
    assert agent.num_timesteps == 25 and c.calls[-1] == "training_end"


def test_the_callable_form_stops_on_false_only() -> None:
    agent = FACL(gym.make(GOAL, **SHORT), seed=0)
    agent.learn(40, callback=lambda locals_, globals_: None)  # None goes on
    assert agent.num_timesteps == 40
    agent.learn(40, callback=lambda locals_, globals_: locals_["self"].num_timesteps < 50)
    assert agent.num_timesteps == 50
    with pytest.raises(TypeError, match="BaseCallback"):
        as_callback(3)


def test_checkpoint_callback_writes_models_that_load_by_the_callbacks_name(tmp_path) -> None:
    agent = FACL(gym.make(GOAL, **SHORT), seed=0)
    agent.learn(300, callback=CheckpointCallback(save_freq=100, save_path=str(tmp_path)))
    names = sorted(p.name for p in tmp_path.iterdir())
    assert names == [f"rl_model_{n}_steps.zip.npz" for n in (100, 200, 300)]
    again = FACL.load(tmp_path / "rl_model_300_steps.zip")  # the path the callback asked for
    assert again.num_timesteps == 300 and np.array_equal(again.arrays.q, agent.arrays.q)


def test_eval_callback_with_reward_threshold_stops_training_unchanged(tmp_path) -> None:
    eval_env = Monitor(gym.make(GOAL, **SHORT))
    stop = StopTrainingOnRewardThreshold(reward_threshold=-1e9)
    evaluate = EvalCallback(
        eval_env, callback_on_new_best=stop, n_eval_episodes=2, eval_freq=150,
        log_path=str(tmp_path), best_model_save_path=str(tmp_path), verbose=0,
    )  # fmt: skip
    agent = FACL(gym.make(GOAL, **SHORT), seed=0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no "training and eval env are not of the same type"
        agent.learn(5000, callback=evaluate)
    assert agent.num_timesteps == 150  # the first evaluation is a new best: stop
    assert np.isfinite(evaluate.best_mean_reward)
    with np.load(tmp_path / "evaluations.npz") as data:
        assert data["timesteps"].tolist() == [150] and data["results"].shape == (1, 2)
    best = FACL.load(tmp_path / "best_model")
    assert np.array_equal(best.arrays.q, agent.arrays.q)


def test_stop_on_max_episodes_reads_dones_and_num_envs() -> None:
    agent = FACL(gym.make(GOAL, **SHORT), seed=0)
    agent.learn(10_000, callback=StopTrainingOnMaxEpisodes(max_episodes=3))
    assert len(agent.episodes) == 3 and agent.num_timesteps == 180


def test_callbacks_do_not_change_what_is_learned(tmp_path) -> None:
    plain = FACL(gym.make(GOAL), seed=4).learn(1500)
    watched = FACL(gym.make(GOAL), seed=4)
    evaluate = EvalCallback(Monitor(gym.make(GOAL, **SHORT)), n_eval_episodes=2,
                            eval_freq=400, verbose=0)  # fmt: skip
    watched.learn(1500, callback=[evaluate, CheckpointCallback(500, str(tmp_path)), Recorder()])
    assert evaluate.n_calls == 1500
    assert np.array_equal(plain.arrays.q, watched.arrays.q)
    assert np.array_equal(plain.arrays.v, watched.arrays.v)
    assert plain.episodes == watched.episodes


def test_reset_num_timesteps_starts_the_counts_again() -> None:
    agent = FACL(gym.make(GOAL, **SHORT), seed=0).learn(130)
    assert agent.num_timesteps == 130 and len(agent.ep_info_buffer) == 2
    rec = Recorder()
    agent.learn(70, callback=rec, reset_num_timesteps=True)
    assert agent.num_timesteps == 70 and rec.start_locals["total_timesteps"] == 70
    assert len(agent.ep_info_buffer) == 1 and len(agent.episodes) == 3


def test_sb3_callbacks_need_no_changes_in_a_script(tmp_path: Path) -> None:
    """The README's pattern, run as a user would: a fresh interpreter, SB3's classes."""
    script = f"""
import gymnasium as gym
from stable_baselines3.common.callbacks import CheckpointCallback, EvalCallback
from stable_baselines3.common.monitor import Monitor
from facl_nav import FACL
agent = FACL(gym.make("{GOAL}", max_episode_steps=60), seed=0)
agent.learn(200, callback=[CheckpointCallback(100, {str(tmp_path)!r}),
                           EvalCallback(Monitor(gym.make("{GOAL}", max_episode_steps=60)),
                                        eval_freq=100, n_eval_episodes=1, verbose=0)])
print(agent.num_timesteps)
"""
    env = {**os.environ, "PYTHONWARNINGS": "error::UserWarning"}
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, env=env)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "200"
    assert (tmp_path / "rl_model_200_steps.zip.npz").exists()


def test_the_model_has_sb3s_attributes(tmp_path) -> None:
    agent = FACL(GOAL, seed=0, verbose=1)  # an env id, as SB3 takes one
    env = gym.make(GOAL)
    assert agent.env.spec.id == GOAL and agent.verbose == 1 and agent.n_envs == 1
    assert agent.observation_space == env.observation_space
    assert agent.action_space == env.action_space
    assert agent.get_vec_normalize_env() is None
    loaded = FACL.load(agent.save(tmp_path / "m"), verbose=2, tensorboard_log=str(tmp_path))
    assert loaded.get_env() is None and loaded.verbose == 2
    assert loaded.tensorboard_log == str(tmp_path)
    assert loaded.observation_space == env.observation_space
    assert FACL.load(tmp_path / "m", device="cpu").num_timesteps == 0  # SB3's keyword
    with pytest.raises(TypeError, match="fast, verbose, tensorboard_log, device"):
        FACL.load(tmp_path / "m", policy_kwargs={})
