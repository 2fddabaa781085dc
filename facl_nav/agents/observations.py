"""What every facl-nav policy's ``predict`` shares (numpy only, so that a hand-written agent
loads without the FACL package and numba): the observation check, and the state kept for
SB3's plain loop."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np


def observation_batch(observation: Any, dim: int) -> tuple[np.ndarray, bool]:
    """``(batch (n, dim) float64, whether one observation (dim,) was given)``, for the
    ``predict`` of every facl-nav policy; a wrong shape or a NaN is a ValueError."""
    obs = np.asarray(observation, dtype=np.float64)
    single = obs.ndim == 1
    batch = obs.reshape(1, -1) if single else obs
    if batch.ndim != 2 or batch.shape[1] != dim:
        raise ValueError(
            f"expected an observation of shape ({dim},) or (n, {dim}), got {obs.shape}"
        )
    if not np.all(np.isfinite(batch)):
        raise ValueError("the observation has a NaN or infinite entry")
    return batch, single


#: SB3's plain loop, ``action, _ = policy.predict(obs)``: a new episode is seen when the
#: goal's distance (m) or bearing (rad) jumps from one observation to the next by more than
#: ten times what the robot moves (0.035 m) or turns (0.035 rad at 20 deg/s, 0.1 rad at 60)
#: in a 100 ms step ...
NEW_EPISODE_GOAL_JUMP_M = 0.35
NEW_EPISODE_BEARING_JUMP_RAD = 1.0
#: ... or, without a goal, when the sonar groups change by more than this (m, summed).
NEW_EPISODE_SONAR_JUMP_M = 3.0


def goal_in_odometry(
    row: np.ndarray, pose_at: int, angle_at: int, distance_at: int
) -> tuple[float, float]:
    """The goal (m) in the odometry frame, from an observation that holds the pose
    ``(x, y, theta)`` at ``pose_at`` and the goal's bearing and distance at ``angle_at``
    and ``distance_at``."""
    x, y, heading = (float(v) for v in row[pose_at : pose_at + 3])
    theta, rho = float(row[angle_at]), float(row[distance_at])
    return x + rho * math.cos(heading + theta), y + rho * math.sin(heading + theta)


def pose_and_goal_continue(
    pose_at: int, angle_at: int, distance_at: int
) -> Callable[[np.ndarray, np.ndarray], bool]:
    """The :class:`PlainLoopMemory` test of a policy that reads the pose: ``row`` continues
    ``last`` unless the robot or the goal it places (:func:`goal_in_odometry`) jumped by
    more than :data:`NEW_EPISODE_GOAL_JUMP_M`."""

    def continues(last: np.ndarray, row: np.ndarray) -> bool:
        moved = math.hypot(row[pose_at] - last[pose_at], row[pose_at + 1] - last[pose_at + 1])
        gx, gy = goal_in_odometry(last, pose_at, angle_at, distance_at)
        hx, hy = goal_in_odometry(row, pose_at, angle_at, distance_at)
        return max(moved, math.hypot(hx - gx, hy - gy)) <= NEW_EPISODE_GOAL_JUMP_M

    return continues


class PlainLoopMemory:
    """The state a stateful policy keeps itself for SB3's plain loop: one unbatched
    observation at a time and no state passed (``action, _ = policy.predict(obs)``).

    ``continues(last, row)`` says whether observation ``row`` is the next of ``last`` in
    the same episode. :meth:`recall` gives the ``(state, episode_start)`` to predict with:
    the kept state and ``[False]`` when the row continues the last one, else ``(None,
    episode_start)`` (a new episode: the policy starts afresh); :meth:`keep` stores what the
    policy returned.
    """

    def __init__(self, continues: Callable[[np.ndarray, np.ndarray], bool]) -> None:
        self.continues = continues
        self.reset()

    def reset(self) -> None:
        """Forget the kept state: the next observation starts an episode."""
        self.state: Any = None
        self.last: np.ndarray | None = None

    def recall(self, row: np.ndarray, episode_start: Any) -> tuple[Any, Any]:
        starts = episode_start is not None and bool(np.any(episode_start))
        if starts or self.last is None or self.last.shape != row.shape:
            return None, episode_start
        if not self.continues(self.last, row):
            return None, episode_start
        return self.state, np.array([False])

    def keep(self, row: np.ndarray, state: Any) -> None:
        self.state, self.last = state, row
