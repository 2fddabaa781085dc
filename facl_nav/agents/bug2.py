"""Bug2 (Lumelsky and Stepanov 1987) for the fused task: a hand-written baseline with memory.

Bug2 drives along the *m-line*, the segment from the start to the goal; at an obstacle it
records the *hit point* and follows the obstacle's boundary on a fixed side until it meets
the m-line again at a point nearer the goal than the hit point, then leaves the boundary
and drives along the m-line again (docs/design.md section 4c). It is complete for a point
robot with perfect sensing; on a P2-DX with eight sonars it lives or dies by its wall
following. This one reads the fused task's observation (the four sonar groups, the goal's
bearing theta_Rb and distance rho_b) with the odometry pose appended (:func:`wrap_env`,
:class:`~facl_nav.envs.wrappers.PoseObservation`), and sends the fused task's continuous
action: a rotation in [-20, 20] deg/s. The translation is the env's frontal law (0 at
0.25 m in front, 350 mm/s from 1 m): in the open the robot turns on a circle of about 1 m
radius, and it turns tighter only where something is close ahead.

Motion to goal (``go`` mode)
    Steer at the goal, proportionally (``gain`` deg/s per degree of bearing, saturated at
    20 deg/s). From a leave point, which is on the m-line, that drives along the m-line;
    with ``lookahead_m`` the robot steers back onto the m-line instead, at the point that
    far ahead of its projection on it (1.5 m: 90 | 60 against 91 | 63, see the constants).
    A *hit* is a front group under ``front_hit_m`` in the way to the goal (below).

Boundary following (``follow`` mode)
    The side is chosen at the hit (``turn``): by default the robot turns away from the
    nearer side (the nearer of :func:`~facl_nav.envs.tasks.side_distances`), the short
    turn; on a tie (within :data:`SIDE_TIE_M`) towards the goal's side, left on a goal dead
    ahead. The wall is then kept on the other side. The wall law, first match:

    * a door on the wall's side (the *door manoeuvre*): when the front group on the wall's
      side jumps up by more than ``door_jump_m`` in one step while the side group still sees
      the wall, its rays have passed the near jamb of an opening; the robot turns towards
      the wall at the top rate through ``turn_in_deg``, turning away instead while the side
      group reads under ``turn_in_side_m`` (the jamb), and gives the turn up if the front
      closes under ``turn_in_front_m``. Without it the robot drives past the doors: the side
      group (two 30 degree beams, at 50 and 90 degrees) sees about 1.1 m of wall at 0.5 m,
      so it never loses the wall over a door of 0.8-1.1 m, and turning once it is lost is
      too late on a 1 m turning circle;
    * front blocked (a front group under ``front_block_m``): turn away from the wall at the
      top rate (an inner corner, a wall across);
    * wall lost (the side group over ``wall_lost_m``): turn towards the wall at the top
      rate, to round an outer corner;
    * otherwise a PD law on the side group: ``kp`` deg/s per m of error from ``wall_m``
      plus ``kd`` deg/s per m/s of its rate of change, saturated; a change faster than
      :data:`MAX_WALL_RATE_M_S` is another surface coming into view, not motion, and is
      not differentiated.

Leaving the boundary
    * Bug2's rule: the m-line is met (the robot within ``mline_tol_m`` of it, or across it
      since the last step) at least ``away_m`` from the hit point, the goal is at least
      ``leave_margin_m`` nearer than at the hit point, and the way to the goal is free: the
      sonar groups covering the goal's bearing (:data:`GROUP_COVER_DEG`) read more than
      min(goal distance, ``leave_free_m``); a goal outside their view (behind) counts as
      free on the side away from the wall;
    * a goal in view (the groups covering its bearing read more than its distance plus
      ``goal_margin_m``) nearer than at the hit point: drive at it. Such a goal is in
      ``go`` mode never a hit either: an obstacle beyond the goal is not in the way.

Robustness, each added for a failure seen on the tuning maps (the constants' comments have
the measurements):

* In the way only: a front group under ``front_hit_m`` is a hit only if a group covering
  the goal's bearing reads under ``front_hit_m`` too (the obstacle is between the robot and
  the goal) and the goal is within ``hit_bearing_deg`` of the heading. Otherwise the robot
  turns towards the goal at the top rate (the goal's side is the open one; the frontal law
  has slowed it, so the turn is tight) and records no hit. Without it a start facing a
  wall, or an obstacle brushed on the way, became the hit, and the boundary it led to
  (often the map's outer wall) never met the m-line.
* Orbit guard: a goal inside the circle the robot turns on at the top rate and its present
  speed cannot be reached by turning at it, and a proportional turn at it circles it for
  ever; the robot drives straight on until the circle reaches it (within the task's goal
  radius), then turns. It removed the one such failure seen; on the final tuning runs it
  changes nothing measurable.
* Side safety: a side group under ``side_safe_m`` on a side the robot is not following (in
  ``go`` mode either side, the goal-in-view steering included) turns the robot away from it
  at the top rate. Without it the robot grazed obstacles while steering at a goal in view.
* Loop guard: a closed loop on the boundary without a leave (back within ``return_m`` of
  the hit point after being ``away_m`` from it, or the heading turned by more than
  ``loop_turn_deg`` in all since the hit: a loop round an obstacle is 360 degrees plus the
  turn at the hit, up to 180) means the leave point was missed: sonar and a 1 m turning
  circle make the followed boundary differ from the true one, and the robot may slip from
  the hit obstacle to a neighbour through a gap. Bug2 would declare the goal unreachable
  (every goal here is reachable); this one drives at the goal again and follows the other
  side at its next hit.

The policy state of an episode (:data:`STATE_FIELDS`, a row of :data:`STATE_WIDTH` numbers)
holds the mode, the m-line's start and the goal in the odometry frame (from the pose and
theta_Rb, rho_b at the episode's first step), the hit point and its goal distance, the
followed side, and the memory of the door manoeuvre, the wall law's derivative and the
guards. SB3's ``predict(obs, state, episode_start)`` carries it, one row per episode
(:class:`~facl_nav.evaluation.AgentPolicy` does so in the batched evaluation).

Usage::

    env = wrap_env(gym.make("facl_nav/IndoorNavigation-v1"))
    bug2 = Bug2(env)
    obs, _ = env.reset(seed=0)
    action, state = bug2.predict(obs)  # state None: a fresh row, the m-line drawn now
    obs, *_ = env.step(action)
    action, state = bug2.predict(obs, state, episode_start=[False])
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np

from facl_nav.agents.observations import (
    PlainLoopMemory,
    observation_batch,
    pose_and_goal_continue,
)
from facl_nav.envs.pioneer import CONTROL_PERIOD, SONAR_GROUP_COVER_DEG
from facl_nav.envs.tasks import (
    GOAL_OBSERVATION_NAMES,
    SONAR_GROUP_NAMES,
    Task,
    frontal_speed,
    side_distances,
    wrap_angle,
)
from facl_nav.envs.wrappers import POSE_OBSERVATION_NAMES, PoseObservation

# --- constants (m, deg, deg/s) ------------------------------------------------------------
# Measured on the tuning maps, seeds 200000-200099 (none an evaluation seed): 100 episodes
# of FusedNavigation-v1 (random maps) and 100 of IndoorNavigation-v1 each. With these
# values Bug2 reaches 91 % | 63 % of them (random | indoor; SPL 0.75 | 0.41; no collision).
# A change of 4 points or less is within the noise of 100 episodes; "x | y" below is the
# success with the one value changed.
#: A front group under this (m), in the way to the goal, is a hit (0.4: 89 | 62; 0.6, the
#: reactive rule's: 93 | 61).
FRONT_HIT_M = 0.5
#: In boundary following, a front group under this (m) turns the robot away from the wall;
#: kept equal to FRONT_HIT_M, so that a hit turns away at once (changed with it above).
FRONT_BLOCK_M = 0.5
#: Set distance (m) of the side group in boundary following: about 0.39 m of clearance
#: (the side sonars are 0.136 m off the centre, the robot a 0.25 m circle). 0.4: 90 | 61;
#: 0.6: 90 | 58.
WALL_M = 0.5
#: The side group over this (m): the wall is lost (an outer corner). 0.9: 91 | 65.
WALL_LOST_M = 1.2
#: PD gains of the wall law: deg/s per m of error (80: the top rate at 0.25 m off; 50:
#: 89 | 62) and deg/s per m/s of the reading's rate (0: 90 | 61).
KP_DEG_S_PER_M = 80.0
KD_DEG_S_PER_M_S = 30.0
#: A side reading changing faster than this (m/s) saw another surface: the robot moves at
#: most 0.35 m/s, so the change is not motion and is left out of the derivative.
MAX_WALL_RATE_M_S = 0.5
#: Steering gain towards the goal (deg/s per degree of bearing), the reactive rule's.
GAIN = 1.0
#: Side safety (module docstring): a side group under this (m). 0.25: 89 | 62 with 1 % of
#: collisions each; without side safety 88 | 61 with 2 % each.
SIDE_SAFE_M = 0.35
#: A goal is in view when the groups covering its bearing read this much (m) past it (0.3:
#: 90 | 62).
GOAL_MARGIN_M = 0.15
#: The m-line is met within this distance (m) of it: the robot, on a 1 m turning circle,
#: meets it at a slant (0.15: 88 | 67).
MLINE_TOL_M = 0.4
#: A leave point is this much (m) nearer the goal than the hit point (0.1: 91 | 63).
LEAVE_MARGIN_M = 0.3
#: Bug2 leaves only if the groups towards the goal read over min(goal distance, this) (m)
#: (2 m: 89 | 61).
LEAVE_FREE_M = 1.0
#: An obstacle in the way is a hit only with the goal within this bearing (deg) of the
#: heading (180, no limit: 91 | 58; the whole "in the way" rule off: 88 | 59).
HIT_BEARING_DEG = 60.0
#: The loop guard: away from the hit point is farther than AWAY_M (m), back is nearer than
#: RETURN_M (m); a net turn over LOOP_TURN_DEG (deg) since the hit is a closed loop (360
#: plus up to 180 at the hit). Without the net turn: 91 | 62.
AWAY_M = 1.0
RETURN_M = 0.5
LOOP_TURN_DEG = 540.0
#: The door manoeuvre (module docstring). Following at 0.5 m, the wall-side front group
#: jumps by 0.3-1.5 m at a door's near jamb (0.2 m: 90 | 64). Doors of 0.8, 1.0 and 1.3 m
#: in a straight wall, next to an inner corner and just after one are all passed (one of
#: them in tests/test_bug2.py); without the manoeuvre (``turn_in_deg=0``) 80 | 23; a turn of
#: 120 deg: 93 | 61.
DOOR_JUMP_M = 0.3
TURN_IN_DEG = 90.0
TURN_IN_FRONT_M = 0.3
TURN_IN_SIDE_M = 0.25
#: Side distances (m) within this of each other are a tie for the choice of side. The
#: choice itself: "auto" as above; always "left": 80 | 50, always "right": 82 | 57.
SIDE_TIE_M = 0.05
#: The ways of choosing the side at a hit (``turn``): "auto" (module docstring), "left"
#: (always turn left, the wall on the right) and "right".
TURNS = ("auto", "left", "right")

#: Modes of a state row: a fresh row (the episode's first step is next), motion to goal,
#: boundary following.
MODE_FRESH, MODE_GO, MODE_FOLLOW = 0.0, 1.0, 2.0
#: The columns of one state row (m, rad; sides: +1 the wall on the left, -1 on the right).
STATE_FIELDS = (
    "mode", "start_x", "start_y", "goal_x", "goal_y", "hit_x", "hit_y", "hit_distance",
    "side", "away", "prev_offset", "prev_heading", "net_turn", "prev_wall",
    "prev_near_front", "turn_in", "next_side", "hits", "loops",
)  # fmt: skip
STATE_WIDTH = len(STATE_FIELDS)
(
    _MODE, _SX, _SY, _GX, _GY, _HX, _HY, _HIT_D, _SIDE, _AWAY, _PREV_OFFSET, _PREV_TH,
    _NET_TURN, _PREV_WALL, _PREV_NF, _TURN_IN, _NEXT_SIDE, _HITS, _LOOPS,
) = range(STATE_WIDTH)  # fmt: skip

#: The bearings (deg, + left) each sonar group covers, in the paper's order: two 30 degree
#: beams each, derived from the mounts (:data:`facl_nav.envs.pioneer.SONAR_GROUP_COVER_DEG`).
GROUP_COVER_DEG = SONAR_GROUP_COVER_DEG

#: The parameters of :class:`Bug2` by name: (default, whether 0 is allowed, unit). Each
#: is a finite number, > 0 (or >= 0 where 0 is allowed).
PARAMETERS: dict[str, tuple[float, bool, str]] = {
    "front_hit_m": (FRONT_HIT_M, False, "m"),
    "front_block_m": (FRONT_BLOCK_M, False, "m"),
    "wall_m": (WALL_M, False, "m"),
    "wall_lost_m": (WALL_LOST_M, False, "m"),
    "kp": (KP_DEG_S_PER_M, False, "deg/s per m"),
    "kd": (KD_DEG_S_PER_M_S, True, "deg/s per m/s"),
    "gain": (GAIN, False, "deg/s per deg"),
    "side_safe_m": (SIDE_SAFE_M, False, "m"),
    "goal_margin_m": (GOAL_MARGIN_M, True, "m"),
    "mline_tol_m": (MLINE_TOL_M, False, "m"),
    "leave_margin_m": (LEAVE_MARGIN_M, True, "m"),
    "leave_free_m": (LEAVE_FREE_M, False, "m"),
    "hit_bearing_deg": (HIT_BEARING_DEG, False, "deg, at most 180"),
    "away_m": (AWAY_M, False, "m"),
    "return_m": (RETURN_M, False, "m, less than away_m"),
    "loop_turn_deg": (LOOP_TURN_DEG, False, "deg"),
    "door_jump_m": (DOOR_JUMP_M, False, "m"),
    "turn_in_deg": (TURN_IN_DEG, True, "deg; 0: no door manoeuvre"),
    "turn_in_front_m": (TURN_IN_FRONT_M, False, "m"),
    "turn_in_side_m": (TURN_IN_SIDE_M, False, "m"),
}


def wrap_env(env: gym.Env) -> gym.Env:
    """The env as :class:`Bug2` must see it: its observation with the pose appended
    (:class:`~facl_nav.envs.wrappers.PoseObservation`)."""
    return PoseObservation(env)


def _number(name: str, value: Any, zero_ok: bool, unit: str) -> float:
    """``value`` as a float, or a ValueError naming ``name``, the value and what is allowed:
    a finite number > 0 (>= 0 if ``zero_ok``)."""
    ok = isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool)
    number = float(value) if ok else math.nan
    if not (math.isfinite(number) and (number > 0.0 or (zero_ok and number == 0.0))):
        bound = ">= 0" if zero_ok else "> 0"
        raise ValueError(f"{name} must be a finite number {bound} ({unit}), got {value!r}")
    return number


class Bug2:
    """Bug2 on the sonar groups and the odometry; see the module docstring.

    Args:
        env: a facl-nav env of a task with a goal and sonar (the fused task), wrappers
            allowed; the observations :meth:`predict` takes are those of
            ``wrap_env(env)``. A :class:`~facl_nav.envs.tasks.Task` is taken too.
        turn: the side chosen at a hit, one of :data:`TURNS`.
        lookahead_m: None (default) steers at the goal; a number (m, > 0) steers at the
            point that far ahead of the robot's projection on the m-line.
        **params: any of :data:`PARAMETERS` (their defaults are the module's constants of
            the same name: ``front_hit_m`` is :data:`FRONT_HIT_M`, ``kp`` and ``kd`` are
            :data:`KP_DEG_S_PER_M` and :data:`KD_DEG_S_PER_M_S`); an unknown name is a
            TypeError, a bad value a ValueError naming it.
    """

    def __init__(
        self,
        env: gym.Env | Task,
        turn: str = "auto",
        lookahead_m: float | None = None,
        **params: Any,
    ) -> None:
        task = (
            env if isinstance(env, Task) else getattr(getattr(env, "unwrapped", None), "task", None)
        )
        if not isinstance(task, Task):
            raise TypeError(f"Bug2 needs a facl-nav env or Task, got {type(env).__name__}")
        if not (task.uses_goal and task.uses_sonar):
            raise ValueError(
                f"Bug2 needs a task with a goal and sonar (the fused task), got {task.name!r}"
            )
        if task.action_type != "continuous":
            raise ValueError(
                f"Bug2 sends the continuous action; make the env with "
                f"action_type='continuous', got {task.action_type!r}"
            )
        if not isinstance(turn, str) or turn not in TURNS:
            raise ValueError(f"turn must be one of {TURNS}, got {turn!r}")
        unknown = sorted(set(params) - set(PARAMETERS))
        if unknown:
            raise TypeError(f"unknown Bug2 parameters {unknown}; allowed: {sorted(PARAMETERS)}")
        values = {
            name: _number(name, params.get(name, default), zero_ok, unit)
            for name, (default, zero_ok, unit) in PARAMETERS.items()
        }
        if values["hit_bearing_deg"] > 180.0:
            raise ValueError(
                f"hit_bearing_deg must be at most 180 (deg), got {values['hit_bearing_deg']}"
            )
        if values["return_m"] >= values["away_m"]:
            raise ValueError(
                f"return_m ({values['return_m']} m) must be less than away_m ({values['away_m']} m)"
            )
        if lookahead_m is not None:
            lookahead_m = _number("lookahead_m", lookahead_m, False, "m, or None")
        self.task = task
        self.turn = turn
        self.lookahead_m = lookahead_m
        self.params = values
        for name, value in values.items():
            setattr(self, name, value)
        names = task.observation_names
        self._groups = tuple(names.index(n) for n in SONAR_GROUP_NAMES)
        self._theta, self._rho = (names.index(n) for n in GOAL_OBSERVATION_NAMES)
        self._plain = PlainLoopMemory(pose_and_goal_continue(len(names), self._theta, self._rho))
        self.observation_size = len(names) + len(POSE_OBSERVATION_NAMES)
        self.top = float(max(task.rotations_deg_s))

    # --- the pieces of the law ---------------------------------------------------------
    def _covering(self, groups: list[float], theta: float) -> list[float]:
        """The readings (m) of the sonar groups whose beams cover the bearing ``theta``."""
        deg = math.degrees(theta)
        return [g for g, (lo, hi) in zip(groups, GROUP_COVER_DEG) if lo <= deg <= hi]

    def goal_in_view(self, groups: list[float], theta: float, rho: float) -> bool:
        """Do the groups covering the goal's bearing read past it (by ``goal_margin_m``)?"""
        seen = self._covering(groups, theta)
        return bool(seen) and min(seen) > rho + self.goal_margin_m

    def way_free(self, groups: list[float], theta: float, rho: float, side: float) -> bool:
        """Bug2's "the way to the goal is free" at a leave point (module docstring)."""
        seen = self._covering(groups, theta)
        if not seen:
            return theta * side < 0.0  # behind the robot, on the side away from the wall
        return min(seen) > min(rho, self.leave_free_m)

    def choose_side(self, groups: list[float], theta: float) -> float:
        """The wall's side at a hit (+1 left, -1 right) by ``turn`` (module docstring)."""
        if self.turn == "left":
            return -1.0
        if self.turn == "right":
            return 1.0
        right, left = side_distances(groups)
        if abs(right - left) > SIDE_TIE_M:
            return -1.0 if right < left else 1.0  # turn away from the nearer side
        return 1.0 if theta < 0.0 else -1.0  # turn towards the goal's side (left on 0)

    def _steer_goal(self, theta: float, rho: float, groups: list[float]) -> float:
        """Steer at the goal (deg/s), or straight on while the goal lies inside the circle
        the robot turns on at the top rate and its speed now (the orbit guard)."""
        radius = frontal_speed(groups) / 1000.0 / math.radians(self.top)
        reach = self.task.goal_radius
        # the top-rate circle passes within `reach` of the goal iff the goal is at least
        # radius - reach from its centre (radius to the goal's side)
        gap = rho * rho - 2.0 * rho * radius * abs(math.sin(theta)) + 2.0 * radius * reach
        if gap - reach * reach < 0.0:
            return 0.0
        return self._steer(theta)

    def _steer(self, error_rad: float) -> float:
        return max(-self.top, min(self.top, self.gain * math.degrees(error_rad)))

    def _safe(self, rot: float, groups: list[float], followed: float) -> float:
        """Side safety: turn away from a side group under ``side_safe_m`` on a side other
        than ``followed`` (+1 left, -1 right, 0 none)."""
        right, left = groups[0], groups[3]
        right_near = followed >= 0.0 and right < self.side_safe_m
        left_near = followed <= 0.0 and left < self.side_safe_m
        if right_near and (not left_near or right <= left):
            return self.top
        if left_near:
            return -self.top
        return rot

    def _go(
        self, groups: list[float], theta: float, rho: float, pose: tuple, st: np.ndarray
    ) -> float:
        """The motion-to-goal rotation (deg/s)."""
        x, y, heading = pose
        sx, sy, gx, gy = st[_SX], st[_SY], st[_GX], st[_GY]
        length = math.hypot(gx - sx, gy - sy)
        if self.lookahead_m is None or length == 0.0:
            return self._safe(self._steer_goal(theta, rho, groups), groups, 0.0)
        ux, uy = (gx - sx) / length, (gy - sy) / length
        along = min(max((x - sx) * ux + (y - sy) * uy + self.lookahead_m, 0.0), length)
        aim_x, aim_y = sx + along * ux, sy + along * uy
        error = wrap_angle(math.atan2(aim_y - y, aim_x - x) - heading)
        return self._safe(self._steer(error), groups, 0.0)

    def _follow(self, groups: list[float], st: np.ndarray) -> float:
        """The boundary-following rotation (deg/s) on the side ``st[_SIDE]``."""
        side = st[_SIDE]
        r_side, r_front, l_front, l_side = groups
        wall, near_front = (l_side, l_front) if side > 0 else (r_side, r_front)
        front = min(r_front, l_front)
        prev_wall, prev_near_front = st[_PREV_WALL], st[_PREV_NF]
        st[_PREV_WALL], st[_PREV_NF] = wall, near_front
        if (
            self.turn_in_deg > 0.0
            and prev_near_front > 0.0
            and near_front - prev_near_front > self.door_jump_m
            and wall < self.wall_lost_m
        ):
            st[_TURN_IN] = math.radians(self.turn_in_deg)  # a door's near jamb
        if st[_TURN_IN] > 0.0:
            if front < self.turn_in_front_m:
                st[_TURN_IN] = 0.0
            elif wall < self.turn_in_side_m:
                return -side * self.top  # clear the jamb first
            else:
                st[_TURN_IN] -= math.radians(self.top) * CONTROL_PERIOD
                return self._safe(side * self.top, groups, side)
        if front < self.front_block_m:
            return -side * self.top
        if wall > self.wall_lost_m:
            return self._safe(side * self.top, groups, side)
        rate = (wall - prev_wall) / CONTROL_PERIOD if prev_wall > 0.0 else 0.0
        if abs(rate) > MAX_WALL_RATE_M_S:
            rate = 0.0
        rot = side * (self.kp * (wall - self.wall_m) + self.kd * rate)
        return self._safe(max(-self.top, min(self.top, rot)), groups, side)

    def _hit(
        self, groups: list[float], theta: float, rho: float, x: float, y: float, st: np.ndarray
    ) -> None:
        """Start boundary following here."""
        st[_MODE] = MODE_FOLLOW
        st[_SIDE] = st[_NEXT_SIDE] if st[_NEXT_SIDE] != 0.0 else self.choose_side(groups, theta)
        st[_NEXT_SIDE] = 0.0
        st[_HX], st[_HY], st[_HIT_D] = x, y, rho
        st[_AWAY] = st[_NET_TURN] = st[_PREV_WALL] = st[_PREV_NF] = st[_TURN_IN] = 0.0
        st[_HITS] += 1.0

    # --- one step ------------------------------------------------------------------------
    def step_row(self, obs: np.ndarray, st: np.ndarray) -> float:
        """The rotation (deg/s) for one observation row; updates its state row in place."""
        groups = [float(obs[i]) for i in self._groups]
        theta, rho = float(obs[self._theta]), float(obs[self._rho])
        x, y, heading = (float(v) for v in obs[-3:])
        if st[_MODE] == MODE_FRESH:
            st[:] = 0.0
            st[_MODE] = MODE_GO
            st[_SX], st[_SY] = x, y
            st[_GX] = x + rho * math.cos(heading + theta)
            st[_GY] = y + rho * math.sin(heading + theta)
            st[_PREV_TH] = heading
        turned = wrap_angle(heading - st[_PREV_TH])
        st[_PREV_TH] = heading
        sx, sy, gx, gy = st[_SX], st[_SY], st[_GX], st[_GY]
        length = math.hypot(gx - sx, gy - sy)
        offset = ((gx - sx) * (y - sy) - (gy - sy) * (x - sx)) / length if length > 0 else 0.0
        on_mline = abs(offset) < self.mline_tol_m or offset * st[_PREV_OFFSET] < 0.0
        st[_PREV_OFFSET] = offset

        if st[_MODE] == MODE_FOLLOW:
            st[_NET_TURN] += turned
            from_hit = math.hypot(x - st[_HX], y - st[_HY])
            if from_hit > self.away_m:
                st[_AWAY] = 1.0
            if self.goal_in_view(groups, theta, rho) and rho < st[_HIT_D]:
                st[_MODE] = MODE_GO
            elif (
                st[_AWAY]
                and on_mline
                and rho < st[_HIT_D] - self.leave_margin_m
                and self.way_free(groups, theta, rho, st[_SIDE])
            ):
                st[_MODE] = MODE_GO  # Bug2's leave point
            elif (st[_AWAY] and from_hit < self.return_m) or abs(st[_NET_TURN]) > math.radians(
                self.loop_turn_deg
            ):
                st[_MODE] = MODE_GO  # loop guard: a closed loop without a leave
                st[_NEXT_SIDE] = -st[_SIDE]
                st[_LOOPS] += 1.0
            else:
                return self._follow(groups, st)

        if self.goal_in_view(groups, theta, rho):
            return self._safe(self._steer_goal(theta, rho, groups), groups, 0.0)
        if min(groups[1], groups[2]) < self.front_hit_m:
            in_the_way = min(self._covering(groups, theta), default=math.inf) < self.front_hit_m
            if not in_the_way or abs(theta) > math.radians(self.hit_bearing_deg):
                # not between the robot and the goal: turn on to the goal, no hit
                return self._safe(math.copysign(self.top, theta), groups, 0.0)
            self._hit(groups, theta, rho, x, y, st)
            return self._follow(groups, st)
        return self._go(groups, theta, rho, (x, y, heading), st)

    # --- SB3's interface ----------------------------------------------------------------
    def initial_state(self, n: int) -> np.ndarray:
        """The state of ``n`` fresh rows (each starts afresh at its next step)."""
        return np.zeros((n, STATE_WIDTH))

    def _state(self, state: Any, episode_start: Any, n: int) -> np.ndarray:
        """A copy of ``state`` for ``n`` rows (None: fresh), its rows where ``episode_start``
        is True made fresh; a ValueError for anything but what :meth:`predict` returned."""
        if state is None:
            st = self.initial_state(n)
        else:
            try:
                st = np.array(state, dtype=np.float64)
            except (TypeError, ValueError):
                st = np.full(1, np.nan)
            if (
                st.shape != (n, STATE_WIDTH)
                or not np.all(np.isfinite(st))
                or not np.all(np.isin(st[:, _MODE], (MODE_FRESH, MODE_GO, MODE_FOLLOW)))
                or not np.all(np.isin(st[:, [_SIDE, _NEXT_SIDE]], (-1.0, 0.0, 1.0)))
            ):
                raise ValueError(
                    f"the Bug2 state must be the array predict returned, shape ({n}, "
                    f"{STATE_WIDTH}) for {n} observation rows (columns {STATE_FIELDS}), got "
                    f"{np.shape(state) if st.ndim else state!r}"
                )
        if episode_start is not None:
            starts = np.asarray(episode_start)
            if starts.size not in (1, n):
                raise ValueError(
                    f"episode_start must be one flag or one per observation row ({n}), got "
                    f"shape {starts.shape}"
                )
            st[np.broadcast_to(starts.astype(bool).reshape(-1), (n,))] = MODE_FRESH
        return st

    def predict(
        self,
        observation: Any,
        state: Any = None,
        episode_start: Any = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, np.ndarray]:
        """The actions for one observation ``(dim,)`` or a batch ``(n, dim)`` of
        ``wrap_env(env)`` (SB3's shape), and the next state ``(n, STATE_WIDTH)``.

        ``state`` None starts every row afresh; a row whose ``episode_start`` is True starts
        afresh (its m-line is drawn from this observation). The state given is not changed.
        The plain loop (one unbatched observation, no state) is safe: Bug2 then keeps the
        episode's state itself, afresh at ``episode_start=True``, after :meth:`reset_state`
        or when the robot or the goal jumps, as at a reset
        (:func:`~facl_nav.agents.observations.pose_and_goal_continue`).
        ``deterministic`` is accepted for SB3's signature: the policy is deterministic.
        """
        shape = np.shape(observation)
        if len(shape) in (1, 2) and shape[-1] == self.observation_size - len(
            POSE_OBSERVATION_NAMES
        ):
            raise ValueError(
                f"Bug2 reads the task's observation with the pose appended, shape "
                f"({self.observation_size},) or (n, {self.observation_size}), got {shape}: "
                "wrap the env with facl_nav.agents.bug2.wrap_env"
            )
        batch, single = observation_batch(observation, self.observation_size)
        plain = single and state is None
        if plain:  # the plain loop: Bug2 keeps its episode's state itself
            state, episode_start = self._plain.recall(batch[0], episode_start)
        st = self._state(state, episode_start, len(batch))
        actions = np.stack(
            [self.task.command_to_action(self.step_row(row, s), 0.0) for row, s in zip(batch, st)]
        )
        if plain:
            self._plain.keep(batch[0], st)
        return (actions[0] if single else actions), st

    def reset_state(self) -> None:
        """Forget the state the plain loop's :meth:`predict` keeps."""
        self._plain.reset()

    def __repr__(self) -> str:
        return f"Bug2(turn={self.turn!r}, wall {self.wall_m} m, front {self.front_hit_m} m)"
