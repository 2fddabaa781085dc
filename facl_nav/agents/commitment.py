"""The turn commitment of FACL's ``"committed"`` greedy readout (a departure from the paper).

Where the front closes in, the paper's weighted sum (4) can hold the robot still: the
firing rules of two neighbouring goal bearings elect opposite turns, and their weighted
sum is no turn at all, a stable point in front of an obstacle (benchmarks/RESULTS.md, "the
greedy readout"). The commitment is a hysteresis on the turn's direction, a policy state
of one number per episode (``direction``: -1 right, +1 left, 0 none):

* while the front is open (its nearer group at least ``commit_front_m``): the command is
  the readout's own, and no direction is held;
* when the front closes (under ``commit_front_m``), a direction is taken once: the
  readout's turn if it is at least ``min_turn_deg_s`` (the smallest candidate turn),
  else the goal's side; on a task without goal, away from the nearer side whatever the
  rules elect (the nearer of each side's two sonar groups: the turn the avoidance reward
  of section 4.2 pays +1 for); left on a tie;
* while it stays closed, the robot turns that way at ``max_turn_deg_s`` (the largest
  candidate turn), whatever the rules elect, until the front opens.

Without a goal the rules are not asked for the direction: in the tight corner
(``scenarios.py``) one avoidance seed in ten elected, at the pocket's mouth, a turn
towards the bar's tip, and the held turn took the robot back into the pocket, every time
round; away from the nearer side, 10 of 10 seeds leave it (benchmarks/RESULTS.md,
"obstacle avoidance").

With the fusion's frontal law (0 mm/s at 0.25 m, 350 mm/s from 1 m) the default 0.4 m is
where the law slows the robot to 70 mm/s, and the near peak of the fused front sets.

:func:`committed_turn` is one step of it; :class:`Commitment` applies it to the observation
rows of a task (where its front groups and goal bearing are) and keeps the per-row state
SB3's ``predict(state, episode_start)`` carries.

The ``"escape"`` readout (a departure from the paper) adds a Bug-like escape from concave
obstacles to the commitment. Inside a U whose bottom faces the goal, the commitment turns
the robot away from the bottom, and as soon as the front opens the rules steer it back at
the goal, into the bottom again: a loop the robot never leaves, since a memoryless policy
sees the same readings each time round (benchmarks/RESULTS.md, "the concave trap"). The
escape remembers where the loop began, as Lumelsky and Stepanov's Bug algorithms do:

* it starts when the front closes (the commitment takes a direction) across the way (both
  front groups under :data:`ESCAPE_FRONT_M`, a wall rather than a corner) while the goal
  lies within :data:`ESCAPE_GOAL_AHEAD_DEG` of the heading: the obstacle stands between
  the robot and its goal. The escape keeps the commitment's direction and the goal
  distance at the start, the *hit distance*;
* while it lasts, the learned rules read the goal at :data:`ESCAPE_SIDE_DEG` to the side
  away from which the commitment turned (the obstacle's side) instead of at its real
  bearing, and a closing front turns the robot the escape's way: the fused behaviour
  drives along the obstacle, towards a goal it cannot pass, and so follows its wall;
* it ends when the goal is :data:`ESCAPE_LEAVE_M` nearer than the hit distance (the robot
  got past the obstacle), or :data:`ESCAPE_GIVE_UP_M` farther (it is following a wall
  that leads away: the room's, or a long one), and the rules read the real bearing again.

Its state is three numbers per row: the commitment's direction, the escape's direction
(0: no escape) and the hit distance (m).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property
from typing import Any

import numpy as np

from facl_nav.envs.tasks import (
    FRONT_GROUP_NAMES,
    GOAL_OBSERVATION_NAMES,
    SONAR_GROUP_NAMES,
    side_distances,
)

#: The front distance (m) under which the committed readout holds its turn's direction.
COMMIT_FRONT_M = 0.4

# The escape (module docstring). Screened on the fused v1 models of seeds 0-3, the front
# condition also on seeds 4, 7 and 9 (benchmarks/screens/escape_screen.py; benchmarks/
# RESULTS.md, "the concave trap"): the U trap from 0-1 % to 98-100 %, the held-out maps 3
# points lower (walls followed that the commitment would have passed). Without the front
# condition the paper's protocol falls to 23-54 % on seeds 4, 7 and 9 (an escape started at
# a corner the commitment passes); without the give-up the maps lose up to 4 more points;
# a leave margin of 0.1 m ends the escape inside the U (0-1 %); with the goal within 10 deg
# instead of 30 the U falls to 17-100 %. Any side bearing from 25 deg reads the same (the
# fused bearing sets peak at +-25 deg).
#: An escape starts only if both front groups read under this (m) ...
ESCAPE_FRONT_M = 0.5
#: ... and the goal lies within this bearing of the heading (deg).
ESCAPE_GOAL_AHEAD_DEG = 30.0
#: During an escape the rules read the goal at this bearing (deg) on the obstacle's side.
ESCAPE_SIDE_DEG = 90.0
#: An escape ends when the goal is this much nearer than at its start (m) ...
ESCAPE_LEAVE_M = 0.3
#: ... or this much farther (m).
ESCAPE_GIVE_UP_M = 3.0
#: The state of one row of the escape readout: held direction, escape direction, hit (m).
ESCAPE_STATE_WIDTH = 3


def committed_turn(
    rot_deg_s: float,
    front_m: float,
    goal_angle_rad: float | None,
    direction: float,
    commit_front_m: float,
    min_turn_deg_s: float,
    max_turn_deg_s: float,
    sides_m: tuple[float, float] | None = None,
) -> tuple[float, float]:
    """One step of the commitment (module docstring).

    Args:
        rot_deg_s: the readout's rotation command (deg/s, + left).
        front_m: the nearer of the two front sonar groups (m).
        goal_angle_rad: the goal's bearing (rad, + left), or None for a task without goal.
        direction: the held direction from the last step (-1, 0 or +1).
        commit_front_m: the front distance (m) under which the direction is held.
        min_turn_deg_s: a readout turn at least this fast gives the direction (deg/s).
        max_turn_deg_s: the rate of the held turn (deg/s).
        sides_m: without goal, the nearest obstacle on the right and on the left (m,
            :func:`facl_nav.envs.tasks.side_distances`); None: left.

    Returns:
        ``(rotation deg/s, direction)``: the command to execute and the state to pass on.
    """
    if front_m >= commit_front_m:
        return rot_deg_s, 0.0
    if direction == 0.0:
        if goal_angle_rad is None:  # the turn the avoidance reward (section 4.2) pays
            direction = -1.0 if sides_m is not None and sides_m[1] < sides_m[0] else 1.0
        elif abs(rot_deg_s) >= min_turn_deg_s:
            direction = math.copysign(1.0, rot_deg_s)
        else:
            direction = -1.0 if goal_angle_rad < 0.0 else 1.0
    return direction * max_turn_deg_s, direction


def escape_goes_on(goal_m: float, escape: float, hit_m: float) -> float:
    """The escape's direction after its end test (module docstring): ``escape`` (-1 or +1)
    while the goal distance ``goal_m`` (m) stays within (hit - :data:`ESCAPE_LEAVE_M`,
    hit + :data:`ESCAPE_GIVE_UP_M`] of the hit distance ``hit_m`` (m), else 0; 0 stays 0."""
    if escape == 0.0:
        return 0.0
    if goal_m < hit_m - ESCAPE_LEAVE_M or goal_m > hit_m + ESCAPE_GIVE_UP_M:
        return 0.0
    return escape


def escape_bearing(escape: float) -> float:
    """The goal bearing (rad, + left) the rules read during an escape of direction
    ``escape`` (+1: the robot turned left, the obstacle is on its right)."""
    return -escape * math.radians(ESCAPE_SIDE_DEG)


def escape_starts(
    held_before: float, held_after: float, fronts_m: tuple[float, float], goal_angle_rad: float
) -> bool:
    """Does an escape start? The commitment has just taken a direction (``held_before``
    0, ``held_after`` not), both front groups ``fronts_m`` (m) read under
    :data:`ESCAPE_FRONT_M` and the goal is within :data:`ESCAPE_GOAL_AHEAD_DEG` ahead."""
    across = max(fronts_m) < ESCAPE_FRONT_M
    ahead = abs(goal_angle_rad) < math.radians(ESCAPE_GOAL_AHEAD_DEG)
    return held_before == 0.0 and held_after != 0.0 and across and ahead


@dataclass(frozen=True)
class Commitment:
    """Where the committed readout reads the front and the goal (bearing, distance) in an
    observation, and its two turn rates (deg/s): the smallest and largest candidate."""

    groups: tuple[int, int, int, int]
    goal_angle: int | None
    goal_distance: int | None
    min_turn_deg_s: float
    max_turn_deg_s: float

    @cached_property
    def front(self) -> tuple[int, int]:
        """Where the two front groups (:data:`FRONT_GROUP_NAMES`) are in an observation."""
        a, b = (self.groups[SONAR_GROUP_NAMES.index(n)] for n in FRONT_GROUP_NAMES)
        return a, b

    @classmethod
    def of(cls, names: tuple[str, ...], rotations: tuple[float, ...]) -> Commitment | None:
        """The commitment of a task with these observations and rotations; None without
        sonar groups (goal seeking), where the readout is the weighted sum."""
        if not all(n in names for n in SONAR_GROUP_NAMES):
            return None
        turns = [abs(r) for r in rotations if r != 0.0]
        angle, distance = GOAL_OBSERVATION_NAMES
        return cls(
            groups=tuple(names.index(n) for n in SONAR_GROUP_NAMES),  # type: ignore[arg-type]
            goal_angle=names.index(angle) if angle in names else None,
            goal_distance=names.index(distance) if distance in names else None,
            min_turn_deg_s=min(turns),
            max_turn_deg_s=max(turns),
        )

    @staticmethod
    def start(state: Any, episode_start: Any, n: int, escape: bool = False) -> np.ndarray:
        """The states of ``n`` rows: ``state`` (None: all 0), then 0 where ``episode_start``
        is True; a ValueError for a state of another shape.

        The committed readout's state is one held direction per row, shape ``(n,)``; the
        escape readout's (``escape=True``) is ``(n, 3)``: held direction, escape direction
        (each -1, 0 or 1) and hit distance (m, finite, >= 0).
        """
        shape = (n, ESCAPE_STATE_WIDTH) if escape else (n,)
        if state is None:
            return np.zeros(shape)
        try:
            held = np.array(state, dtype=np.float64)
        except (TypeError, ValueError):
            held = np.full(n + 1, np.nan)  # not numbers: refused below
        directions = held[..., :2] if escape and held.ndim == 2 else held
        if (
            held.shape != shape
            or not np.all(np.isin(directions, (-1.0, 0.0, 1.0)))
            or not np.all(np.isfinite(held))
            or (escape and np.any(held[:, 2] < 0.0))
        ):
            what = (
                "three numbers per observation row (held direction and escape direction,"
                " each -1, 0 or 1, and the hit distance in m, >= 0)"
                if escape
                else "one direction (-1, 0 or 1) per observation row"
            )
            raise ValueError(
                f"the {'escape' if escape else 'committed'} readout's state must be the"
                f" array predict returned, {what}, shape {shape}, got {state!r}"
            )
        if episode_start is not None:
            starts = np.broadcast_to(np.asarray(episode_start, dtype=bool).reshape(-1), (n,))
            held[starts] = 0.0
        return held

    def escape_row(self, row: np.ndarray, state: np.ndarray) -> np.ndarray:
        """The escape's first half on one row: end it if its test says so (``state`` is
        updated in place), and return the row the rules read (the goal at the escape's
        side bearing while it lasts, the row itself otherwise)."""
        assert self.goal_angle is not None and self.goal_distance is not None
        state[1] = escape_goes_on(float(row[self.goal_distance]), state[1], state[2])
        if state[1] == 0.0:
            return row
        seen = np.array(row, copy=True)
        seen[self.goal_angle] = escape_bearing(state[1])
        state[0] = state[1]  # a closing front turns the escape's way
        return seen

    def escape_turn(
        self,
        row: np.ndarray,
        seen: np.ndarray,
        rot: float,
        state: np.ndarray,
        commit_front_m: float,
    ) -> float:
        """The escape's second half: the commitment's turn (:meth:`turn`) on ``seen``, the
        row the rules read (:meth:`escape_row`), then the start of an escape, judged on
        ``row``, the real observation (``state`` updated in place). Returns the rotation to
        execute (deg/s)."""
        assert self.goal_angle is not None and self.goal_distance is not None
        before = state[0]
        rot, state[0] = self.turn(seen, rot, before, commit_front_m)
        fronts = (float(row[self.front[0]]), float(row[self.front[1]]))
        if state[1] == 0.0 and escape_starts(before, state[0], fronts, float(row[self.goal_angle])):
            state[1], state[2] = state[0], float(row[self.goal_distance])
        return rot

    def turn(
        self, row: np.ndarray, rot: float, held: float, commit_front_m: float
    ) -> tuple[float, float]:
        """:func:`committed_turn` on one observation row."""
        front = min(float(row[self.front[0]]), float(row[self.front[1]]))
        angle = None if self.goal_angle is None else float(row[self.goal_angle])
        sides = side_distances([float(row[i]) for i in self.groups])
        return committed_turn(
            rot, front, angle, held, commit_front_m, self.min_turn_deg_s, self.max_turn_deg_s, sides
        )
