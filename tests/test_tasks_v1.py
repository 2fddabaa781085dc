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
    assert changed == {
        "avoidance_range", "goal_first", "min_turn_deg_s", "goal_reward_mode",
        "success_reward", "collision_reward",
    }  # fmt: skip
    assert TaskConfig.from_dict(v1.to_dict()) == v1
    assert v1.to_dict()["avoidance_range"] == [0.8, 0.45]  # JSON-plain, a tuple in the config


@pytest.mark.parametrize("bad", [(0.8,), (0.8, -1.0), (0.8, float("nan")), "far", 3])
def test_bad_avoidance_range_is_refused(bad):
    with pytest.raises(TaskConfigError, match="avoidance_range must be None or two finite"):
        TaskConfig.make("fused", avoidance_range=bad)
    with pytest.raises(TaskConfigError, match="goal_first must be True or False"):
        TaskConfig.make("fused", goal_first="yes")


def test_goal_seeking_idle_and_speed_scaled_cases():
    from facl_nav.envs.tasks import goal_reward

    d1 = math.radians(1.0)
    assert goal_reward(0.5, 0.0, 0.0, close=False) == 0.0  # the paper's "still"
    assert goal_reward(0.5, 0.0, 0.0, close=False, idle_reward=-1.0) == -1.0
    assert goal_reward(0.5 * d1, 0.0, 150.0, close=False) == 1.0
    assert goal_reward(0.5 * d1, 0.0, 175.0, close=False, speed_scaled=True) == 0.5
    assert goal_reward(0.5 * d1, 0.0, 350.0, close=False, speed_scaled=True) == 1.0
    # The other cases are the paper's.
    assert goal_reward(0.5, -0.2, 0.0, close=False, idle_reward=-1.0, speed_scaled=True) == 1.0
    assert goal_reward(2 * d1, -0.1, 350.0, close=False, speed_scaled=True) == -1.0


def _avoid_step(before: np.ndarray, after: np.ndarray, rot: float, trans: float, **options):
    task = make_task("obstacle_avoidance", **options)
    task.reset(Reading(before, np.zeros(3), False), None)
    return task.step(Reading(after, np.zeros(3), False), Command(rot, trans)).reward_terms[
        "avoidance"
    ]


def test_min_turn_counts_a_small_rotation_as_none():
    groups = _sonar(0.5, 0.9, 1.2, 1.5)  # right nearer: turning left (+) is away
    assert _avoid_step(groups, groups, 3.0, 200.0) == 1.0  # paper: any positive rotation
    assert _avoid_step(groups, groups, 3.0, 200.0, min_turn_deg_s=5.0) == -1.0
    assert _avoid_step(groups, groups, 6.0, 200.0, min_turn_deg_s=5.0) == 1.0


def test_escape_rule_while_the_frontal_law_holds_the_robot():
    pocket = _sonar(0.3, 0.22, 0.24, 0.6)  # right nearer: the paper pays turning left
    opened = _sonar(0.3, 0.35, 0.40, 0.6)  # after a turn the front reads farther
    closed = _sonar(0.3, 0.20, 0.21, 0.6)
    options = {"escape_speed_mm_s": 35.0, "min_turn_deg_s": 5.0}
    assert _avoid_step(pocket, closed, 10.0, 0.0) == 1.0  # paper: turning away, stuck
    assert _avoid_step(pocket, closed, 10.0, 0.0, **options) == -1.0
    assert _avoid_step(pocket, opened, -10.0, 0.0, **options) == 1.0  # towards, but opening
    assert _avoid_step(pocket, opened, 2.0, 0.0, **options) == -1.0  # no turn
    # Moving faster than 35 mm/s: the paper's rule again.
    assert _avoid_step(pocket, closed, 10.0, 100.0, **options) == 1.0


def test_v1_defaults_are_the_named_departures():
    goal = TaskConfig.make("goal_seeking", 1)
    assert (goal.idle_reward, goal.speed_scaled_alignment) == (-1.0, True)
    avoid = TaskConfig.make("obstacle_avoidance", 1)
    assert (avoid.min_turn_deg_s, avoid.escape_speed_mm_s, avoid.collision_reward) == (
        5.0, 35.0, -10.0,
    )  # fmt: skip
    for name in ("goal_seeking", "obstacle_avoidance", "fused"):
        v0 = TaskConfig.make(name, 0)
        assert (v0.idle_reward, v0.min_turn_deg_s, v0.escape_speed_mm_s) == (0.0, 0.0, None)
    with pytest.raises(TaskConfigError, match="min_turn_deg_s must be a finite number >= 0"):
        TaskConfig.make("obstacle_avoidance", min_turn_deg_s=-1.0)


def test_facl_takes_the_preset_of_the_env_id(tmp_path):
    import gymnasium as gym

    import facl_nav  # noqa: F401
    from facl_nav.agents.facl import FACL

    assert FACL(gym.make("facl_nav/GoalSeeking-v1"), seed=0).params.s_p == 0.3
    assert FACL(gym.make("facl_nav/GoalSeeking-v0"), seed=0).params.s_p == 0.1
    fused = FACL(gym.make("facl_nav/FusedNavigation-v1"), seed=0)
    peaks = {p.name: p.peaks for p in fused.fis.partitions}
    assert fused.fis.n_rules == 216 and peaks["min_d30_d10"] == (0.4, 0.8)
    assert peaks["min_d90_d50"] == peaks["min_g90_g50"] == (0.3, 0.6, 1.2)
    assert peaks["theta_rb"] == pytest.approx((-math.radians(25), 0.0, math.radians(25)))
    assert (fused.params.theta, fused.params.s_p) == (20.0, 0.9)  # the paper's fusion values
    paper = FACL(gym.make("facl_nav/FusedNavigation-v0"), seed=0)
    paper_peaks = {p.name: p.peaks for p in paper.fis.partitions}
    assert paper_peaks["min_d30_d10"] == (0.5, 1.8)
    assert paper_peaks["min_d90_d50"] == (0.35, 0.8, 1.6)
    loaded = FACL.load(fused.save(tmp_path / "fused.npz"))
    assert {p.name: p.peaks for p in loaded.fis.partitions} == peaks
    assert loaded.task_config == fused.task_config and loaded.task_config.version == 1
