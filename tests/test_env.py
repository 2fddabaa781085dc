"""The Gymnasium env: registration, checkers, episodes, determinism, pickling, rendering."""

import copy
import multiprocessing as mp
import pickle
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env

import facl_nav
from facl_nav.envs.scenarios import ScenarioError

IDS = ["facl_nav/GoalSeeking-v0", "facl_nav/ObstacleAvoidance-v0", "facl_nav/FusedNavigation-v0"]
ACTION_TYPES = ["continuous", "discrete"]
INFO_KEYS = {
    "pose",
    "sonar",
    "command",
    "collision",
    "is_success",
    "distance_to_goal",
    "reward_terms",
}


def test_registration_is_idempotent():
    facl_nav.register_envs()
    facl_nav.register_envs()
    for env_id in IDS:
        assert env_id in gym.registry


def _make_in_fresh_process(env_id, queue):
    import gymnasium

    env = gymnasium.make(f"facl_nav:{env_id}")
    obs, _ = env.reset(seed=0)
    queue.put((env.spec.id, obs.shape))


@pytest.mark.parametrize("env_id", IDS)
def test_make_with_module_prefix_in_a_spawned_process(env_id):
    ctx = mp.get_context("spawn")
    queue = ctx.Queue()
    proc = ctx.Process(target=_make_in_fresh_process, args=(env_id, queue))
    proc.start()
    try:
        spec_id, shape = queue.get(timeout=120)
        proc.join(timeout=30)
    finally:
        if proc.is_alive():  # never leave it behind if the test failed
            proc.kill()
            proc.join()
    assert spec_id == env_id and proc.exitcode == 0
    assert shape == gym.make(env_id).observation_space.shape


@pytest.mark.parametrize("action_type", ACTION_TYPES)
@pytest.mark.parametrize("env_id", IDS)
def test_gymnasium_and_sb3_checkers_pass_without_warnings(env_id, action_type):
    sb3_checker = pytest.importorskip("stable_baselines3.common.env_checker")
    # made outside the error filter: gymnasium's make warns that a v0 id "is out of date"
    # once a v1 exists, and the v0 ids are the paper's, not out of date (registration.py)
    envs = [gym.make(env_id, action_type=action_type).unwrapped for _ in range(2)]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        gym_check_env(envs[0], skip_render_check=True)
        sb3_checker.check_env(envs[1], warn=True)


@pytest.mark.parametrize("env_id", IDS)
def test_spaces_and_info(env_id):
    env = gym.make(env_id, include_raw_sonar=True)
    obs, info = env.reset(seed=1)
    n = {"facl_nav/GoalSeeking-v0": 2, "facl_nav/ObstacleAvoidance-v0": 4}.get(env_id, 6)
    assert obs.shape == (n + 8,) and obs.dtype == np.float32
    assert env.observation_space.contains(obs)
    assert INFO_KEYS <= set(info)
    obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
    assert env.observation_space.contains(obs) and INFO_KEYS <= set(info)
    assert info["sonar"].shape == (8,) and info["pose"].shape == (3,)
    assert np.allclose(obs[-8:], info["sonar"])


def test_observation_layout_of_fusion():
    env = gym.make("facl_nav/FusedNavigation-v0", scenario="u_dead_end")
    obs, info = env.reset(seed=0)
    sonar = info["sonar"]
    groups = [
        min(sonar[7], sonar[6]),
        min(sonar[5], sonar[4]),
        min(sonar[3], sonar[2]),
        min(sonar[0], sonar[1]),
    ]
    assert obs[:4] == pytest.approx(groups, rel=1e-6)
    x, y, th = info["pose"]
    gx, gy = env.unwrapped.goal
    assert obs[4] == pytest.approx(np.arctan2(gy - y, gx - x) - th, abs=1e-6)
    assert obs[5] == pytest.approx(np.hypot(gx - x, gy - y), rel=1e-6)
    assert info["distance_to_goal"] == pytest.approx(obs[5], rel=1e-6)


@pytest.mark.parametrize("env_id", IDS)
def test_same_seed_same_trajectory(env_id):
    def rollout(seed):
        env = gym.make(env_id)
        env.action_space.seed(seed)
        obs, _ = env.reset(seed=seed)
        out = [obs]
        for _ in range(300):
            obs, r, term, trunc, _ = env.step(env.action_space.sample())
            out.append(np.append(obs, r))
            if term or trunc:
                out.append(env.reset()[0])
        return np.concatenate(out)

    assert np.array_equal(rollout(3), rollout(3))
    assert not np.array_equal(rollout(3), rollout(4))


