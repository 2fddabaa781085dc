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
  else the goal's side (left on a tie);
* while it stays closed, the robot turns that way at ``max_turn_deg_s`` (the largest
  candidate turn), whatever the rules elect, until the front opens.

With the fusion's frontal law (0 mm/s at 0.25 m, 350 mm/s from 1 m) the default 0.4 m is
where the law slows the robot to 70 mm/s, and the near peak of the fused front sets.

:func:`committed_turn` is one step of it; :class:`Commitment` applies it to the observation
rows of a task (where its front groups and goal bearing are) and keeps the per-row state
SB3's ``predict(state, episode_start)`` carries.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from facl_nav.envs.tasks import FRONT_GROUP_NAMES, GOAL_OBSERVATION_NAMES

#: The front distance (m) under which the committed readout holds its turn's direction.
COMMIT_FRONT_M = 0.4


def committed_turn(
    rot_deg_s: float,
    front_m: float,
    goal_angle_rad: float | None,
    direction: float,
    commit_front_m: float,
    min_turn_deg_s: float,
    max_turn_deg_s: float,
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

    Returns:
        ``(rotation deg/s, direction)``: the command to execute and the state to pass on.
    """
    if front_m >= commit_front_m:
        return rot_deg_s, 0.0
    if direction == 0.0:
        if abs(rot_deg_s) >= min_turn_deg_s:
            direction = math.copysign(1.0, rot_deg_s)
        else:
            direction = -1.0 if goal_angle_rad is not None and goal_angle_rad < 0.0 else 1.0
    return direction * max_turn_deg_s, direction


@dataclass(frozen=True)
class Commitment:
    """Where the committed readout reads the front and the goal's bearing in an
    observation, and its two turn rates (deg/s): the smallest and largest candidate."""

    front: tuple[int, int]
    goal_angle: int | None
    min_turn_deg_s: float
    max_turn_deg_s: float

    @classmethod
    def of(cls, names: tuple[str, ...], rotations: tuple[float, ...]) -> Commitment | None:
        """The commitment of a task with these observations and rotations; None without
        front sonar groups (goal seeking), where the readout is the weighted sum."""
        if not all(n in names for n in FRONT_GROUP_NAMES):
            return None
        turns = [abs(r) for r in rotations if r != 0.0]
        angle = GOAL_OBSERVATION_NAMES[0]
        return cls(
            front=(names.index(FRONT_GROUP_NAMES[0]), names.index(FRONT_GROUP_NAMES[1])),
            goal_angle=names.index(angle) if angle in names else None,
            min_turn_deg_s=min(turns),
            max_turn_deg_s=max(turns),
        )

    @staticmethod
    def start(state: Any, episode_start: Any, n: int) -> np.ndarray:
        """The held directions of ``n`` rows: ``state`` (None: all 0), then 0 where
        ``episode_start`` is True; a ValueError for a state of another shape."""
        if state is None:
            return np.zeros(n)
        try:
            held = np.array(state, dtype=np.float64).reshape(-1)
        except (TypeError, ValueError):
            held = np.full(n + 1, np.nan)  # not numbers: refused below
        if held.shape != (n,) or not np.all(np.isin(held, (-1.0, 0.0, 1.0))):
            raise ValueError(
                f"the committed readout's state must be the array predict returned, one"
                f" direction (-1, 0 or 1) per observation row ({n}), got {state!r}"
            )
        if episode_start is not None:
            starts = np.broadcast_to(np.asarray(episode_start, dtype=bool).reshape(-1), (n,))
            held[starts] = 0.0
        return held

    def turn(
        self, row: np.ndarray, rot: float, held: float, commit_front_m: float
    ) -> tuple[float, float]:
        """:func:`committed_turn` on one observation row."""
        front = min(float(row[self.front[0]]), float(row[self.front[1]]))
        angle = None if self.goal_angle is None else float(row[self.goal_angle])
        return committed_turn(
            rot, front, angle, held, commit_front_m, self.min_turn_deg_s, self.max_turn_deg_s
        )
