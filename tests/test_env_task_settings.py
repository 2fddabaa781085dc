"""Both bodies take the same task settings: kwargs, ``version``, ``task_config``, conflicts;
the shared loop of :class:`facl_nav.envs.base.TaskEnv`."""

from __future__ import annotations

import copy
import math
import pickle
import time
import warnings
from collections.abc import Iterator

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env

import facl_nav
from facl_nav.envs.base import TaskEnv
from facl_nav.envs.nav_env import NavEnv
from facl_nav.envs.task_config import TaskConfig, TaskConfigError
from facl_nav.envs.tasks import Command, Reading, make_task
from facl_nav.evaluation import GOAL_DIRECTED_ENV_IDS, GOAL_FREE_ENV_IDS, is_goal_directed
from facl_nav.p2os.emulator import P2OSEmulator, RobotModel
from facl_nav.p2os.env import P2OSEnv

V1_IDS = {
    "facl_nav/GoalSeeking-v1": "goal_seeking",
    "facl_nav/ObstacleAvoidance-v1": "obstacle_avoidance",
    "facl_nav/FusedNavigation-v1": "fused",
}
STOP_SEQUENCE = [("STOP", None), ("VEL", 0), ("RVEL", 0), ("ENABLE", 0), ("CLOSE", None)]


@pytest.fixture
def emulator() -> Iterator[P2OSEmulator]:
    emu = P2OSEmulator(RobotModel("open_field", start=(5.0, 5.0, 0.0), sonars_per_sip=8))
    emu.listen("127.0.0.1", 0)
    with emu:
        yield emu


def commands(emu: P2OSEmulator) -> list[tuple[str, object]]:
    return [c for c in emu.model.commands() if c[0] != "PULSE"]


@pytest.mark.parametrize("env_id", sorted(V1_IDS))
def test_v1_ids_have_the_v1_config_and_the_v0_spec(env_id: str) -> None:
    env = gym.make(env_id)
    v0 = gym.make(env_id.replace("-v1", "-v0"))
    assert env.unwrapped.task_config == TaskConfig.make(V1_IDS[env_id], 1)
    assert v0.unwrapped.task_config == TaskConfig.make(V1_IDS[env_id], 0)
    assert env.spec.max_episode_steps == v0.spec.max_episode_steps == 1000
    assert env.spec.entry_point == v0.spec.entry_point
    assert env.observation_space == v0.observation_space and env.action_space == v0.action_space
    # same seed, same actions: the same world (only the reward may differ)
    o1, _ = env.reset(seed=4)
    o0, _ = v0.reset(seed=4)
    assert np.array_equal(o0, o1)
    env.action_space.seed(0)
    for _ in range(20):
        action = env.action_space.sample()
        a, b = env.step(action), v0.step(action)
        assert np.array_equal(a[0], b[0]) and a[2:4] == b[2:4]
        if a[2]:
            break


def test_older_versions_are_not_reported_out_of_date() -> None:
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        facl_nav.register_envs()  # idempotent; (re)installs its one filter in front
        for env_id in [*V1_IDS, "facl_nav/IndoorNavigation-v1"]:  # the fusion has a v2
            gym.make(env_id.replace("-v1", "-v0") if "Indoor" not in env_id else env_id)
            gym.make(env_id)
    assert not [w for w in caught if "out of date" in str(w.message)]


@pytest.mark.parametrize("action_type", ["continuous", "discrete"])
@pytest.mark.parametrize("env_id", sorted(V1_IDS))
def test_v1_ids_pass_the_gymnasium_and_sb3_checkers(env_id: str, action_type: str) -> None:
    sb3_checker = pytest.importorskip("stable_baselines3.common.env_checker")
    # made outside the error filter: gymnasium's make warns that a v1 id "is out of date"
    # once a v2 exists, and no facl-nav version is (registration.py)
    envs = [gym.make(env_id, action_type=action_type).unwrapped for _ in range(2)]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        gym_check_env(envs[0], skip_render_check=True)
        sb3_checker.check_env(envs[1], warn=True)