@pytest.mark.parametrize("clone", [pickle.loads, copy.deepcopy], ids=["pickle", "deepcopy"])
@pytest.mark.parametrize("env_id", IDS)
def test_pickle_and_deepcopy_mid_episode(env_id, clone):
    env = gym.make(env_id, sonar_noise_std=0.02, sonar_dropout=0.05)
    env.reset(seed=5)
    env.action_space.seed(5)
    for _ in range(15):
        env.step(env.action_space.sample())
    twin = clone(pickle.dumps(env)) if clone is pickle.loads else clone(env)
    actions = [env.action_space.sample() for _ in range(40)]
    for a in actions:
        a1, a2 = env.step(a), twin.step(a)
        assert np.array_equal(a1[0], a2[0]) and a1[1:4] == a2[1:4]
        if a1[2] or a1[3]:
            break


def test_make_vec():
    envs = gym.make_vec("facl_nav/FusedNavigation-v0", num_envs=2, vectorization_mode="sync")
    obs, _ = envs.reset(seed=0)
    assert obs.shape == (2, 6)
    obs, rewards, *_ = envs.step(envs.action_space.sample())
    assert rewards.shape == (2,)
    envs.close()


@pytest.mark.parametrize(
    "env_id, action_type, action, match",
    [
        ("facl_nav/GoalSeeking-v0", "continuous", np.zeros(3), r"shape \(2,\)"),
        ("facl_nav/GoalSeeking-v0", "continuous", np.array([np.nan, 0.0]), "finite"),
        ("facl_nav/FusedNavigation-v0", "continuous", np.array([np.inf]), "finite"),
        ("facl_nav/GoalSeeking-v0", "discrete", 21, r"out of range: allowed 0..20"),
        ("facl_nav/ObstacleAvoidance-v0", "discrete", -1, r"allowed 0..4"),
        ("facl_nav/ObstacleAvoidance-v0", "discrete", 1.5, "one integer"),
        ("facl_nav/ObstacleAvoidance-v0", "discrete", [1, 2], "one integer"),
    ],
)
def test_invalid_actions_raise_clear_errors(env_id, action_type, action, match):
    env = gym.make(env_id, action_type=action_type, disable_env_checker=True)
    env.reset(seed=0)
    with pytest.raises(ValueError, match=match):
        env.step(action)


def test_continuous_actions_are_clipped_and_mapped():
    env = gym.make("facl_nav/GoalSeeking-v0")
    env.reset(seed=0)
    info = env.step(np.array([5.0, -3.0], dtype=np.float32))[-1]
    assert info["command"] == (20.0, 0.0)
    info = env.step(np.array([-0.5, 1.0], dtype=np.float32))[-1]
    assert info["command"] == (-10.0, 350.0)


def test_bad_kwargs_and_options():
    with pytest.raises(ValueError, match="action_type"):
        gym.make("facl_nav/FusedNavigation-v0", action_type="hybrid")
    with pytest.raises(ValueError, match="render_mode"):
        gym.make("facl_nav/FusedNavigation-v0", render_mode="ascii")
    with pytest.raises(ScenarioError, match="inside obstacles"):
        gym.make(
            "facl_nav/FusedNavigation-v0",
            scenario={
                "bounds": [0, 0, 10, 10],
                "obstacles": [[[4, 4], [6, 4], [6, 6], [4, 6]]],
                "start": [5, 5, 0],
                "goal": [9, 9],
            },
        )
    env = gym.make("facl_nav/FusedNavigation-v0")
    with pytest.raises(ValueError, match="unknown reset options"):
        env.reset(options={"sceanrio": "corridor"})


def test_collision_terminates():
    env = gym.make(
        "facl_nav/GoalSeeking-v0",
        action_type="discrete",
        scenario={
            "bounds": [0, 0, 10, 10],
            "obstacles": [],
            "start": [9.0, 5.0, 0.0],
            "goal": [1, 1],
        },
    )
    env.reset(seed=0)
    for _ in range(50):
        _, _, terminated, truncated, info = env.step(3 * 3 + 2)  # straight at 350 mm/s
        if terminated:
            break
    assert terminated and info["collision"] and not info["is_success"]
    assert info["pose"][0] < 10.0 - 0.25 + 0.036


def test_goal_reached_terminates_with_success():
    env = gym.make(
        "facl_nav/FusedNavigation-v0",
        action_type="discrete",
        scenario={
            "bounds": [0, 0, 10, 10],
            "obstacles": [],
            "start": [2.0, 5.0, 0.0],
            "goal": [4, 5],
        },
    )
    env.reset(seed=0)
    for _ in range(100):
        _, _, terminated, truncated, info = env.step(2)  # straight on
        if terminated:
            break
    assert terminated and info["is_success"] and info["distance_to_goal"] < 0.3


