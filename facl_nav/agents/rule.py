"""A hand-written reactive rule for each behaviour: the floor every learner is compared with.

It reads the same observations as the learners and sends the same continuous actions; it
learns nothing. Written as a careful engineer would write a reactive controller in a few
lines (docs/design.md section 4b), with the paper's action limits (20 deg/s, 350 mm/s):

* fused navigation: if the front groups read under ``front_m`` (0.6 m) or a side group
  under ``side_m`` (0.45 m), and that obstacle is not farther than a goal ahead, turn
  away from the nearer side at 20 deg/s (:data:`AVOID_TURN_DEG_S`, the paper's top rate);
  otherwise steer at the goal, proportionally (``gain`` deg/s per degree of bearing,
  saturated at the task's top rotation). The translation is the env's frontal
  law, as for every fused agent.
* obstacle avoidance: the same avoidance; otherwise straight on.
* goal seeking: steer at the goal as above; drive at the top speed when the goal is within
  ``aligned_deg`` (15 deg) of the heading, turn on the spot otherwise.

Usage, with Stable-Baselines3's ``predict`` shape::

    rule = ReactiveRule(env)             # any facl-nav env (reads env.unwrapped.task)
    action, _ = rule.predict(obs, deterministic=True)
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np

from facl_nav.agents.observations import observation_batch
from facl_nav.envs.tasks import (
    GOAL_OBSERVATION_NAMES,
    MAX_TRANSLATION_MM_S,
    Task,
    side_distances,
)

#: Front and side distances (m) under which the rule avoids. docs/design.md's reference rule
#: has 0.8 m in front; 0.6 m is better (fusion, 100 random maps of seeds 200000-200099,
#: none of them an evaluation seed: 91 % success against 88 % at 0.8 m, 0 % collisions).
FRONT_M = 0.6
SIDE_M = 0.45
#: Steering gain towards the goal (deg/s of rotation per degree of bearing).
GAIN = 1.0
#: A goal ahead nearer than the nearest obstacle minus this (m) is steered at regardless.
GOAL_MARGIN_M = 0.1
#: Goal seeking drives forward only with the goal within this bearing (deg).
ALIGNED_DEG = 15.0
#: The avoidance turn (deg/s), at most the task's top rotation: the paper's top rate, 20.
#: On the fusion's v2 action (60 deg/s, the translation falling with the turn) a turn at
#: the top rate is a turn on the spot, and the rule chattered in place at obstacle faces:
#: 54 % of 50 random maps (seeds 200000-200049) against 90 % avoiding at 20 deg/s.
AVOID_TURN_DEG_S = 20.0


class ReactiveRule:
    """The hand-written policy of a facl-nav task; see the module docstring.

    Args:
        env: a facl-nav env (wrappers allowed) or its :class:`~facl_nav.envs.tasks.Task`.
        front_m, side_m: avoidance thresholds (m) on the front and side sonar groups.
        gain: steering gain (deg/s per deg of goal bearing).
        aligned_deg: goal seeking's "aligned enough to drive" bearing (deg).
    """

    def __init__(
        self,
        env: gym.Env | Task,
        front_m: float = FRONT_M,
        side_m: float = SIDE_M,
        gain: float = GAIN,
        aligned_deg: float = ALIGNED_DEG,
    ) -> None:
        task = env if isinstance(env, Task) else getattr(env.unwrapped, "task", None)
        if not isinstance(task, Task):
            raise TypeError(f"ReactiveRule needs a facl-nav env or Task, got {type(env).__name__}")
        for name, value in (("front_m", front_m), ("side_m", side_m), ("gain", gain)):
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a finite number > 0, got {value}")
        self.task = task
        self.front_m, self.side_m, self.gain = float(front_m), float(side_m), float(gain)
        self.aligned = math.radians(aligned_deg)
        self.top_rot = max(task.rotations_deg_s)
        self.avoid_rot = min(self.top_rot, AVOID_TURN_DEG_S)
        names = task.observation_names
        # The task puts its 4 sonar groups first (Task.observation_names).
        self._groups = (0, 1, 2, 3) if task.uses_sonar else None
        self._goal = (
            tuple(names.index(n) for n in GOAL_OBSERVATION_NAMES) if task.uses_goal else None
        )

    def command(self, obs: np.ndarray) -> tuple[float, float]:
        """(rotation deg/s, translation mm/s) for one observation; the translation is only
        used by goal seeking (the other tasks' env applies the frontal law)."""
        rot = 0.0
        theta = rho = None
        if self._goal is not None:
            theta, rho = float(obs[self._goal[0]]), float(obs[self._goal[1]])
            rot = max(-self.top_rot, min(self.top_rot, self.gain * math.degrees(theta)))
        if self._groups is not None:
            r_side, r_front, l_front, l_side = (float(obs[i]) for i in self._groups)
            front, side = min(r_front, l_front), min(r_side, l_side)
            blocked = front < self.front_m or side < self.side_m
            if blocked and rho is not None and abs(theta) < math.pi / 2:
                blocked = rho >= min(front, side) - GOAL_MARGIN_M  # a goal before the obstacle
            if blocked:
                right, left = side_distances((r_side, r_front, l_front, l_side))
                rot = self.avoid_rot if right < left else -self.avoid_rot
        trans = 0.0
        if theta is not None and self._groups is None and abs(theta) < self.aligned:
            trans = MAX_TRANSLATION_MM_S
        return rot, trans

    def predict(
        self,
        observation: Any,
        state: Any = None,
        episode_start: Any = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]:
        """The action for one observation or a batch ``(n, obs_dim)`` (SB3's shape)."""
        batch, single = observation_batch(observation, self.task.observation_space.shape[0])
        actions = np.stack([self.task.command_to_action(*self.command(row)) for row in batch])
        return (actions[0] if single else actions), state

    def __repr__(self) -> str:
        return f"ReactiveRule({self.task.name}, front {self.front_m} m, side {self.side_m} m)"