@pytest.mark.parametrize("env_id", sorted(V1_IDS))
def test_v1_ids_pickle_and_deepcopy_mid_episode(env_id: str) -> None:
    env = gym.make(env_id)
    env.reset(seed=7)
    env.action_space.seed(7)
    for _ in range(3):
        env.step(env.action_space.sample())
    clones = (pickle.loads(pickle.dumps(env)), copy.deepcopy(env))
    for clone in clones:
        assert clone.unwrapped.task_config == TaskConfig.make(V1_IDS[env_id], 1)
    # the clones go on as the original does, step for step, from where it stood
    for _ in range(5):
        action = env.action_space.sample()
        want = env.step(action)
        for clone in clones:
            got = clone.step(action)
            assert np.array_equal(want[0], got[0]) and want[1:4] == got[1:4]
            assert np.array_equal(clone.unwrapped.world.pose, env.unwrapped.world.pose)


def test_goal_directed_is_decided_by_the_task_for_every_version() -> None:
    assert "facl_nav/ObstacleAvoidance-v1" in GOAL_FREE_ENV_IDS
    assert {"facl_nav/GoalSeeking-v1", "facl_nav/FusedNavigation-v1"} <= GOAL_DIRECTED_ENV_IDS
    for env_id, name in V1_IDS.items():
        env = gym.make(env_id)
        assert is_goal_directed(env_id, env) == (name != "obstacle_avoidance")
        assert is_goal_directed(None, env) == (name != "obstacle_avoidance")  # from the task
    # the task wins over the id (here an avoidance task behind a goal-directed id)
    assert not is_goal_directed("facl_nav/FusedNavigation-v1", NavEnv(task="obstacle_avoidance"))


def test_both_bodies_are_task_envs() -> None:
    assert issubclass(NavEnv, TaskEnv) and issubclass(P2OSEnv, TaskEnv)
    # the loop is the base's alone: no body writes its own reset or step
    for cls in (NavEnv, P2OSEnv):
        assert "reset" not in vars(cls) and "step" not in vars(cls)
        for hook in ("_start_episode", "_execute"):
            assert hook in vars(cls), (cls, hook)


def test_sim_env_kwargs_make_the_config() -> None:
    env = gym.make(
        "facl_nav/FusedNavigation-v0", success_reward=5, close_radius=0.6, include_raw_sonar=True
    )
    cfg = env.unwrapped.task_config
    assert cfg == TaskConfig.make(
        "fused", 0, success_reward=5.0, close_radius=0.6, include_raw_sonar=True
    )
    assert env.unwrapped.task.close_radius == 0.6 and env.observation_space.shape == (14,)
    v1 = gym.make("facl_nav/FusedNavigation-v0", version=1).unwrapped.task_config
    assert v1 == TaskConfig.make("fused", 1)
    assert NavEnv().task_config == TaskConfig.make("fused")


@pytest.mark.parametrize("as_dict", [False, True])
def test_sim_env_takes_a_task_config(as_dict: bool) -> None:
    cfg = TaskConfig.make("fused", 1, success_reward=3.0, action_type="discrete")
    env = gym.make("facl_nav/FusedNavigation-v0", task_config=cfg.to_dict() if as_dict else cfg)
    assert env.unwrapped.task_config == cfg
    assert env.action_space == gym.spaces.Discrete(5)
    # an argument that agrees is fine, one that differs is a clear error
    same = gym.make("facl_nav/FusedNavigation-v0", task_config=cfg, success_reward=3)
    assert same.unwrapped.task_config == cfg
    with pytest.raises(TaskConfigError, match=r"success_reward=1\.0 \(task_config has 3\.0\)"):
        gym.make("facl_nav/FusedNavigation-v0", task_config=cfg, success_reward=1.0)
    with pytest.raises(TaskConfigError, match="task='goal_seeking' .*has 'fused'"):
        gym.make("facl_nav/GoalSeeking-v0", task_config=cfg)
    with pytest.raises(TaskConfigError, match="unknown task config keys"):
        gym.make("facl_nav/FusedNavigation-v0", task_config={"name": "fused", "speed": 1})


def test_base_env_bookkeeping_and_errors() -> None:
    with pytest.raises(RuntimeError, match=r"call reset\(\) before step\(\)"):
        NavEnv(task="obstacle_avoidance").step(np.zeros(1, dtype=np.float32))
    env = gym.make("facl_nav/ObstacleAvoidance-v0")
    env.reset(seed=0)
    base = env.unwrapped
    total = 0.0
    for _ in range(5):
        _, reward, terminated, _, info = env.step(np.array([0.3], dtype=np.float32))
        total += reward
        assert not terminated
    assert base.episode_steps == 5 and base.episode_return == pytest.approx(total)
    assert len(base.path) == 6 and base.path[-1] == tuple(info["pose"][:2])
    env.reset()
    assert base.episode_steps == 0 and base.episode_return == 0.0 and len(base.path) == 1


