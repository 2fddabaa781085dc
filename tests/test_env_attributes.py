"""The envs' documented read-only attributes: what a user reads to draw or log an episode."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import facl_nav  # noqa: F401
from facl_nav.envs.base import TaskEnv
from facl_nav.envs.nav_env import NavEnv
from facl_nav.envs.scenarios import Scenario
from facl_nav.envs.tasks import Command, Task
from facl_nav.envs.world import World

FUSED = "facl_nav/FusedNavigation-v1"
AVOID = "facl_nav/ObstacleAvoidance-v1"
#: TaskEnv's and NavEnv's public properties.
PROPERTIES = {
    TaskEnv: ("task", "task_config", "goal", "start", "pose", "poses", "path", "reading",
              "last_command", "episode_steps", "episode_return"),
    NavEnv: ("world", "scenario", "random_maps", "randomize", "map_options", "sonar_options"),
}  # fmt: skip


def run(env_id: str, steps: int, seed: int = 0, **kwargs):
    env = gym.make(env_id, **kwargs)
    obs, info = env.reset(seed=seed)
    infos, rewards = [info], []
    for _ in range(steps):
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        infos.append(info)
        rewards.append(reward)
        if terminated or truncated:
            break
    return env.unwrapped, infos, rewards


def test_before_the_first_reset_the_episode_is_empty() -> None:
    env = gym.make(FUSED).unwrapped
    assert isinstance(env.task, Task) and env.task_config is env.task.config
    assert env.goal is None and env.start is None and env.pose is None
    assert env.poses.shape == (0, 3) and env.path == [] and env.reading is None
    assert env.world is None and env.scenario is None
    assert env.episode_steps == 0 and env.episode_return == 0.0
    assert env.random_maps and not env.randomize
    assert env.sonar_options == {"rays_per_beam": 5, "sonar_noise_std": 0.0, "sonar_dropout": 0.0}


def test_an_episode_is_described_by_the_properties() -> None:
    env, infos, rewards = run(FUSED, 40)
    n = len(rewards)
    assert isinstance(env.world, World) and isinstance(env.scenario, Scenario)
    assert env.poses.shape == (n + 1, 3) and env.episode_steps == n
    np.testing.assert_array_equal(env.poses, np.array([i["pose"] for i in infos]))
    assert env.path == [(p[0], p[1]) for p in env.poses]
    np.testing.assert_array_equal(env.pose, infos[-1]["pose"])
    np.testing.assert_array_equal(env.start, infos[0]["pose"])
    np.testing.assert_allclose(env.start[:2], env.scenario.start[:2])
    assert math.isclose(math.cos(env.start[2] - env.scenario.start[2]), 1.0)
    np.testing.assert_array_equal(env.goal, env.scenario.goal)
    distance = math.hypot(*(env.goal - env.pose[:2]))
    assert distance == pytest.approx(infos[-1]["distance_to_goal"])
    np.testing.assert_array_equal(env.reading.sonar, infos[-1]["sonar"])
    assert env.reading.collision == infos[-1]["collision"]
    assert isinstance(env.last_command, Command)
    command = (env.last_command.rot_deg_s, env.last_command.trans_mm_s)
    np.testing.assert_allclose(command, infos[-1]["command"])
    assert env.episode_return == pytest.approx(sum(rewards))
    assert np.all(np.abs(env.poses[:, 2]) <= math.pi)
    xmin, ymin, xmax, ymax = env.scenario.bounds
    assert np.all((env.poses[:, 0] > xmin) & (env.poses[:, 0] < xmax))
    assert np.all((env.poses[:, 1] > ymin) & (env.poses[:, 1] < ymax))
    env.reset(seed=1)
    assert env.poses.shape == (1, 3) and env.episode_steps == 0 and env.episode_return == 0
    assert env.last_command == Command(0.0, 0.0)


def test_the_properties_are_read_only_and_give_copies() -> None:
    env, _, _ = run(FUSED, 5)
    for name in ("goal", "path", "world", "scenario", "task", "poses", "episode_steps"):
        with pytest.raises(AttributeError):
            setattr(env, name, None)
    goal, poses, path = env.goal, env.poses, env.path
    goal[:] = 99.0
    poses[:] = 99.0
    path.clear()
    assert not np.any(env.goal == 99.0) and not np.any(env.poses == 99.0)
    assert len(env.path) == 6
    options = env.map_options
    options["n_obstacles"] = -1
    assert env.map_options != options


def test_avoidance_ignores_the_goal_and_fixed_scenarios_keep_their_own() -> None:
    env, infos, _ = run(AVOID, 3)
    assert not env.task.uses_goal and len(env.path) == 4
    np.testing.assert_array_equal(env.goal, env.scenario.goal)  # a random map's, unused
    env, _, _ = run(AVOID, 3, scenario={"bounds": [0, 0, 5, 5], "start": [1, 1, 0]})
    assert env.scenario.goal is None and env.goal is None
    env, _, _ = run("facl_nav/GoalSeeking-v1", 3, scenario="cluttered")
    assert env.scenario.name == "cluttered" and not env.random_maps and not env.randomize
    np.testing.assert_array_equal(env.goal, env.scenario.goal)


@pytest.mark.parametrize("cls", list(PROPERTIES))
def test_every_public_property_is_documented_with_its_units(cls) -> None:
    for name in PROPERTIES[cls]:
        prop = getattr(cls, name)
        assert isinstance(prop, property) and prop.fset is None, name
        assert prop.__doc__ and len(prop.__doc__.split()) >= 5, name
    for name in ("goal", "start", "pose", "poses", "path"):
        assert " m" in getattr(TaskEnv, name).__doc__, name
    assert "rad" in TaskEnv.poses.__doc__ and "deg/s" in TaskEnv.last_command.__doc__
