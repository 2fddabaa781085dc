"""The oracle: A* on the true map inflated by the robot's radius, then a path follower.

It is the ceiling of the goal-directed fused task, not a competitor (docs/design.md
section 4c): it knows the map, so its success and SPL say what is possible on a map family
under the task's action limits (v1: 20 deg/s of rotation, the translation imposed by the
frontal law, so a 1 m turning circle at the top speed). Every other agent sees only the
paper's observation.

The harness builds an agent from one env and evaluates it on others, calling
``agent.predict(obs)`` with observations only; so the map reaches the oracle through the
observation of a wrapped env, :class:`PlannedPath` (``wrap_env(env)``), and :class:`Oracle`
is a plain SB3-shaped policy of that observation, with no state.

Planner (:func:`plan_path`, at reset, and again when the robot strays):

1. A* (:meth:`facl_nav.envs.planning.OccupancyGrid.path_cells`, the project's one A*) on
   the scenario's grid (:attr:`~facl_nav.envs.scenarios.Scenario.grid`: 0.1 m cells whose
   centre is farther than the robot's radius from every wall), each step's length weighted
   by ``1 + CLEARANCE_WEIGHT * ((PREFERRED_CLEARANCE_M - c) / (PREFERRED_CLEARANCE_M -
   RADIUS))^2`` on a cell of clearance ``c < PREFERRED_CLEARANCE_M`` (c: the exact distance
   from the cell's centre to the nearest wall): a costmap, as ROS's inflation layer. Where
   there is room the path keeps away from walls (room to turn, since the robot cannot slow
   for a turn); where there is none (a 0.8 m door) it takes the middle, and no passage the
   radius grid has is closed. (The alternative, a grid inflated 0.35-0.45 m with a fallback
   to the radius grid, closes every door under 0.7-0.9 m, so on the floors it would fall
   back, at the places that need the room most, to the plain shortest path, which drives
   76 % of the tuning floors (below); not measured itself.)
2. The cells are pulled taut into waypoints: from each kept point, the farthest later cell
   whose straight segment keeps a clearance of ``min(PULL_CLEARANCE_M, the lowest clearance
   of the cells it replaces) - PULL_TOLERANCE_M`` (exact segment-to-wall distance) and
   stays in free cells (:meth:`~facl_nav.envs.planning.OccupancyGrid.line_of_sight`). The
   taut path's corners keep 0.6 m from obstacle corners where the A* path had that much, so
   the follower can cut them.

Follower (the observation of :class:`PlannedPath`, the action of :class:`Oracle`):

* pure pursuit (Coulter 1992): the carrot is the point of the path a lookahead ``L``
  beyond the robot's projection on it (searched from the last projection, 0.5 m back to
  2 m ahead, so that it never jumps to a later leg that passes near); the curvature
  ``2 sin(bearing) / distance`` of the carrot times the translation ``v`` the task's law
  will impose (known from the sonar groups of the observation) is the rotation, saturated
  at the top rotation;
* the lookahead follows the speed, ``L = clip(LOOKAHEAD_TIME_S * v, MIN_LOOKAHEAD_M,
  MAX_LOOKAHEAD_M)``, so it is curvature-aware through the only speed control the task
  has: at the top speed it is 1.05 m, the 1 m turning radius (a nearer carrot asks for
  curvatures the 20 deg/s cannot give and the robot overshoots); where the frontal law
  slows the robot (a wall ahead: a door, a corner, a dead end) the carrot comes in to 0.4 m
  and the robot takes the turn close;
* turning on the spot: with the translation under :data:`CREEP_M_S` (the frontal law
  holds the robot at a wall) or the carrot behind it (bearing beyond 90 degrees), the
  rotation is at least ``HEADING_GAIN * bearing``;
* safety layer (privileged, after the dynamic window approach of Fox, Burgard and Thrun
  1997): the wrapper simulates on the true map each of :data:`CANDIDATES` (fractions of the
  top rotation) held for :data:`SAFETY_HORIZON_S`, the task's translation law applied to
  simulated front sonars, and reports for each the time before contact. This is the env's
  own model: on 40 floors x 5 rotations held 6 s from the start, the rollout and the env
  touched at the same step 200 times out of 200. The agent keeps the pure-pursuit rotation
  if both candidates around it are safe for the whole horizon, else takes the safe
  candidate nearest it, else the one that touches last. The sonar groups would be a
  weaker safety layer (they see nothing beyond 90 degrees, miss thin jambs between rays,
  and the jambs they see are where the path must go; not measured). Two additions were
  measured and left out: committing to the override's turn direction until the pure
  pursuit agrees (so as not to swing back into a trap the horizon no longer sees) cost 4
  more timeouts in 400 tuning episodes; not counting "no rotation" as safe while the
  frontal law holds the robot (a stop that is safe for ever) changed nothing in 500;
* replanning: a new path from where the robot is when it strays more than
  :data:`REPLAN_CROSS_TRACK_M` from the path or a wall stands between it and its carrot
  (the start's turning circle, or the safety layer, took it off), at most once every
  :data:`REPLAN_MIN_STEPS` steps.

Observation of :class:`PlannedPath`: the task's, then :data:`PLAN_OBSERVATION_NAMES`: the
carrot's bearing (rad, robot frame, + left) and distance (m), the signed cross-track
distance (m, + when the robot is left of the path), the path length still to go (m), and
the safe time (s, in [0, horizon]) of each candidate rotation.

Tuning: seeds 200000-200099 of FusedNavigation-v1 (clutter) and IndoorNavigation-v1
(floors), 100 episodes each, success first and SPL second (the constants below say what
was measured); then 400 episodes (those, 200100-200199 of the floors and 200000-200099 of
the office with random starts and goals) between the two best settings, where success
chose the preferred clearance 1.0 m and lookahead 3 s (399 of 400) over 0.7 m and 4 s (398,
but SPL +0.02). The ingredients, each removed alone (floors / clutter success, 100
episodes): no costmap (the plain shortest path: weight 0, pull 0.25 m) 76 % / 93 %, no
safety layer 98 % / 100 %, no replanning 98 % / 97 %, neither (the pure pursuit alone on
the costmap's path) 94 % / 97 %.

Measured on the evaluation seeds 100000-100099 (``run_episodes`` with ``batch_policy``,
SPL by ``default_shortest_path_fn``): FusedNavigation-v1's random maps 100 % (no
collision, no timeout; SPL 0.914, 27.0 s to the goal), its office (one fixed start and
goal: every seed the same episode) 100 % (SPL 0.998, 73.2 s) and with random starts and
goals (``randomize=True``, 1500 steps) 99 % (a timeout; SPL 0.855), IndoorNavigation-v1's
floors 100 % (SPL 0.902, 53.3 s). On the floors the pure pursuit alone gets 87 % (5 %
collisions, 8 % timeouts): under the 20 deg/s a map-knowing controller needs more than a
path follower, but not more rotation. The action screen
(``benchmarks/screens/oracle_action_screen.py``,
``benchmarks/results/screens/oracle_action.jsonl``) varies the action limits: the oracle
stays at 100 % from 20 to 60 deg/s with either law (SPL 0.90 to 0.95), the pure pursuit
alone rises to 95-97 %.

Usage, with Stable-Baselines3's ``predict`` shape::

    env = wrap_env(gym.make("facl_nav/IndoorNavigation-v1"))
    oracle = Oracle(env)
    obs, info = env.reset(seed=100_000)
    action, _ = oracle.predict(obs, deterministic=True)
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
from numba import njit

from facl_nav.agents.observations import observation_batch
from facl_nav.envs import geometry
from facl_nav.envs.pioneer import CONTROL_PERIOD, RADIUS, SONAR_MIN_RANGE, SONAR_MOUNTS
from facl_nav.envs.scenarios import Scenario
from facl_nav.envs.tasks import (
    FRONTAL_FULL_SPEED_DISTANCE,
    FRONTAL_STOP_DISTANCE,
    MAX_TRANSLATION_MM_S,
    Task,
    wrap_angle,
)

# --- planner ------------------------------------------------------------------------------
#: Clearance (m) under which a cell costs more to cross: about the turning radius at the
#: top speed. Tuning SPL (floors / clutter; 100 % success but where said): 0.5 m 0.958 /
#: 0.927 (clutter 99 %), 0.7 m 0.946 / 0.928, 1.0 m 0.927 / 0.912, 1.3 m - / 0.895. 1.0 m
#: won the 400-episode check against 0.7 m (module docstring).
PREFERRED_CLEARANCE_M = 1.0
#: Extra cost per unit of length of a cell at the robot's radius from a wall (it falls
#: quadratically to 0 at PREFERRED_CLEARANCE_M). Clutter SPL (100 % success): weight 1
#: 0.932, 4 0.912, 10 0.891; 4 kept, as the floors' narrow places need the cost (weight 0:
#: 76 % of floors), and 1 was not measured on floors.
CLEARANCE_WEIGHT = 4.0
#: Clearance (m) the taut path keeps where the A* path had it (the pure pursuit cuts
#: corners). Clutter SPL: 0.4 m 0.920 (but 2.6 s slower), 0.6 m 0.912, 0.8 m 0.906.
PULL_CLEARANCE_M = 0.6
#: Slack (m) of the pulled segments' clearance against the cells': half a cell.
PULL_TOLERANCE_M = 0.05

# --- follower -----------------------------------------------------------------------------
#: Lookahead (m) per m/s of translation: 1.05 m at the top speed, the turning radius at
#: 20 deg/s. Tuning SPL (floors / clutter, 100 % success): 2 s 0.906 / 0.901, 3 s 0.927 /
#: 0.912, 4 s 0.934 / 0.915; with a 0.7 m preferred clearance 4 s 0.949 / 0.931, which
#: lost the 400-episode check (module docstring).
LOOKAHEAD_TIME_S = 3.0
#: Shortest and longest lookahead (m). 0.4 m keeps the carrot outside the footprint (0.25
#: m) when the frontal law stops the robot; 1.2 m is the turning radius and a bit (it binds
#: only for a lookahead_time above 3.4 s: 3 s x 0.35 m/s = 1.05 m). Clutter SPL: a 0.8 m
#: cap 0.907, 1.2 m 0.912, 1.6 m 0.912.
MIN_LOOKAHEAD_M = 0.4
MAX_LOOKAHEAD_M = 1.2
#: Projection window (m) behind and ahead of the last projection on the path (chosen: 2 m
#: is beyond a step's travel and short of a path's return past itself).
PROJECTION_BACK_M = 0.5
PROJECTION_AHEAD_M = 2.0
#: Turn-on-the-spot gain (rad/s of rotation per rad of carrot bearing: full rate from 13
#: degrees), and the translation (m/s) under which the frontal law holds the robot. Chosen,
#: not tuned.
HEADING_GAIN = 1.5
CREEP_M_S = 0.05
#: Replanning: the cross-track distance (m) at which the robot has left the path, and the
#: fewest steps between two plans (a plan of a 20 x 20 m floor costs about 0.1 s). Chosen;
#: replanning on these triggers is worth 2 points of floors and 3 of clutter (above).
REPLAN_CROSS_TRACK_M = 0.5
REPLAN_MIN_STEPS = 10

# --- safety layer -------------------------------------------------------------------------
#: Candidate rotations, as fractions of the task's top rotation (the fused task's 5 discrete
#: rotations and the 4 half-way ones).
CANDIDATES = (-1.0, -0.75, -0.5, -0.25, 0.0, 0.25, 0.5, 0.75, 1.0)
#: Rollout horizon (s): 3 s is 1 m at the top speed and a 60 degree turn at 20 deg/s.
#: Holding each candidate for 0.2, 0.6 or 1.2 s and then going straight, as more ways out,
#: measured the same on the floors (100 %) at 4 times the rollouts. Clutter: 2 s the same as 3 s.
SAFETY_HORIZON_S = 3.0
#: A rollout touches when it comes this near a wall (m, beyond the radius): the env's own
#: contact tolerance (facl_nav.envs.world.CONTACT_TOLERANCE, 5 mm) plus 1 mm. Measured
#: against 20 mm: the same on clutter, but 20 mm stalls a robot started in a door on the
#: floors (tuning seed 200035 timed out: its way out passes the jamb 6 mm off).
SAFETY_MARGIN_M = 0.006
#: Walls farther than this (m) from the robot cannot matter to a rollout: its travel over the
#: horizon (1.05 m) + the sonar mount (0.17 m) + the frontal law's range (1 m) + the radius.
SAFETY_REACH_M = 2.6

#: Names of the entries :class:`PlannedPath` appends to the task's observation.
PLAN_OBSERVATION_NAMES = (
    "carrot_bearing",
    "carrot_distance",
    "cross_track",
    "path_remaining",
    *(f"safe_time_{f:+.2f}" for f in CANDIDATES),
)
#: Bound (m) of the appended distances: every facl-nav map lies within 20 m x 20 m.
DISTANCE_BOUND_M = 100.0
#: The front sonars of the frontal law (min(d30, d10) and min(g10, g30): ring 2 to 5).
_FRONT_MOUNTS = np.ascontiguousarray(SONAR_MOUNTS[2:6])


@dataclass(frozen=True)
class ActionLimits:
    """What the task lets the robot do: the top rotation (deg/s) and the translation law,
    ``top_mm_s * clip((front - stop_m) / (full_m - stop_m), 0, 1) * (1 - turn_slowdown *
    |rotation| / top_rotation)`` with ``front`` the nearer front sonar group (m).

    Read from the task (:meth:`of`): its rotations, and ``turn_slowdown`` where the task
    has one (TaskConfig's option; 0 in v1, the frontal law alone), so the pure pursuit and
    the safety layer's model follow any action variant
    (``benchmarks/screens/oracle_action_screen.py``).
    """

    top_rot_deg_s: float
    stop_m: float = FRONTAL_STOP_DISTANCE
    full_m: float = FRONTAL_FULL_SPEED_DISTANCE
    top_mm_s: float = MAX_TRANSLATION_MM_S
    turn_slowdown: float = 0.0

    @classmethod
    def of(cls, task: Task) -> ActionLimits:
        """The limits of a task: its top rotation, and its ``turn_slowdown`` attribute if
        it has one (0 otherwise)."""
        return cls(
            float(max(task.rotations_deg_s)), turn_slowdown=getattr(task, "turn_slowdown", 0.0)
        )

    def translation_m_s(self, front: float, fraction: float) -> float:
        """The translation (m/s) at this frontal distance (m) and rotation (a fraction of
        the top rotation)."""
        ramp = min(1.0, max(0.0, (front - self.stop_m) / (self.full_m - self.stop_m)))
        return self.top_mm_s / 1000.0 * ramp * (1.0 - self.turn_slowdown * abs(fraction))


# --- numba kernels ------------------------------------------------------------------------
@njit(cache=True)
def _cell_clearance(
    xs: np.ndarray, ys: np.ndarray, free: np.ndarray, segs: np.ndarray
) -> np.ndarray:
    """Distance (m) from each free cell's centre to the nearest segment (0 elsewhere)."""
    out = np.zeros(free.shape)
    for r in range(free.shape[0]):
        for c in range(free.shape[1]):
            if free[r, c]:
                out[r, c] = geometry.point_segments_distance(xs[c], ys[r], segs)
    return out


@njit(cache=True)
def segment_clearance(ax: float, ay: float, bx: float, by: float, segs: np.ndarray) -> float:
    """Smallest distance (m) from the segment AB to any of ``segs`` ((M, 4) x0, y0, x1, y1
    m): 0 if it crosses one, else the least of the four endpoint-to-segment distances."""
    best = np.inf
    ex, ey = bx - ax, by - ay
    ll = ex * ex + ey * ey
    for k in range(segs.shape[0]):
        cx, cy, dx, dy = segs[k, 0], segs[k, 1], segs[k, 2], segs[k, 3]
        if geometry.segments_intersect(ax, ay, bx, by, cx, cy, dx, dy):
            return 0.0
        fx, fy = dx - cx, dy - cy
        mm = fx * fx + fy * fy
        d = min(
            geometry._segment_distance(ax, ay, cx, cy, fx, fy, mm),
            geometry._segment_distance(bx, by, cx, cy, fx, fy, mm),
            geometry._segment_distance(cx, cy, ax, ay, ex, ey, ll),
            geometry._segment_distance(dx, dy, ax, ay, ex, ey, ll),
        )
        if d < best:
            best = d
    return best


@njit(cache=True)
def _near_segments(x: float, y: float, segs: np.ndarray, reach: float) -> np.ndarray:
    """Mask of the segments within ``reach`` (m) of the point."""
    keep = np.zeros(segs.shape[0], dtype=np.bool_)
    for k in range(segs.shape[0]):
        ax, ay = segs[k, 0], segs[k, 1]
        ex, ey = segs[k, 2] - ax, segs[k, 3] - ay
        keep[k] = geometry._segment_distance(x, y, ax, ay, ex, ey, ex * ex + ey * ey) <= reach
    return keep


@njit(cache=True)
def _safe_steps(
    x0: float,
    y0: float,
    th0: float,
    fractions: np.ndarray,
    top_w: float,
    n_steps: int,
    dt: float,
    segs: np.ndarray,
    mounts: np.ndarray,
    offsets: np.ndarray,
    limits: np.ndarray,
    margin: float,
) -> np.ndarray:
    """For each rotation (a fraction of ``top_w`` rad/s) held from the pose, the steps
    before the robot comes within ``margin`` (m) of a segment (``n_steps`` if it does not).

    The env's model: each period the translation is the law ``limits`` = (stop m, full m,
    top m/s, turn slowdown) of the front sonars' nearest ray (cast from ``mounts`` across
    ``offsets``, clamped below at the sonar's minimum range), then the pose moves as pymunk
    integrates it (x += v cos(theta) dt, y += v sin(theta) dt, theta += w dt)."""
    stop_m, full_m, v_top, slowdown = limits[0], limits[1], limits[2], limits[3]
    out = np.empty(fractions.shape[0])
    for i in range(fractions.shape[0]):
        x, y, th = x0, y0, th0
        w = fractions[i] * top_w
        factor = 1.0 - slowdown * abs(fractions[i])
        tau = n_steps
        for t in range(n_steps):
            c, s = np.cos(th), np.sin(th)
            front = full_m
            for m in range(mounts.shape[0]):
                ox = x + c * mounts[m, 0] - s * mounts[m, 1]
                oy = y + s * mounts[m, 0] + c * mounts[m, 1]
                for j in range(offsets.shape[0]):
                    a = th + mounts[m, 2] + offsets[j]
                    d = geometry.ray_segments_hit(ox, oy, np.cos(a), np.sin(a), segs)
                    if d < front:
                        front = d
            front = max(front, SONAR_MIN_RANGE)
            v = v_top * min(1.0, max(0.0, (front - stop_m) / (full_m - stop_m))) * factor
            x += v * c * dt
            y += v * s * dt
            th += w * dt
            if geometry.point_segments_distance(x, y, segs) - RADIUS <= margin:
                tau = t
                break
        out[i] = tau
    return out


# --- planning -----------------------------------------------------------------------------
def clearance_field(scenario: Scenario) -> np.ndarray:
    """The clearance (m) of every free cell of ``scenario.grid`` (distance from its centre to
    the nearest wall or obstacle edge), 0 on the other cells."""
    grid = scenario.grid
    return _cell_clearance(grid.xs, grid.ys, grid.free, scenario.segments)


def plan_path(
    scenario: Scenario,
    start: tuple[float, float],
    goal: tuple[float, float],
    preferred_clearance: float = PREFERRED_CLEARANCE_M,
    clearance_weight: float = CLEARANCE_WEIGHT,
    pull_clearance: float = PULL_CLEARANCE_M,
    clearance: np.ndarray | None = None,
) -> np.ndarray | None:
    """The oracle's path from ``start`` to ``goal`` (m) on the scenario's grid: an (n, 2)
    array of waypoints (m) from start to goal, or None if no free path joins them (module
    docstring, Planner). ``clearance`` is :func:`clearance_field` if known."""
    grid = scenario.grid
    segs = scenario.segments
    if clearance is None:
        clearance = clearance_field(scenario)
    span = max(preferred_clearance - RADIUS, 1e-6)
    cost = clearance_weight * np.clip((preferred_clearance - clearance) / span, 0.0, 1.0) ** 2
    cells = grid.path_cells(tuple(start), tuple(goal), cost)
    if cells is None:
        return None
    points = [tuple(start)] + [(grid.xs[c], grid.ys[r]) for r, c in cells] + [tuple(goal)]
    clear = [clearance[cells[0]]] + [clearance[rc] for rc in cells] + [clearance[cells[-1]]]
    kept, i, n = [points[0]], 0, len(points)
    while i < n - 1:
        lowest, best = min(clear[i], clear[i + 1]), i + 1
        for k in range(i + 2, n):
            lowest = min(lowest, clear[k])
            need = max(min(pull_clearance, lowest) - PULL_TOLERANCE_M, RADIUS + 1e-3)
            p, q = points[i], points[k]
            if segment_clearance(p[0], p[1], q[0], q[1], segs) >= need and grid.line_of_sight(p, q):
                best = k
            elif k - best > 30:  # 3 m of cells past the last visible one: stop looking
                break
        kept.append(points[best])
        i = best
    return np.array(kept, dtype=np.float64)


class Polyline:
    """A path of waypoints ``points`` ((n, 2) m), measured by its arc length ``s`` (m)."""

    def __init__(self, points: np.ndarray) -> None:
        self.points = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        if len(self.points) < 2:
            self.points = np.vstack([self.points, self.points])
        d = np.diff(self.points, axis=0)
        self.lengths = np.hypot(d[:, 0], d[:, 1])
        self.s = np.concatenate([[0.0], np.cumsum(self.lengths)])
        self.length = float(self.s[-1])

    def point_at(self, s: float) -> np.ndarray:
        """The point (m) at arc length ``s`` (clipped to the path)."""
        s = min(max(s, 0.0), self.length)
        k = min(max(int(np.searchsorted(self.s, s, side="right")) - 1, 0), len(self.lengths) - 1)
        if self.lengths[k] == 0.0:
            return self.points[k + 1].copy()
        t = (s - self.s[k]) / self.lengths[k]
        return self.points[k] + t * (self.points[k + 1] - self.points[k])

    def project(
        self, xy: np.ndarray, s_from: float, back: float, ahead: float
    ) -> tuple[float, float]:
        """The arc length (m) of the path's point nearest ``xy`` within ``[s_from - back,
        s_from + ahead]``, and the signed distance (m) to it (+ when ``xy`` is on the
        path's left)."""
        lo, hi = s_from - back, s_from + ahead
        best = (math.inf, min(max(s_from, 0.0), self.length), 0.0)
        for k in range(len(self.lengths)):
            if self.s[k + 1] < lo or self.s[k] > hi or self.lengths[k] == 0.0:
                continue
            p, e = self.points[k], self.points[k + 1] - self.points[k]
            t = float(np.clip(np.dot(xy - p, e) / self.lengths[k] ** 2, 0.0, 1.0))
            s = min(max(self.s[k] + t * self.lengths[k], lo), hi)
            q = self.point_at(s)
            dist = math.hypot(xy[0] - q[0], xy[1] - q[1])
            if dist < best[0]:
                side = e[0] * (xy[1] - q[1]) - e[1] * (xy[0] - q[0])
                best = (dist, s, math.copysign(dist, side))
        return best[1], best[2]


# --- the wrapper ----------------------------------------------------------------------------
class PlannedPath(gym.ObservationWrapper):
    """The task's observation with the oracle's plan appended (module docstring).

    At reset it plans on ``env.unwrapped.scenario`` from the start to the goal; at every
    step it appends :data:`PLAN_OBSERVATION_NAMES`. Needs a simulated facl-nav env of a
    goal-directed task (``env.unwrapped`` a :class:`~facl_nav.envs.nav_env.NavEnv`).

    Attributes: ``path`` (the :class:`Polyline` followed), ``replans`` (plans made since the
    reset, after the first), ``limits`` (:class:`ActionLimits` of the task).
    """

    def __init__(
        self,
        env: gym.Env,
        lookahead_time: float = LOOKAHEAD_TIME_S,
        min_lookahead: float = MIN_LOOKAHEAD_M,
        max_lookahead: float = MAX_LOOKAHEAD_M,
        horizon_s: float = SAFETY_HORIZON_S,
        margin: float = SAFETY_MARGIN_M,
        replan: bool = True,
        safety: bool = True,
        **plan_options: Any,
    ) -> None:
        super().__init__(env)
        from facl_nav.envs.nav_env import NavEnv

        u = env.unwrapped
        if not isinstance(u, NavEnv):
            raise TypeError(
                f"PlannedPath needs a simulated facl-nav env (it plans on the true map), got "
                f"{type(u).__name__}"
            )
        if not (u.task.uses_goal and u.task.uses_sonar) or u.task.translations_mm_s:
            raise ValueError(
                "PlannedPath needs a task with a goal, sonar groups and the frontal law (the "
                f"fused task), got {u.task.name!r}"
            )
        space = env.observation_space
        if not isinstance(space, gym.spaces.Box) or len(space.shape) != 1:
            raise TypeError(f"PlannedPath needs a flat Box observation, got {space}")
        for name, value in (
            ("lookahead_time", lookahead_time),
            ("min_lookahead", min_lookahead),
            ("max_lookahead", max_lookahead),
            ("horizon_s", horizon_s),
            ("margin", margin),
        ):
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")
        if min_lookahead > max_lookahead:
            raise ValueError(f"min_lookahead {min_lookahead} exceeds max_lookahead {max_lookahead}")
        unknown = set(plan_options) - {"preferred_clearance", "clearance_weight", "pull_clearance"}
        if unknown:
            raise TypeError(f"unknown PlannedPath options {sorted(unknown)}")
        self.lookahead_time = float(lookahead_time)
        self.min_lookahead, self.max_lookahead = float(min_lookahead), float(max_lookahead)
        self.horizon_steps = max(1, round(horizon_s / CONTROL_PERIOD))
        self.horizon_s = self.horizon_steps * CONTROL_PERIOD
        self.margin = float(margin)
        self.replan = bool(replan)
        self.safety = bool(safety)
        self.plan_options = plan_options
        k = len(CANDIDATES)
        low = np.array([-np.pi, 0.0, -DISTANCE_BOUND_M, 0.0] + [0.0] * k, dtype=space.dtype)
        high = np.array(
            [np.pi, DISTANCE_BOUND_M, DISTANCE_BOUND_M, DISTANCE_BOUND_M] + [self.horizon_s] * k,
            dtype=space.dtype,
        )
        self.observation_space = gym.spaces.Box(
            np.concatenate([space.low, low]), np.concatenate([space.high, high]), dtype=space.dtype
        )
        self.task_size = int(space.shape[0])
        self.limits = ActionLimits.of(u.task)
        self.path: Polyline | None = None
        self.replans = 0
        self._s = 0.0
        self._since_plan = 0
        self._map: tuple[Any, Any] | None = None
        self._clearance: np.ndarray | None = None
        self._fractions = np.array(CANDIDATES, dtype=np.float64)

    def reset(self, **kwargs: Any) -> tuple[np.ndarray, dict[str, Any]]:
        obs, info = self.env.reset(**kwargs)
        self.limits = ActionLimits.of(self.env.unwrapped.task)
        self.replans = 0
        self._plan(first=True)
        return self.observation(obs), info

    def _plan(self, first: bool = False) -> None:
        """Plan from the robot's pose to the goal; on failure keep the path (or, at reset,
        take the straight line)."""
        u = self.env.unwrapped
        scenario = u.scenario
        if self._map is None or not (
            self._map[0] is scenario.obstacles and self._map[1] == scenario.bounds
        ):
            self._clearance = clearance_field(scenario)
            self._map = (scenario.obstacles, scenario.bounds)
        pose, goal = u.pose, u.goal
        points = plan_path(
            scenario, (pose[0], pose[1]), (goal[0], goal[1]), clearance=self._clearance,
            **self.plan_options,
        )  # fmt: skip
        self._since_plan = 0
        if points is None and not first:
            return
        self.path = Polyline(points if points is not None else np.array([pose[:2], goal]))
        self._s = 0.0
        self.replans += 0 if first else 1

    def observation(self, observation: Any) -> np.ndarray:
        u = self.env.unwrapped
        pose = u.pose
        xy = pose[:2]
        segs = u.scenario.segments
        groups = np.asarray(observation[:4], dtype=np.float64)
        v = self.limits.translation_m_s(min(groups[1], groups[2]), 0.0)
        look = min(self.max_lookahead, max(self.min_lookahead, self.lookahead_time * v))
        self._since_plan += 1
        self._s, cross = self.path.project(xy, self._s, PROJECTION_BACK_M, PROJECTION_AHEAD_M)
        carrot = self.path.point_at(self._s + look)
        if (
            self.replan
            and self._since_plan >= REPLAN_MIN_STEPS
            and (
                abs(cross) > REPLAN_CROSS_TRACK_M
                or segment_clearance(xy[0], xy[1], carrot[0], carrot[1], segs) < RADIUS
            )
        ):
            self._plan()
            self._s, cross = self.path.project(xy, 0.0, PROJECTION_BACK_M, PROJECTION_AHEAD_M)
            carrot = self.path.point_at(self._s + look)
        bearing = wrap_angle(math.atan2(carrot[1] - xy[1], carrot[0] - xy[0]) - pose[2])
        distance = math.hypot(carrot[0] - xy[0], carrot[1] - xy[1])
        near = segs[_near_segments(xy[0], xy[1], segs, SAFETY_REACH_M)] if self.safety else segs
        if self.safety and len(near):
            lim = self.limits
            steps = _safe_steps(
                float(xy[0]), float(xy[1]), float(pose[2]), self._fractions,
                math.radians(lim.top_rot_deg_s), self.horizon_steps, CONTROL_PERIOD,
                np.ascontiguousarray(near), _FRONT_MOUNTS, u.world.ray_offsets,
                np.array([lim.stop_m, lim.full_m, lim.top_mm_s / 1000.0, lim.turn_slowdown]),
                self.margin,
            )  # fmt: skip
        else:
            steps = np.full(len(CANDIDATES), float(self.horizon_steps))
        extra = [bearing, distance, cross, self.path.length - self._s]
        safe = steps * CONTROL_PERIOD
        obs = np.asarray(observation)
        return np.concatenate([obs, np.array(extra, dtype=obs.dtype), safe.astype(obs.dtype)])


def wrap_env(env: gym.Env, **params: Any) -> gym.Env:
    """``env`` as the oracle must see it: :class:`PlannedPath` (``params`` are its own)."""
    return PlannedPath(env, **params)


# --- the agent -------------------------------------------------------------------------------
class Oracle:
    """The path follower of :class:`PlannedPath`'s observation; see the module docstring.

    Args:
        env: the env wrapped by :func:`wrap_env` (its task must have a goal).
        heading_gain: turn-on-the-spot gain (rad/s per rad of carrot bearing).
        safety: use the safety layer's safe times (False: pure pursuit alone).
    """

    def __init__(
        self, env: gym.Env, heading_gain: float = HEADING_GAIN, safety: bool = True
    ) -> None:
        task = getattr(env.unwrapped, "task", None)
        if not isinstance(task, Task):
            raise TypeError(f"Oracle needs a facl-nav env, got {type(env.unwrapped).__name__}")
        if not task.uses_goal:
            raise ValueError(
                f"the oracle plans to a goal; the {task.name!r} task has none (use a goal "
                "seeking or fused env)"
            )
        if task.translations_mm_s:
            raise ValueError(
                f"the oracle drives tasks whose translation the frontal law sets (fused); "
                f"{task.name!r} lets the agent choose it"
            )
        planned = env
        while not isinstance(planned, PlannedPath):
            if not isinstance(planned, gym.Wrapper):
                raise TypeError("Oracle needs the env wrapped by facl_nav.agents.oracle.wrap_env")
            planned = planned.env
        if not (math.isfinite(heading_gain) and heading_gain > 0):
            raise ValueError(f"heading_gain must be a finite number > 0, got {heading_gain}")
        self.task = task
        self.heading_gain = float(heading_gain)
        self.safety = bool(safety)
        self.limits = ActionLimits.of(task)
        self.task_size = planned.task_size
        self.horizon_s = planned.horizon_s
        self._fractions = np.array(CANDIDATES)
        self._dim = self.task_size + len(PLAN_OBSERVATION_NAMES)

    def fraction(self, obs: np.ndarray) -> float:
        """The rotation, a fraction of the top rotation in [-1, 1], for one observation."""
        n, lim = self.task_size, self.limits
        top_w = math.radians(lim.top_rot_deg_s)
        v0 = lim.translation_m_s(min(obs[1], obs[2]), 0.0)
        bearing, distance = float(obs[n]), max(float(obs[n + 1]), 1e-3)
        # Pure pursuit: w = v(a) * curvature with w = a * top_w and v(a) = v0 (1 - s |a|).
        k = v0 * abs(2.0 * math.sin(bearing) / distance)
        a = math.copysign(min(1.0, k / (top_w + lim.turn_slowdown * k)), bearing) if k else 0.0
        if v0 < CREEP_M_S or abs(bearing) > math.pi / 2:
            spot = max(-1.0, min(1.0, self.heading_gain * bearing / top_w))
            if abs(spot) > abs(a):
                a = spot
        if not self.safety:
            return a
        safe_times = np.asarray(obs[n + 4 : n + 4 + len(CANDIDATES)], dtype=np.float64)
        return self._safe(a, safe_times)

    def _safe(self, a: float, safe_times: np.ndarray) -> float:
        """The safety layer's choice: ``a`` if both candidates around it are safe for the
        whole horizon, else the safe candidate nearest it, else (none safe) the one that
        touches last."""
        ok = safe_times >= self.horizon_s - 1e-6
        fr = self._fractions
        i = int(np.searchsorted(fr, a))
        if ok[max(i - 1, 0)] and ok[min(i, len(fr) - 1)]:
            return a
        choice = ok if ok.any() else safe_times >= safe_times.max() - 1e-9
        idx = np.flatnonzero(choice)
        return float(fr[idx[np.argmin(np.abs(fr[idx] - a))]])

    def predict(
        self,
        observation: Any,
        state: Any = None,
        episode_start: Any = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]:
        """The action for one observation or a batch ``(n, obs_dim)`` (SB3's shape); the
        oracle has no state (``state`` is returned as given), so rows are independent."""
        batch, single = observation_batch(observation, self._dim)
        top = self.limits.top_rot_deg_s
        actions = np.stack(
            [self.task.command_to_action(self.fraction(row) * top, 0.0) for row in batch]
        )
        return (actions[0] if single else actions), state

    def __repr__(self) -> str:
        return f"Oracle({self.task.name}, top {self.limits.top_rot_deg_s:g} deg/s)"
