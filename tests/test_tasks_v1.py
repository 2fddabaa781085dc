"""The v1 reward options on hand-built readings: when the avoidance term speaks."""

import math

import numpy as np
import pytest

from facl_nav.envs.task_config import TaskConfig, TaskConfigError
from facl_nav.envs.tasks import Command, Reading, make_task

CLEAR = 5.0


def _sonar(right: float, front_right: float, front_left: float, left: float) -> np.ndarray:
    """8 ranges whose groups read (right side, right front, left front, left side) m."""
    # ring index 0..7 = g90, g50, g30, g10, d10, d30, d50, d90
    return np.array([left, left, front_left, front_left, front_right, front_right, right, right])


def _avoidance_term(sonar: np.ndarray, rot: float, goal: tuple[float, float], **options) -> float:
    task = make_task("fused", **options)
    task.reset(Reading(sonar, np.zeros(3), False), np.array(goal))
    # The robot turns by rot * 0.1 s in place; the term judges the state it acted in.
    after = Reading(sonar, np.array([0.0, 0.0, math.radians(rot) * 0.1]), False)
    return task.step(after, Command(rot, 0.0)).reward_terms["avoidance"]


def test_avoidance_range_silences_the_term_in_the_open():
    far_goal = (6.0, 0.0)
    open_space = _sonar(1.0, 1.2, 1.5, 2.0)
    assert _avoidance_term(open_space, 10.0, far_goal) == 1.0  # paper: right is nearer
    assert _avoidance_term(open_space, -10.0, far_goal) == -1.0
    for rot in (-20.0, 0.0, 20.0):
        assert _avoidance_term(open_space, rot, far_goal, avoidance_range=(0.8, 0.45)) == 0.0
    # An obstacle 0.6 m ahead on the right (front under 0.8 m): the term speaks, +-1.
    blocked = _sonar(2.0, 0.6, 0.9, 2.0)
    assert _avoidance_term(blocked, 10.0, far_goal, avoidance_range=(0.8, 0.45)) == 1.0
    assert _avoidance_term(blocked, -10.0, far_goal, avoidance_range=(0.8, 0.45)) == -1.0
    # A side group under 0.45 m (left): turning right is turning away.
    side = _sonar(CLEAR, CLEAR, CLEAR, 0.4)
    assert _avoidance_term(side, -20.0, far_goal, avoidance_range=(0.8, 0.45)) == 1.0


def test_goal_first_ignores_obstacles_beyond_a_goal_ahead():
    blocked = _sonar(2.0, 0.6, 0.9, 2.0)
    near_goal_ahead = (0.4, 0.1)  # 0.41 m, nearer than every group (0.6 m) by > 0.1 m
    assert _avoidance_term(blocked, -10.0, near_goal_ahead) == -1.0  # paper
    assert _avoidance_term(blocked, -10.0, near_goal_ahead, goal_first=True) == 0.0
    behind = (-0.4, 0.0)  # as near, but behind the robot: the obstacle counts
    assert _avoidance_term(blocked, -10.0, behind, goal_first=True) == -1.0
    farther = (0.55, 0.0)  # ahead, but not 0.1 m nearer than the obstacle
    assert _avoidance_term(blocked, -10.0, farther, goal_first=True) == -1.0


def test_version_1_fusion_departs_only_by_named_options():
    v0, v1 = TaskConfig.make("fused", 0), TaskConfig.make("fused", 1)
    assert v0.avoidance_range is None and v0.goal_first is False
    changed = set(v0.differences(v1)) - {"version"}
    assert changed and changed <= {
        "avoidance_range", "goal_first", "goal_reward_mode", "avoidance_horizon",
        "success_reward", "collision_reward",
    }  # fmt: skip
    assert TaskConfig.from_dict(v1.to_dict()) == v1
    assert v1.to_dict()["avoidance_range"] == list(v1.avoidance_range or []) or (
        v1.avoidance_range is None
    )


@pytest.mark.parametrize("bad", [(0.8,), (0.8, -1.0), (0.8, float("nan")), "far", 3])
def test_bad_avoidance_range_is_refused(bad):
    with pytest.raises(TaskConfigError, match="avoidance_range must be None or two finite"):
        TaskConfig.make("fused", avoidance_range=bad)
    with pytest.raises(TaskConfigError, match="goal_first must be True or False"):
        TaskConfig.make("fused", goal_first="yes")