def test_sim_env_pickles_with_its_config() -> None:
    env = gym.make("facl_nav/FusedNavigation-v0", task_config=TaskConfig.make("fused", 1))
    env.reset(seed=2)
    env.step(np.array([0.2], dtype=np.float32))
    clone = pickle.loads(pickle.dumps(env))
    assert clone.unwrapped.task_config == env.unwrapped.task_config
    a = env.step(np.array([-0.4], dtype=np.float32))
    b = clone.step(np.array([-0.4], dtype=np.float32))
    assert np.array_equal(a[0], b[0]) and a[1] == b[1]


# --- the P2OS body ------------------------------------------------------------------------


@pytest.mark.timeout(60)
def test_p2os_env_with_version_1_and_reward_options(emulator: P2OSEmulator) -> None:
    env = gym.make(
        "facl_nav/P2OS-v0",
        task="fused",
        version=1,
        port=emulator.url,
        goal=(2.0, 1.0),
        goal_reward_mode="paper",
        avoidance_horizon=1.5,
        close_radius=0.5,
        success_reward=4.0,
        collision_reward=-2.0,
        max_trans_mm_s=100.0,
    )
    try:
        cfg = env.unwrapped.task_config
        assert cfg == TaskConfig.make(
            "fused",
            1,
            goal_reward_mode="paper",
            avoidance_horizon=1.5,
            close_radius=0.5,
            success_reward=4.0,
            collision_reward=-2.0,
        )
        assert env.unwrapped.task.avoidance_horizon == 1.5
        obs, info = env.reset()
        # replay the readings through a twin task of the same config: same rewards,
        # judged on the command as sent (clamped to 100 mm/s)
        twin = make_task(cfg)
        goal = np.array([2.0, 1.0])
        assert np.array_equal(twin.reset(Reading(info["sonar"], info["pose"], False), goal), obs)
        for k in range(4):
            obs, reward, _, _, info = env.step(np.array([0.5 if k % 2 else -0.5]))
            assert info["command"][1] <= 100.0
            expected = twin.step(
                Reading(info["sonar"], info["pose"], info["collision"]), Command(*info["command"])
            )
            assert expected.reward == reward and np.array_equal(expected.observation, obs)
        assert env.unwrapped.episode_steps == 4
    finally:
        env.close()


@pytest.mark.timeout(60)
def test_p2os_env_takes_a_task_config_and_refuses_conflicts(emulator: P2OSEmulator) -> None:
    cfg = TaskConfig.make("goal_seeking", 1, include_raw_sonar=True, success_reward=4.0)
    env = gym.make("facl_nav/P2OS-v0", task_config=cfg.to_dict(), port=emulator.url, goal=(1, 0))
    try:
        assert env.unwrapped.task_config == cfg
        obs, _ = env.reset()
        assert obs.shape == (10,)
        _, reward, _, _, info = env.step(np.array([0.0, 1.0], dtype=np.float32))
        assert info["command"] == (0.0, 350.0)
    finally:
        env.close()
    for bad in ({"version": 0}, {"task": "fused"}, {"success_reward": 0.0}):
        with pytest.raises(TaskConfigError, match="conflict"):
            gym.make("facl_nav/P2OS-v0", task_config=cfg, port=emulator.url, **bad)
    before = emulator.connections
    with pytest.raises(TaskConfigError, match="goal_reward_mode must be one of"):
        gym.make("facl_nav/P2OS-v0", task="fused", port=emulator.url, goal_reward_mode="x")
    assert emulator.connections == before  # nothing connects on invalid settings


@pytest.mark.timeout(60)
def test_p2os_env_closes_the_link_on_a_bad_reset_option(emulator: P2OSEmulator) -> None:
    env = gym.make("facl_nav/P2OS-v0", task="goal_seeking", port=emulator.url, goal=(1, 0))
    env.reset()
    env.step(np.array([0.0, 1.0], dtype=np.float32))
    with pytest.raises(ValueError, match="unknown reset options"):
        env.reset(options={"scenario": "corridor"})
    deadline = time.monotonic() + 2.0
    while commands(emulator)[-5:] != STOP_SEQUENCE and time.monotonic() < deadline:
        time.sleep(0.01)
    assert commands(emulator)[-5:] == STOP_SEQUENCE
    assert not emulator.model.is_open
    with pytest.raises(RuntimeError, match="closed"):
        env.reset()
    assert math.isfinite(env.unwrapped.episode_return)
