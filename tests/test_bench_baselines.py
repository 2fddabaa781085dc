"""The SB3 side of the benchmark: the hyperparameter table and the model factory."""

from __future__ import annotations

import json

import gymnasium as gym
import numpy as np
import pytest

import facl_nav  # noqa: F401  (registers the env ids)
from facl_nav.agents import baselines


def test_table_covers_every_algorithm_and_task() -> None:
    for algo in baselines.ALGORITHMS:
        assert set(baselines.HYPERPARAMS[algo]) == set(baselines.TASKS)
        assert set(baselines.ACTION_TYPES[algo]) == set(baselines.TASKS)
        for env_id in baselines.TASK_IDS:
            params = baselines.hyperparameters(algo, env_id)
            json.dumps(baselines.describe_hyperparameters(params))  # recordable
            assert baselines.action_type(algo, env_id) in ("discrete", "continuous")
    assert {baselines.action_type("dqn", t) for t in baselines.TASK_IDS} == {"discrete"}
    for algo in ("sac", "td3"):
        assert {baselines.action_type(algo, t) for t in baselines.TASK_IDS} == {"continuous"}
    # DQN is not run with SB3's defaults (which do not learn small tasks).
    dqn = baselines.hyperparameters("dqn", baselines.GOAL)
    assert dqn["learning_starts"] == 1000 and dqn["train_freq"] == 16
    assert dqn["target_update_interval"] == 600
    # A copy: editing it does not edit the table.
    dqn["train_freq"] = 1
    assert baselines.hyperparameters("dqn", baselines.GOAL)["train_freq"] == 16


V0_V1_TWINS = [
    ("facl_nav/GoalSeeking-v0", "facl_nav/GoalSeeking-v1", "goal_seeking"),
    ("facl_nav/ObstacleAvoidance-v0", "facl_nav/ObstacleAvoidance-v1", "obstacle_avoidance"),
    ("facl_nav/FusedNavigation-v0", "facl_nav/FusedNavigation-v1", "fused"),
]


@pytest.mark.parametrize("v0, v1, task", V0_V1_TWINS)
@pytest.mark.parametrize("algo", ["ppo", "dqn", "a2c", "sac", "td3"])
def test_both_versions_of_a_behaviour_get_its_table_entry(
    algo: str, v0: str, v1: str, task: str
) -> None:
    assert baselines.task_of(v0) == baselines.task_of(v1) == task
    entry = baselines.HYPERPARAMS[algo][task]
    for env_id in (v0, v1):
        params = baselines.hyperparameters(algo, env_id)
        assert baselines.describe_hyperparameters(params) == (
            baselines.describe_hyperparameters(entry)
        )
        assert baselines.action_type(algo, env_id) == baselines.ACTION_TYPES[algo][task]


def test_the_project_table_is_not_the_default_on_v1() -> None:
    # The entries that differ from the zoo base: a v1 id must not silently get the base.
    assert baselines.hyperparameters("ppo", "facl_nav/GoalSeeking-v1")["gamma"] == 0.99
    assert baselines.hyperparameters("ppo", "facl_nav/ObstacleAvoidance-v1")["ent_coef"] == 0.01
    for algo in ("ppo", "dqn"):  # FACL's discount, under which arriving is the optimum
        assert baselines.hyperparameters(algo, "facl_nav/FusedNavigation-v1")["gamma"] == 0.9
        assert baselines.hyperparameters(algo, "facl_nav/FusedNavigation-v0")["gamma"] == 0.9
    assert baselines.action_type("ppo", "facl_nav/FusedNavigation-v1") == "continuous"


def test_behaviour_from_make_kwargs_an_env_or_nothing() -> None:
    # P2OS takes its behaviour at gym.make; a facl-nav id without one is the default (fused).
    assert baselines.task_of("facl_nav/P2OS-v0", {"task": "goal_seeking"}) == "goal_seeking"
    config = {"task_config": {"name": "obstacle_avoidance"}}
    assert baselines.task_of("facl_nav/P2OS-v0", config) == "obstacle_avoidance"
    assert baselines.task_of("facl_nav/P2OS-v0") == "fused"
    params = baselines.hyperparameters("ppo", "facl_nav/P2OS-v0", {"task": "goal_seeking"})
    assert params["gamma"] == 0.99
    env = gym.make("facl_nav/ObstacleAvoidance-v1", action_type="discrete")
    assert baselines.task_of(env=env) == "obstacle_avoidance"
    assert baselines.task_of("fused") == "fused"
    # Not a facl-nav behaviour: the zoo bases.
    for env_id in ("CartPole-v1", "facl_nav/Nope-v0", None):
        assert baselines.task_of(env_id) is None
        assert baselines.hyperparameters("ppo", env_id)["gamma"] == 0.98
        assert baselines.action_type("sac", env_id) == "continuous"


def test_make_baseline_on_a_v1_id_and_on_an_env_uses_the_behaviour() -> None:
    model = baselines.make_baseline("ppo", "facl_nav/ObstacleAvoidance-v1", seed=0)
    info = baselines.baseline_info(model)
    assert info["task"] == "obstacle_avoidance" and info["hyperparameters"]["ent_coef"] == 0.01
    assert isinstance(model.action_space, gym.spaces.Discrete)
    env = gym.make("facl_nav/FusedNavigation-v1", action_type="continuous")
    model = baselines.make_baseline("ppo", env, seed=0)
    assert baselines.baseline_info(model)["task"] == "fused"
    assert baselines.baseline_info(model)["hyperparameters"]["gamma"] == baselines.FUSION_GAMMA


def test_linear_schedule_is_recorded_by_name() -> None:
    params = baselines.hyperparameters("ppo", baselines.AVOID)
    assert params["learning_rate"](1.0) == pytest.approx(1e-3)
    assert params["learning_rate"](0.5) == pytest.approx(5e-4)
    assert baselines.describe_hyperparameters(params)["learning_rate"] == "lin_0.001"


@pytest.mark.parametrize("algo", ["ppo", "dqn", "a2c", "sac", "td3"])
def test_make_baseline_on_cpu_with_fixed_threads(algo: str) -> None:
    model = baselines.make_baseline(algo, baselines.FUSED, seed=3, torch_threads=1)
    assert str(model.device) == "cpu"
    info = baselines.baseline_info(model)
    assert info["torch_threads"] == 1 and info["env_id"] == baselines.FUSED
    assert model.get_env().num_envs == baselines.hyperparameters(algo, baselines.FUSED)["n_envs"]
    expected = gym.spaces.Discrete if baselines.action_type(algo, baselines.FUSED) == "discrete" \
        else gym.spaces.Box  # fmt: skip
    assert isinstance(model.action_space, expected)
    # Observations are rescaled to [-1, 1].
    assert np.all(model.observation_space.low == -1) and np.all(model.observation_space.high == 1)


def test_make_baseline_errors() -> None:
    with pytest.raises(ValueError, match="unknown SB3 algorithm 'ddpg'; allowed: ppo, dqn"):
        baselines.make_baseline("ddpg", baselines.GOAL, seed=0)
    env = gym.make(baselines.AVOID, action_type="discrete")
    with pytest.raises(ValueError, match="n_envs > 1"):
        baselines.make_baseline("ppo", env, seed=0, n_envs=2)
    with pytest.raises(ValueError, match="torch threads"):
        baselines.configure_torch(0)


def test_stop_at_budget_is_exact() -> None:
    model = baselines.make_baseline("dqn", baselines.AVOID, seed=0)
    model.learn(total_timesteps=10_000, callback=baselines.stop_at_budget(37))
    assert model.num_timesteps == 37
