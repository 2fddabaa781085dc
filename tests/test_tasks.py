"""The paper's reward cases, on the functions and on hand-built scenarios in the env."""

import math

import gymnasium as gym
import numpy as np
import pytest

import facl_nav  # noqa: F401
from facl_nav.envs import tasks
from facl_nav.envs.tasks import (
    Command,
    Reading,
    avoidance_reward,
    frontal_speed,
    goal_reward,
    make_task,
    sonar_groups,
)

D1 = math.radians(1.0)


class TestGoalRewardFunction:
    def test_far_turning_towards_on_the_spot(self):
        assert goal_reward(0.5, -0.2, 0.0, close=False) == 1.0
        assert goal_reward(-0.5, 0.2, 0.0, close=False) == 1.0

    def test_far_turning_away_on_the_spot(self):
        assert goal_reward(0.5, 0.2, 0.0, close=False) == -1.0

    def test_far_aligned_and_moving(self):
        assert goal_reward(0.5 * D1, 0.0, 150.0, close=False) == 1.0
        assert goal_reward(-0.9 * D1, 0.3, 350.0, close=False) == 1.0

    def test_far_moving_not_aligned(self):
        assert goal_reward(2 * D1, -0.1, 350.0, close=False) == -1.0

    def test_far_still(self):
        assert goal_reward(0.5, 0.0, 0.0, close=False) == 0.0
        assert goal_reward(0.0, 0.3, 0.0, close=False) == 0.0

    def test_close_cases(self):
        assert goal_reward(0.5, -0.2, 0.0, close=True) == 1.0
        assert goal_reward(0.5 * D1, 0.0, 150.0, close=True) == -1.0
        assert goal_reward(0.5, 0.0, 0.0, close=True) == -1.0


def test_rotation_goal_reward_ignores_the_translation():
    from facl_nav.envs.tasks import rotation_goal_reward

    assert rotation_goal_reward(0.5, -0.2, close=False) == 1.0  # turning towards, moving
    assert rotation_goal_reward(0.5, 0.2, close=False) == -1.0
    assert rotation_goal_reward(0.5 * D1, 0.0, close=False) == 1.0
    assert rotation_goal_reward(0.5 * D1, 0.0, close=True) == -1.0
    task = make_task("fused", goal_reward_mode="rotation")
    far = Reading(np.full(8, 5.0), np.array([0.0, 0.0, 0.0]), False)
    task.reset(far, np.array([0.0, 5.0]))  # goal on the left
    turned = Reading(np.full(8, 5.0), np.array([0.0, 0.0, 0.1]), False)
    assert task.step(turned, Command(10.0, 350.0)).reward_terms["goal"] == 1.0
    with pytest.raises(ValueError, match="goal_reward_mode must be one of"):
        make_task("fused", goal_reward_mode="shaped")


class TestAvoidanceRewardFunction:
    def test_right_nearer_turn_left(self):
        g = [0.5, 2.0, 3.0, 3.0]  # right groups first
        assert avoidance_reward(g, 10.0) == 1.0
        assert avoidance_reward(g, -10.0) == -1.0
        assert avoidance_reward(g, 0.0) == -1.0

    def test_left_nearer_turn_right(self):
        g = [3.0, 3.0, 2.0, 0.4]
        assert avoidance_reward(g, -20.0) == 1.0
        assert avoidance_reward(g, 20.0) == -1.0

    def test_horizon_ignores_far_obstacles(self):
        g = [3.0, 3.0, 4.0, 4.0]  # right nearer, but both beyond 2 m
        assert avoidance_reward(g, 10.0) == 1.0
        assert avoidance_reward(g, 10.0, horizon=2.0) == -1.0
        assert avoidance_reward([1.0, 3.0, 4.0, 4.0], 10.0, horizon=2.0) == 1.0

    def test_equal_sides(self):
        assert avoidance_reward([5.0] * 4, 10.0) == -1.0
        assert avoidance_reward([5.0] * 4, -10.0) == -1.0


def test_sonar_groups_in_paper_order():
    sonar = np.array([0.8, 0.7, 0.6, 0.5, 0.4, 0.3, 0.2, 0.1])  # ring 0 (g90) .. 7 (d90)
    # min(d90=s7, d50=s6), min(d30=s5, d10=s4), min(g10=s3, g30=s2), min(g90=s0, g50=s1)
    assert sonar_groups(sonar) == pytest.approx([0.1, 0.3, 0.5, 0.7])


def test_frontal_speed_ramp():
    assert frontal_speed([5, 0.2, 5, 5]) == 0.0
    assert frontal_speed([5, 5, 5, 5]) == 350.0
    mid = 0.5 * (tasks.FRONTAL_STOP_DISTANCE + tasks.FRONTAL_FULL_SPEED_DISTANCE)
    assert frontal_speed([5, mid, 5, 5]) == pytest.approx(175.0)