def test_time_limit_truncates():
    env = gym.make(
        "facl_nav/ObstacleAvoidance-v0",
        action_type="discrete",
        max_episode_steps=20,
        scenario={"bounds": [0, 0, 10, 10], "obstacles": [], "start": [5, 5, 0], "goal": None},
    )
    env.reset(seed=0)
    for _ in range(20):
        _, _, terminated, truncated, info = env.step(4)  # spin on the spot
    assert truncated and not terminated and info["is_success"]


def test_reset_options_override_one_episode():
    env = gym.make("facl_nav/FusedNavigation-v0")
    _, info = env.reset(seed=0, options={"scenario": "corridor"})
    assert env.unwrapped.scenario.name == "corridor"
    assert info["pose"][:2] == pytest.approx([1.0, 3.0])
    _, info = env.reset(options={"scenario": "corridor", "start": [2.0, 3.0, 0.0]})
    assert info["pose"][:2] == pytest.approx([2.0, 3.0])
    env.reset()
    assert env.unwrapped.scenario.name == "random"


def test_randomized_starts_and_goals_for_goal_seeking():
    env = gym.make("facl_nav/GoalSeeking-v0")
    starts, goals = set(), set()
    for seed in range(5):
        starts.add(tuple(np.round(env.reset(seed=seed)[1]["pose"], 3)))
        goals.add(tuple(np.round(env.unwrapped.goal, 3)))
    assert len(starts) == 5 and len(goals) == 5
    assert (8.0, 8.0) not in goals  # not open_field's own goal


@pytest.mark.parametrize("env_id", IDS)
def test_rgb_array_rendering(env_id):
    env = gym.make(env_id, render_mode="rgb_array", scenario="u_dead_end")
    env.reset(seed=0)
    frame0 = env.render()
    for _ in range(10):
        env.step(env.action_space.sample())
    frame = env.render()
    assert frame.ndim == 3 and frame.shape[2] == 3 and frame.dtype == np.uint8
    assert frame.shape[0] > 100 and frame.std() > 0
    assert not np.array_equal(frame0, frame)  # the robot moved and its path is drawn
    env.close()


def test_human_rendering_headless():
    """``human`` shows in its window (SDL's dummy driver here) the frame ``rgb_array``
    returns for the same state, on reset and on every step, and close() shuts the display."""
    pygame = pytest.importorskip("pygame")

    def shown():
        surface = pygame.display.get_surface()
        assert surface is not None, "no window was opened"
        return np.transpose(pygame.surfarray.array3d(surface), (1, 0, 2))

    kwargs = {"scenario": "corridor", "action_type": "discrete"}
    human = gym.make("facl_nav/FusedNavigation-v0", render_mode="human", **kwargs)
    twin = gym.make("facl_nav/FusedNavigation-v0", render_mode="rgb_array", **kwargs)
    human.reset(seed=0)
    twin.reset(seed=0)
    first = twin.render()
    assert first.shape == (300, 600, 3)  # the 12 m x 6 m corridor at 50 px/m
    assert np.array_equal(shown(), first)  # reset rendered it
    for action in (4, 4, 2):
        human.step(action)
        twin.step(action)
    frame = twin.render()
    assert np.array_equal(shown(), frame) and not np.array_equal(frame, first)
    assert human.render() is None  # human mode draws, it returns nothing
    human.close()
    assert not pygame.display.get_init() and human.unwrapped._renderer is None
    twin.close()


def test_an_episode_after_a_collision_is_the_episode_of_a_fresh_env() -> None:
    """A reset after a collision leaves no contact behind (pymunk keeps the last one, and
    its push, for the next step): the seeded episode is the one a fresh env gives."""

    def drive(env: gym.Env, seed: int, steps: int) -> tuple[np.ndarray, dict]:
        env.reset(seed=seed)
        poses, info = [], {}
        for _ in range(steps):
            _, _, terminated, truncated, info = env.step(np.array([0.0, 1.0], np.float32))
            poses.append(info["pose"].copy())
            if terminated or truncated:
                break
        return np.array(poses), info

    env = gym.make("facl_nav/GoalSeeking-v1")
    _, info = drive(env, 0, 1000)  # straight ahead at full speed until the wall
    assert info["collision"]
    after_collision, _ = drive(env, 123, 40)
    fresh, _ = drive(gym.make("facl_nav/GoalSeeking-v1"), 123, 40)
    assert np.array_equal(after_collision, fresh)
