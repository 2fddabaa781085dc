"""The fusion's version 2: v1's reward on the P2-DX's faster action."""

import math

import gymnasium as gym
import numpy as np
import pytest

import facl_nav  # noqa: F401  (registers the ids)
from facl_nav.envs.task_config import VERSION_DEFAULTS, TaskConfig, TaskConfigError
from facl_nav.envs.tasks import frontal_speed

OPEN = {"bounds": [0, 0, 10, 10], "obstacles": [], "start": [5, 5, 0], "goal": [9, 9]}


def test_v2_is_v1_but_for_the_action():
    v1, v2 = VERSION_DEFAULTS[("fused", 1)], VERSION_DEFAULTS[("fused", 2)]
    assert {k for k in v1 if v1[k] != v2[k]} == {"max_rotation_deg_s", "turn_slowdown"}
    assert (v1["max_rotation_deg_s"], v1["turn_slowdown"]) == (20.0, 0.0)
    assert (v2["max_rotation_deg_s"], v2["turn_slowdown"]) == (60.0, 1.0)
    for env_id, family in (("FusedNavigation-v2", None), ("IndoorNavigation-v2", "indoor")):
        env = gym.make(f"facl_nav/{env_id}")
        assert env.unwrapped.task_config == TaskConfig.make("fused", 2)
        assert env.unwrapped.map_family == (family or "random")


def test_v2_rotations_and_the_translation_that_falls_with_the_turn():
    env = gym.make("facl_nav/FusedNavigation-v2")
    env.reset(seed=0)
    task = env.unwrapped.task
    assert task.rotations_deg_s == (-60.0, -30.0, 0.0, 30.0, 60.0)
    groups = task._groups
    full = frontal_speed(groups)
    for a, rot, factor in ((1.0, 60.0, 0.0), (-0.5, -30.0, 0.5), (0.0, 0.0, 1.0)):
        command = task.decode_action(np.array([a], dtype=np.float32))
        assert command.rot_deg_s == pytest.approx(rot)
        assert command.trans_mm_s == pytest.approx(full * factor)
    v1 = gym.make("facl_nav/FusedNavigation-v1")
    v1.reset(seed=0)
    command = v1.unwrapped.task.decode_action(np.array([1.0], dtype=np.float32))
    assert (command.rot_deg_s, command.trans_mm_s) == (
        20.0,
        frontal_speed(v1.unwrapped.task._groups),
    )


def test_v2_turns_on_the_spot_at_the_top_rotation():
    env = gym.make("facl_nav/FusedNavigation-v2", scenario=OPEN)
    env.reset(seed=0)
    for _ in range(25):
        _, _, _, _, info = env.step(np.array([1.0], dtype=np.float32))
    x, y, theta = info["pose"]
    assert (x, y) == pytest.approx((5.0, 5.0), abs=1e-9)
    assert theta == pytest.approx(math.radians(150.0), abs=1e-6)
    env.reset(seed=0)
    for _ in range(10):  # half the top rotation: half the frontal law's 350 mm/s, an arc
        _, _, _, _, info = env.step(np.array([0.5], dtype=np.float32))
    assert info["command"] == pytest.approx((30.0, 175.0))
    radius = 0.175 / math.radians(30.0)
    chord = 2 * radius * math.sin(math.radians(30.0) * 1.0 / 2)
    assert math.hypot(info["pose"][0] - 5, info["pose"][1] - 5) == pytest.approx(chord, rel=1e-3)


@pytest.mark.parametrize(
    "options, message",
    [
        ({"max_rotation_deg_s": 0}, "max_rotation_deg_s must be a finite number > 0"),
        ({"max_rotation_deg_s": 400}, r"max_rotation_deg_s must be a finite number in \(0, 300\]"),
        ({"max_rotation_deg_s": float("nan")}, "max_rotation_deg_s"),
        ({"turn_slowdown": -0.1}, "turn_slowdown must be a finite number >= 0"),
        ({"turn_slowdown": 1.5}, r"turn_slowdown must be a finite number in \[0, 1\]"),
        ({"turn_slowdown": "yes"}, "turn_slowdown"),
    ],
)
def test_bad_action_options_say_what_is_allowed(options, message):
    with pytest.raises(TaskConfigError, match=message):
        TaskConfig.make("fused", 2, **options)


def test_goal_seeking_keeps_its_own_action():
    with pytest.raises(TaskConfigError, match="goal seeking chooses its own"):
        gym.make("facl_nav/GoalSeeking-v1", max_rotation_deg_s=60.0)
    assert TaskConfig.make("goal_seeking", 1).max_rotation_deg_s == 20.0


def test_a_model_saved_before_the_options_reads_as_the_paper_action():
    old = {k: v for k, v in TaskConfig.make("fused", 1).to_dict().items()
           if k not in ("max_rotation_deg_s", "turn_slowdown")}  # fmt: skip
    cfg = TaskConfig.from_dict(old, missing="paper")
    assert (cfg.max_rotation_deg_s, cfg.turn_slowdown) == (20.0, 0.0)
