"""Bug2's memory around any fused controller: the learned rules or the hand-written rule.

A reactive fused controller (FACL's rules, the project's rule) steers at the goal and
away from what is near; inside a building it meets walls between itself and the goal and
turns back to the goal as soon as the way ahead opens, into the same wall. The supervisor
gives any such controller Lumelsky and Stepanov's Bug2 memory (1987), and nothing else:
the controller still makes every command. Its state per episode (one row of
``predict``'s state) is the mode, a dead-reckoned position, the m-line and the hit point:

* position: the goal's bearing and distance (the observation) and the robot's heading
  place the robot relative to the goal, ``p = -rho * (cos(phi + theta), sin(phi +
  theta))`` with the goal at the origin; the heading ``phi`` is dead-reckoned from the
  rotations the supervisor commanded (0 at the episode's first step), as a robot's
  odometry does. The m-line is the segment from the first position to the goal.
* go (the start): the controller reads the real observation.
* hit: the front closes (its nearer group under :data:`HIT_FRONT_M`) across the way (both
  front groups under :data:`HIT_ACROSS_M`), with the goal within :data:`HIT_GOAL_AHEAD_DEG`
  of the heading and farther than the front: an obstacle stands between the robot and the
  goal. The supervisor keeps the hit point and its goal distance, and the side: the robot
  turns away from the nearer side and keeps the wall on the other.
* follow: the controller reads the goal at :data:`FOLLOW_SIDE_DEG` on the wall's side
  (its real distance): steering at a goal it cannot reach, it drives along the wall and
  rounds its corners; a front under :data:`FOLLOW_FRONT_M` turns it away from the wall
  at the controller's top rotation (an inner corner).
* leave (Bug2's rule): on the m-line (within :data:`MLINE_TOL_M`) at least
  :data:`LEAVE_MARGIN_M` nearer the goal than the hit point, with the sonar group that
  faces the goal reading at least :data:`LEAVE_FREE_M` (or beyond the goal): back to go.
* loop guard: back within :data:`LOOP_RADIUS_M` of the hit point after going
  :data:`LOOP_AWAY_M` away from it without leaving (the obstacle was circled), the side is
  swapped; a second time, the supervisor goes back to go.

The same supervisor wraps the hand-written rule (``BugSupervisor(ReactiveRule(env),
env)``) and the learned rules (FACL's ``greedy_readout="bug2"``), so that the two are
compared given the same memory (docs/design.md section 4c).
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np

from facl_nav.agents.observations import observation_batch
from facl_nav.envs.pioneer import CONTROL_PERIOD, SONAR_GROUP_AXES_DEG
from facl_nav.envs.tasks import (
    FRONT_GROUP_NAMES,
    GOAL_OBSERVATION_NAMES,
    SONAR_GROUP_NAMES,
    Task,
    side_distances,
)

#: A hit: the nearer front group under this (m) ...
HIT_FRONT_M = 0.65
#: ... both front groups under this (m) ...
HIT_ACROSS_M = 0.9
#: ... and the goal within this bearing of the heading (deg).
HIT_GOAL_AHEAD_DEG = 60.0
#: While following, the controller reads the goal at this bearing (deg) on the wall's side.
FOLLOW_SIDE_DEG = 90.0
#: While following, a front under this (m) turns the robot away from the wall.
FOLLOW_FRONT_M = 0.45
#: On the m-line: within this distance (m) of the start-goal segment.
MLINE_TOL_M = 0.2
#: Leave only at least this much nearer the goal than the hit point (m).
LEAVE_MARGIN_M = 0.3
#: Leave only with the sonar group facing the goal reading at least this (m).
LEAVE_FREE_M = 1.0
#: The loop guard: back within this of the hit point (m) after going this far from it (m).
LOOP_RADIUS_M = 0.5
LOOP_AWAY_M = 1.5

GO, FOLLOW = 0.0, 1.0
# The state columns of one row.
_MODE, _PHI, _SX, _SY, _HX, _HY, _HIT_D, _SIDE, _AWAY, _LOOPS, _STARTED = range(11)
#: Numbers per row of the supervisor's state.
STATE_WIDTH = 11


class BugSupervisor:
    """Bug2's memory (module docstring) around ``controller``, an SB3-shaped policy of the
    fused task's observation that sends the continuous action.

    Args:
        controller: anything with ``predict(obs, state, episode_start, deterministic)``.
        env: the fused env (or its :class:`~facl_nav.envs.tasks.Task`) the controller
            drives; its task must have sonar groups, a goal and a continuous action.
    """

    def __init__(self, controller: Any, env: gym.Env | Task) -> None:
        task = env if isinstance(env, Task) else getattr(env.unwrapped, "task", None)
        if not isinstance(task, Task):
            raise TypeError(f"BugSupervisor needs a facl-nav env, got {type(env).__name__}")
        names = task.observation_names
        if not (task.uses_goal and task.uses_sonar):
            raise ValueError(
                f"BugSupervisor needs a task with a goal and sonar groups (fused), got {task.name}"
            )
        if task.action_type != "continuous" or task.translations_mm_s:
            raise ValueError(
                "BugSupervisor dead-reckons the heading from a continuous rotation action; "
                f"the {task.name} task's action is {task.action_type}"
            )
        if not hasattr(controller, "predict"):
            raise TypeError(f"controller must have an SB3 predict, got {type(controller).__name__}")
        self.controller = controller
        self.task = task
        self.dim = len(names)
        self.groups = tuple(names.index(n) for n in SONAR_GROUP_NAMES)
        self.front = tuple(names.index(n) for n in FRONT_GROUP_NAMES)
        self.angle, self.distance = (names.index(n) for n in GOAL_OBSERVATION_NAMES)
        self.top_rot = max(task.rotations_deg_s)

    # --- state -------------------------------------------------------------------------
    def _start(self, state: Any, episode_start: Any, n: int) -> tuple[np.ndarray, Any]:
        if state is None:
            return np.zeros((n, STATE_WIDTH)), None
        if not (isinstance(state, tuple) and len(state) == 2):
            raise ValueError(
                "the supervisor's state must be the (supervisor rows, controller state) pair "
                f"predict returned, got {type(state).__name__}"
            )
        rows = np.array(state[0], dtype=np.float64)
        if rows.shape != (n, STATE_WIDTH) or not np.all(np.isfinite(rows)):
            raise ValueError(
                f"the supervisor's rows must be finite, shape {(n, STATE_WIDTH)}, got {rows.shape}"
            )
        if episode_start is not None:
            starts = np.broadcast_to(np.asarray(episode_start, dtype=bool).reshape(-1), (n,))
            rows[starts] = 0.0
        return rows, state[1]

    # --- one row -----------------------------------------------------------------------
    def _position(self, row: np.ndarray, phi: float) -> tuple[float, float]:
        """The robot's position (m) with the goal at the origin, heading ``phi`` (rad)."""
        theta, rho = float(row[self.angle]), float(row[self.distance])
        return -rho * math.cos(phi + theta), -rho * math.sin(phi + theta)

    def _on_mline(self, s: np.ndarray, x: float, y: float) -> bool:
        sx, sy = float(s[_SX]), float(s[_SY])
        length = math.hypot(sx, sy)
        if length < 1e-9:
            return True
        return abs(sx * y - sy * x) / length < MLINE_TOL_M and (sx * x + sy * y) > 0.0

    def _goal_free(self, row: np.ndarray) -> bool:
        """Does the sonar group facing the goal read at least :data:`LEAVE_FREE_M` (or
        beyond the goal)?"""
        bearing = math.degrees(float(row[self.angle]))
        if abs(bearing) > 105.0:
            return True  # behind: no group faces it; turning to it is the controller's job
        k = int(np.argmin([abs(bearing - a) for a in SONAR_GROUP_AXES_DEG]))
        reading = float(row[self.groups[k]])
        return reading >= min(LEAVE_FREE_M, float(row[self.distance]))

    def _supervise(self, row: np.ndarray, s: np.ndarray) -> np.ndarray:
        """Update one row's mode (``s`` in place); returns the row the controller reads."""
        x, y = self._position(row, float(s[_PHI]))
        if s[_STARTED] == 0.0:
            s[_SX], s[_SY], s[_STARTED] = x, y, 1.0
        rho = float(row[self.distance])
        fronts = (float(row[self.front[0]]), float(row[self.front[1]]))
        if s[_MODE] == GO:
            ahead = abs(float(row[self.angle])) < math.radians(HIT_GOAL_AHEAD_DEG)
            if (min(fronts) < HIT_FRONT_M and max(fronts) < HIT_ACROSS_M and ahead
                    and rho > min(fronts)):  # fmt: skip
                right, left = side_distances([float(row[i]) for i in self.groups])
                s[_MODE], s[_HX], s[_HY], s[_HIT_D] = FOLLOW, x, y, rho
                s[_SIDE] = 1.0 if right < left else -1.0  # +1: turn left, the wall on the right
                s[_AWAY] = s[_LOOPS] = 0.0
        else:
            from_hit = math.hypot(x - s[_HX], y - s[_HY])
            if from_hit > LOOP_AWAY_M:
                s[_AWAY] = 1.0
            if (rho < s[_HIT_D] - LEAVE_MARGIN_M and self._on_mline(s, x, y)
                    and self._goal_free(row)):  # fmt: skip
                s[_MODE] = GO
            elif s[_AWAY] and from_hit < LOOP_RADIUS_M:
                s[_LOOPS] += 1.0
                s[_AWAY] = 0.0
                if s[_LOOPS] >= 2.0:
                    s[_MODE] = GO
                else:
                    s[_SIDE] = -s[_SIDE]
        if s[_MODE] == GO:
            return row
        seen = np.array(row, copy=True)
        seen[self.angle] = -s[_SIDE] * math.radians(FOLLOW_SIDE_DEG)
        return seen

    # --- the policy ----------------------------------------------------------------------
    def predict(
        self,
        observation: Any,
        state: Any = None,
        episode_start: Any = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]:
        """SB3's ``predict``: the controller's actions for the rows the supervisor lets it
        read. ``state`` is the pair (supervisor rows ``(n, STATE_WIDTH)``, the controller's
        own state); pass it back with the next observations of the same episodes."""
        batch, single = observation_batch(observation, self.dim)
        rows, inner = self._start(state, episode_start, len(batch))
        seen = np.stack([self._supervise(row, s) for row, s in zip(batch, rows)])
        actions, inner = self.controller.predict(
            seen, state=inner, episode_start=episode_start, deterministic=deterministic
        )
        actions = np.array(actions, dtype=np.float32).reshape(len(batch), -1)
        for k, (row, s) in enumerate(zip(batch, rows)):
            if s[_MODE] == FOLLOW and min(row[self.front[0]], row[self.front[1]]) < FOLLOW_FRONT_M:
                actions[k, 0] = s[_SIDE]  # an inner corner: away from the wall, at the top rate
            rot = min(1.0, max(-1.0, float(actions[k, 0]))) * self.top_rot
            s[_PHI] = math.remainder(s[_PHI] + math.radians(rot) * CONTROL_PERIOD, math.tau)
        return (actions[0] if single else actions), (rows, inner)

    def __repr__(self) -> str:
        return f"BugSupervisor({self.controller!r})"