def test_fusion_weights_rewards():
    task = make_task("fused")
    far = Reading(np.full(8, 5.0), np.array([0.0, 0.0, 0.0]), False)
    task.reset(far, np.array([5.0, 0.0]))
    result = task.step(far, Command(0.0, 350.0))  # aligned and moving: goal +1, avoid -1
    assert result.reward_terms == {"avoidance": -1.0, "goal": 1.0}
    assert result.reward == pytest.approx(0.7 * -1.0 + 0.3 * 1.0)


def _goal_env(start, goal):
    scenario = {"bounds": [0, 0, 10, 10], "obstacles": [], "start": start, "goal": goal}
    env = gym.make("facl_nav/GoalSeeking-v0", action_type="discrete", scenario=scenario)
    env.reset(seed=0)
    return env


def _index(rot, trans):
    return 3 * tasks.GOAL_ROTATIONS_DEG_S.index(rot) + tasks.GOAL_TRANSLATIONS_MM_S.index(trans)


class TestGoalRewardInEnv:
    def test_turning_towards_the_goal_on_the_spot(self):
        env = _goal_env([2, 5, math.pi / 2], [8, 5])  # goal on the right
        _, r, *_, info = env.step(_index(-20.0, 0.0))
        assert r == 1.0 and info["reward_terms"] == {"goal": 1.0}
        assert info["command"] == (-20.0, 0.0)

    def test_turning_away_on_the_spot(self):
        env = _goal_env([2, 5, math.pi / 2], [8, 5])
        assert env.step(_index(20.0, 0.0))[1] == -1.0

    def test_standing_still(self):
        env = _goal_env([2, 5, math.pi / 2], [8, 5])
        assert env.step(_index(0.0, 0.0))[1] == 0.0

    def test_aligned_and_moving(self):
        env = _goal_env([2, 5, 0.0], [8, 5])
        assert env.step(_index(0.0, 350.0))[1] == 1.0

    def test_moving_while_misaligned(self):
        env = _goal_env([2, 5, math.pi / 2], [8, 5])
        assert env.step(_index(0.0, 150.0))[1] == -1.0

    def test_close_to_the_goal(self):
        env = _goal_env([2, 5, math.pi / 2], [2.2, 5])
        _, r, terminated, _, info = env.step(_index(-10.0, 0.0))
        assert r == 1.0 and terminated and info["is_success"]
        env = _goal_env([2, 5, 0.0], [2.25, 5])
        _, r, terminated, _, info = env.step(_index(0.0, 150.0))
        assert r == -1.0 and info["is_success"]


class TestAvoidanceRewardInEnv:
    def _env(self, obstacle_y):
        box = [[3, obstacle_y], [7, obstacle_y], [7, obstacle_y + 0.5], [3, obstacle_y + 0.5]]
        scenario = {"bounds": [0, 0, 10, 10], "obstacles": [box], "start": [5, 5, 0], "goal": None}
        env = gym.make("facl_nav/ObstacleAvoidance-v0", action_type="discrete", scenario=scenario)
        obs, _ = env.reset(seed=0)
        return env, obs

    def test_obstacle_on_the_right(self):
        env, obs = self._env(3.9)  # below the robot: on its right
        assert min(obs[0], obs[1]) < min(obs[2], obs[3])
        assert env.step(4)[1] == 1.0  # +20 deg/s: away
        assert env.step(0)[1] == -1.0  # -20 deg/s: towards
        assert env.step(2)[1] == -1.0  # straight

    def test_obstacle_on_the_left(self):
        env, obs = self._env(5.6)
        assert min(obs[0], obs[1]) > min(obs[2], obs[3])
        assert env.step(1)[1] == 1.0
        assert env.step(3)[1] == -1.0


def test_terminal_reward_options_are_off_by_default_and_added_when_set():
    scenario = {
        "bounds": [0, 0, 10, 10],
        "obstacles": [],
        "start": [2.0, 5.0, 0.0],
        "goal": [2.2, 5],
    }
    env = gym.make("facl_nav/GoalSeeking-v0", action_type="discrete", scenario=scenario)
    env.reset(seed=0)
    _, r, terminated, _, info = env.step(_index(0.0, 150.0))
    assert terminated and r == -1.0 and "success" not in info["reward_terms"]
    env = gym.make(
        "facl_nav/GoalSeeking-v0", action_type="discrete", scenario=scenario, success_reward=10.0
    )
    env.reset(seed=0)
    _, r, terminated, _, info = env.step(_index(0.0, 150.0))
    assert r == 9.0 and info["reward_terms"]["success"] == 10.0
    wall = {"bounds": [0, 0, 10, 10], "obstacles": [], "start": [9.7, 5.0, 0.0], "goal": [1, 1]}
    env = gym.make(
        "facl_nav/GoalSeeking-v0", action_type="discrete", scenario=wall, collision_reward=-5.0
    )
    env.reset(seed=0)
    for _ in range(5):
        _, r, terminated, _, info = env.step(_index(0.0, 350.0))
        if terminated:
            break
    assert terminated and info["collision"] and r == -6.0  # -1 (moving, misaligned) - 5
    with pytest.raises(ValueError, match="success_reward must be a finite number"):
        make_task("fused", success_reward=float("nan"))
