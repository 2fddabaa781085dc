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
"""

from __future__ import annotations

import math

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
