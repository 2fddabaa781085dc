"""A sonar map and a planner around any fused controller: the learned rules or the rule.

Bug2's memory (:mod:`facl_nav.agents.supervisor`) remembers a line and a point; inside a
building that is too little, and a reactive controller turns back into the wall it just
left. A roboticist with 8 sonars and odometry would build an occupancy grid and plan on
it. :class:`MapSupervisor` does that and nothing else: it never sends a command; the
controller it wraps (FACL's rules, the project's rule) still makes every one, steering at
the goal it is shown. Per episode it keeps a :class:`SonarMap` and a path:

* map (:class:`SonarMap`, after Moravec and Elfes 1985): log-odds per 0.1 m cell, in the
  odometry frame. Each sonar's 30 degree cone is swept by :data:`MAP_RAYS` rays; the cells
  a ray crosses before the echo (up to :data:`FREE_RANGE_M`) are evidence of free space
  (:data:`L_FREE`), the cells at the echo (under :data:`OCCUPIED_RANGE_M`) evidence of an
  obstacle (:data:`L_OCCUPIED`), except where another sonar saw through them in the same
  cycle: a sonar reports its nearest echo anywhere in its cone, so its arc is only a
  guess where the obstacle is, and a cone that reaches past a cell proves that cell free.
* costmap: a cell of log-odds at least :data:`L_CONFIDENT` is an obstacle; cells nearer
  than the robot's radius to one are closed (:data:`CLOSED_CLEARANCE_M`); a cell nearer than
  :data:`PREFERRED_CLEARANCE_M` costs ``CLEARANCE_WEIGHT * ((PREFERRED - c) / (PREFERRED -
  RADIUS))^2`` more per metre (room to turn, as the oracle's costmap); a cell within the
  radius of weaker evidence (log-odds above 0) costs :data:`WEAK_WEIGHT` more: a door seen
  from afar, whose jambs fill the whole cone, looks shut until the robot is near, so the
  planner may still try it. Unknown cells are free (optimism in the face of the unknown).
* path: A* (8-connected, octile heuristic) from the robot's cell to the goal's on the
  costmap, again every :data:`REPLAN_STEPS` steps, in the box spanning robot and goal
  grown by :data:`PLAN_MARGIN_M`. Without a path (the goal's cell closed, say) the
  controller reads the real goal.
* what the controller reads: the real observation with the goal's bearing replaced by the
  bearing of the carrot, the path's point :data:`LOOKAHEAD_M` beyond the robot's nearest
  path point (pure pursuit, Coulter 1992), and the goal's distance by the carrot's: the
  controller steers at a near goal as it learned to in the last metre. Within the
  lookahead of the goal the carrot is the goal.

Measured on the tuning floors (IndoorNavigation-v1, seeds 200000-200019, FACL seed 0 at
300k steps with its preset; the rule): the map and planner take both from about 30 % to
60 %; showing the carrot's distance instead of the path's length still to go takes FACL to
80 % of those 20 and 57.5 % of the next 40 (against 50 %; the rule, which reads the
distance only to compare it with the obstacles', stays at 60 %). Left out after measuring:
keeping the current path unless a new plan is 20 % and 1 m cheaper (against the paths
flipping between two doors) cut FACL to 45 % of the 20; planning through closed cells at
a price when no path is left (a door sealed by the evidence gathered from afar) gave 52.5
% of the 40 (against 57.5 %); showing the controller the carrot straight ahead while it
lies inside the turning circle (distance under ``2 (v / w) |sin bearing|``, against the
orbits) cut both to 25 %, the robot driving into corners it then could not leave; a
lookahead of 1.5 or 2 m, or a preferred clearance of 1.2 m, changed nothing beyond the
noise of 40 floors (48-50 %; with the carrot's distance shown, 0.7 and 1.5 m gave 67.5 %
of floors 200000-200039 each, as did obstacle evidence out to 4.5 m with free space out to
5 m, and a price of 0.3 per cell on never-seen cells, 1.0 giving 65 %); obstacle evidence
from the central 3 of the 7 rays only (a narrower arc, so that a door seals less from afar)
gave 72.5 and 77.5 % of floors 200000-200039 and 200040-200079 against 67.5 and 77.5 %,
with 5 % collisions against 2.5 % on the first 40: within the noise, not kept). The failures left
are doors: the controller's own avoidance turns it away from a door's jambs, under v1's
20 deg/s and a 1 m turning circle, and IndoorNavigation-v2's faster action did not help
(rule 50 %, FACL 40 % of the 20).

The pose and the 8 sonar ranges come from :class:`facl_nav.envs.wrappers.PoseObservation`
with ``sonar=True`` (:func:`wrap_env`); the controller sees the task's observation only.
The same supervisor wraps the rule (``MapSupervisor(ReactiveRule(env), wrap_env(env))``,
:class:`MappedRule`, ``facl-nav eval --agent rule+map``) and the learned rules, so that
RESULTS.md compares the two given the same map (docs/design.md section 4c).
"""

from __future__ import annotations

import heapq
import math
from typing import Any

import gymnasium as gym
import numpy as np
from numba import njit
from scipy import ndimage

from facl_nav.agents.observations import (
    PlainLoopMemory,
    goal_in_odometry,
    observation_batch,
    pose_and_goal_continue,
)
from facl_nav.envs.pioneer import (
    NUM_SONARS,
    RADIUS,
    SONAR_BEAM_WIDTH,
    SONAR_MAX_RANGE,
    SONAR_MOUNTS,
)
from facl_nav.envs.tasks import GOAL_OBSERVATION_NAMES, Task
from facl_nav.envs.wrappers import POSE_OBSERVATION_NAMES, PoseObservation

#: Cell size of the map (m).
MAP_RESOLUTION_M = 0.1
#: The map spans this much (m) each way from the episode's first position: every floor of
#: facl-nav lies in a 20 m square, so every point of it is within 20 m in x and in y.
MAP_HALF_SPAN_M = 22.0
#: Rays swept across each sonar's cone.
MAP_RAYS = 7
#: Spacing (m) of the points sampled along a ray.
RAY_STEP_M = 0.05
#: A ray is evidence of free space up to its echo or this (m), whichever is nearer.
FREE_RANGE_M = 4.0
#: A ray is evidence of free space only this far (m) short of its echo, 1.5 cells: a point
#: nearer the echo may share its cell with the surface that echoed (a ray at 15 degrees to
#: the nearest one runs close along the wall), and carving that cell would erase the wall.
FREE_MARGIN_M = 1.5 * MAP_RESOLUTION_M
#: An echo nearer than this (m) is evidence of an obstacle (farther, the arc is too wide).
OCCUPIED_RANGE_M = 3.0
#: Log-odds added per cycle to a cell seen free, to a cell at an echo, and the clamp.
L_FREE = -0.4
L_OCCUPIED = 0.7
L_MIN, L_MAX = -2.0, 4.0
#: A cell of at least this log-odds is an obstacle for the planner.
L_CONFIDENT = 2.0
#: Clearance (m) the planner prefers and the weight of having less (as the oracle's).
PREFERRED_CLEARANCE_M = 0.8
CLEARANCE_WEIGHT = 4.0
#: Cells nearer than this (m) to an obstacle cell are closed: the robot's radius less half a
#: cell, since an obstacle cell's centre lies up to half a cell behind the surface it echoed.
CLOSED_CLEARANCE_M = RADIUS - MAP_RESOLUTION_M / 2
#: Extra cost per metre of a cell within the robot's radius of weaker evidence.
WEAK_WEIGHT = 10.0
#: Steps between two plans.
REPLAN_STEPS = 5
#: The planning box: robot and goal grown by this (m).
PLAN_MARGIN_M = 4.0
#: The carrot's distance (m) along the path beyond the robot's nearest path point.
LOOKAHEAD_M = 1.0

_SQRT2 = math.sqrt(2.0)


def wrap_env(env: gym.Env) -> gym.Env:
    """The env as :class:`MapSupervisor` must read it: pose and sonar ranges appended."""
    return PoseObservation(env, sonar=True)


class SonarMap:
    """Log-odds occupancy of the odometry frame, built from the 8 sonars (module docstring).

    Args:
        center: the map's centre (m), the episode's first position.
    """

    def __init__(self, center: tuple[float, float]) -> None:
        n = int(round(2 * MAP_HALF_SPAN_M / MAP_RESOLUTION_M))
        self.origin = (center[0] - MAP_HALF_SPAN_M, center[1] - MAP_HALF_SPAN_M)
        self.log_odds = np.zeros((n, n), dtype=np.float32)
        offsets = np.linspace(-SONAR_BEAM_WIDTH / 2, SONAR_BEAM_WIDTH / 2, MAP_RAYS)
        self._ray_angles = (SONAR_MOUNTS[:, 2:3] + offsets[None, :]).ravel()  # (8 * rays,)
        self._ray_mounts = np.repeat(SONAR_MOUNTS[:, :2], MAP_RAYS, axis=0)
        self._steps = np.arange(RAY_STEP_M, FREE_RANGE_M, RAY_STEP_M)

    @property
    def shape(self) -> tuple[int, int]:
        return self.log_odds.shape

    def cell(self, x: float, y: float) -> tuple[int, int]:
        """(row, col) of the point (m), clipped into the map."""
        n = self.log_odds.shape[0]
        r = int((y - self.origin[1]) / MAP_RESOLUTION_M)
        c = int((x - self.origin[0]) / MAP_RESOLUTION_M)
        return min(max(r, 0), n - 1), min(max(c, 0), n - 1)

    def _flat(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        n = self.log_odds.shape[0]
        r = np.clip(((y - self.origin[1]) / MAP_RESOLUTION_M).astype(np.int64), 0, n - 1)
        c = np.clip(((x - self.origin[0]) / MAP_RESOLUTION_M).astype(np.int64), 0, n - 1)
        return r * n + c

    def update(self, pose: np.ndarray, ranges: np.ndarray) -> None:
        """One sonar cycle: ``pose`` (x m, y m, theta rad), ``ranges`` the 8 echoes (m)."""
        x, y, th = float(pose[0]), float(pose[1]), float(pose[2])
        cos, sin = math.cos(th), math.sin(th)
        mx, my = self._ray_mounts[:, 0], self._ray_mounts[:, 1]
        sx, sy = x + cos * mx - sin * my, y + sin * mx + cos * my  # sensor positions
        angles = th + self._ray_angles
        ux, uy = np.cos(angles), np.sin(angles)
        echo = np.repeat(np.asarray(ranges, dtype=np.float64), MAP_RAYS)
        # free: the points before the echo (less FREE_MARGIN_M), out to FREE_RANGE_M
        reach = np.minimum(echo - FREE_MARGIN_M, FREE_RANGE_M)
        inside = self._steps[None, :] < reach[:, None]
        px = sx[:, None] + ux[:, None] * self._steps[None, :]
        py = sy[:, None] + uy[:, None] * self._steps[None, :]
        free = np.unique(self._flat(px[inside], py[inside]))
        hit = (echo < OCCUPIED_RANGE_M) & (echo < SONAR_MAX_RANGE)
        occupied = np.unique(
            self._flat(sx[hit] + ux[hit] * echo[hit], sy[hit] + uy[hit] * echo[hit])
        )
        occupied = np.setdiff1d(occupied, free, assume_unique=True)
        flat = self.log_odds.reshape(-1)
        flat[free] = np.maximum(flat[free] + L_FREE, L_MIN)
        flat[occupied] = np.minimum(flat[occupied] + L_OCCUPIED, L_MAX)

    def costmap(self, box: tuple[int, int, int, int]) -> np.ndarray:
        """Extra cost per metre of each cell of the box ``(r0, r1, c0, c1)`` (inf: closed)."""
        r0, r1, c0, c1 = box
        window = self.log_odds[r0:r1, c0:c1]
        confident = window >= L_CONFIDENT
        cost = np.zeros(window.shape, dtype=np.float64)
        if confident.any():
            clearance = ndimage.distance_transform_edt(~confident) * MAP_RESOLUTION_M
            near = clearance < PREFERRED_CLEARANCE_M
            depth = (PREFERRED_CLEARANCE_M - clearance[near]) / (PREFERRED_CLEARANCE_M - RADIUS)
            cost[near] = CLEARANCE_WEIGHT * depth**2
            cost[clearance < CLOSED_CLEARANCE_M] = np.inf
        weak = (window > 0.0) & ~confident
        if weak.any():
            near_weak = ndimage.distance_transform_edt(~weak) * MAP_RESOLUTION_M < RADIUS
            cost[near_weak] += WEAK_WEIGHT
        return cost


@njit(cache=True)
def _astar(cost: np.ndarray, start: int, goal: int) -> np.ndarray:  # pragma: no cover - numba
    """Cheapest 8-connected path (flat indices, start to goal) on ``cost`` (a step costs
    its length times 1 + the entered cell's cost; inf closes a cell); empty if none."""
    rows, cols = cost.shape
    flat = cost.ravel()
    dist = np.full(rows * cols, np.inf)
    parent = np.full(rows * cols, -1, dtype=np.int64)
    done = np.zeros(rows * cols, dtype=np.bool_)
    gr, gc = goal // cols, goal % cols
    dist[start] = 0.0
    heap = [(0.0, start)]
    while heap:
        _, node = heapq.heappop(heap)
        if done[node]:
            continue
        done[node] = True
        if node == goal:
            break
        r, c = node // cols, node % cols
        for dr in (-1, 0, 1):
            for dc in (-1, 0, 1):
                if dr == 0 and dc == 0:
                    continue
                nr, nc = r + dr, c + dc
                if nr < 0 or nr >= rows or nc < 0 or nc >= cols:
                    continue
                nxt = nr * cols + nc
                if done[nxt] or not np.isfinite(flat[nxt]):
                    continue
                if (
                    dr != 0
                    and dc != 0
                    and not (np.isfinite(flat[r * cols + nc]) and np.isfinite(flat[nr * cols + c]))
                ):
                    continue  # no corner cutting
                step = _SQRT2 if dr != 0 and dc != 0 else 1.0
                d = dist[node] + step * (1.0 + flat[nxt])
                if d < dist[nxt]:
                    dist[nxt] = d
                    parent[nxt] = node
                    ar, ac = abs(nr - gr), abs(nc - gc)
                    h = (max(ar, ac) - min(ar, ac)) + _SQRT2 * min(ar, ac)
                    heapq.heappush(heap, (d + h, nxt))
    if not done[goal]:
        return np.empty(0, dtype=np.int64)
    n = 0
    node = goal
    while node != -1:
        n += 1
        node = parent[node]
    path = np.empty(n, dtype=np.int64)
    node = goal
    for k in range(n - 1, -1, -1):
        path[k] = node
        node = parent[node]
    return path


class _Memory:
    """One episode's map and path."""

    def __init__(self, center: tuple[float, float]) -> None:
        self.map = SonarMap(center)
        self.path: np.ndarray | None = None  # (n, 2) points (m), robot to goal
        self.since_plan = REPLAN_STEPS
        self.index = 0  # the robot's nearest path point

    def plan(self, xy: tuple[float, float], goal: tuple[float, float]) -> None:
        grid = self.map
        n = grid.shape[0]
        margin = int(PLAN_MARGIN_M / MAP_RESOLUTION_M)
        (ra, ca), (rb, cb) = grid.cell(*xy), grid.cell(*goal)
        box = (
            max(min(ra, rb) - margin, 0),
            min(max(ra, rb) + margin + 1, n),
            max(min(ca, cb) - margin, 0),
            min(max(ca, cb) + margin + 1, n),
        )
        cost = grid.costmap(box)
        cols = box[3] - box[2]
        start = (ra - box[0]) * cols + (ca - box[2])
        end = (rb - box[0]) * cols + (cb - box[2])
        cost.ravel()[start] = min(cost.ravel()[start], WEAK_WEIGHT)  # never shut in
        cells = _astar(cost, start, end) if np.isfinite(cost.ravel()[end]) else np.empty(0)
        self.since_plan = 0
        if len(cells) == 0:
            self.path = None
            return
        r = cells // cols + box[0]
        c = cells % cols + box[2]
        self.index = 0
        points = np.stack(
            [
                grid.origin[0] + (c + 0.5) * MAP_RESOLUTION_M,
                grid.origin[1] + (r + 0.5) * MAP_RESOLUTION_M,
            ],
            axis=1,
        )
        points[0], points[-1] = xy, goal
        self.path = points

    def carrot(self, xy: tuple[float, float]) -> tuple[float, float]:
        """The carrot (m): the path's point :data:`LOOKAHEAD_M` beyond the robot's nearest."""
        path = self.path
        assert path is not None
        ahead = path[self.index : self.index + 40]
        self.index += int(np.argmin(np.hypot(ahead[:, 0] - xy[0], ahead[:, 1] - xy[1])))
        rest = path[self.index :]
        seg = np.hypot(np.diff(rest[:, 0]), np.diff(rest[:, 1]))
        along = np.concatenate([[0.0], np.cumsum(seg)])
        k = min(int(np.searchsorted(along, LOOKAHEAD_M)), len(rest) - 1)
        return float(rest[k, 0]), float(rest[k, 1])


class MapSupervisor:
    """A sonar map and a planner (module docstring) around ``controller``, an SB3-shaped
    policy of the fused task's observation.

    Args:
        controller: anything with ``predict(obs, state, episode_start, deterministic)``.
        env: the env the supervisor reads, :func:`wrap_env` of a fused facl-nav env (the
            task's observation, then the pose and the 8 sonar ranges).
    """

    def __init__(self, controller: Any, env: gym.Env) -> None:
        task = getattr(env.unwrapped, "task", None)
        if not isinstance(task, Task) or not (task.uses_goal and task.uses_sonar):
            raise ValueError("MapSupervisor needs a fused facl-nav env (sonar groups and a goal)")
        if not (isinstance(env, PoseObservation) and env.sonar):
            raise TypeError(
                "MapSupervisor reads the pose and the sonar ranges: pass "
                "facl_nav.agents.mapper.wrap_env(env)"
            )
        if not hasattr(controller, "predict"):
            raise TypeError(f"controller must have an SB3 predict, got {type(controller).__name__}")
        self.controller = controller
        self.dim = env.task_size
        names = task.observation_names
        self.angle, self.distance = (names.index(n) for n in GOAL_OBSERVATION_NAMES)
        self.width = self.dim + len(POSE_OBSERVATION_NAMES) + NUM_SONARS
        self._plain = PlainLoopMemory(pose_and_goal_continue(self.dim, self.angle, self.distance))

    def _memories(self, state: Any, episode_start: Any, n: int) -> tuple[list, Any]:
        if state is None:
            return [None] * n, None
        if not (isinstance(state, tuple) and len(state) == 2 and len(state[0]) == n):
            raise ValueError(
                "the supervisor's state must be the (memories, controller state) pair "
                "predict returned for the same number of observations"
            )
        memories = list(state[0])
        if episode_start is not None:
            starts = np.broadcast_to(np.asarray(episode_start, dtype=bool).reshape(-1), (n,))
            memories = [None if s else m for m, s in zip(memories, starts)]
        return memories, state[1]

    def reset_state(self) -> None:
        """Forget the map the plain loop's :meth:`predict` keeps (see there)."""
        self._plain.reset()

    def _supervise(self, row: np.ndarray, memory: _Memory | None) -> tuple[np.ndarray, _Memory]:
        pose = row[self.dim : self.dim + 3].astype(np.float64)
        ranges = row[self.dim + 3 :].astype(np.float64)
        xy = (float(pose[0]), float(pose[1]))
        goal = goal_in_odometry(row, self.dim, self.angle, self.distance)
        if memory is None:
            memory = _Memory(xy)
        memory.map.update(pose, ranges)
        memory.since_plan += 1
        if memory.path is None or memory.since_plan >= REPLAN_STEPS:
            memory.plan(xy, goal)
        seen = np.array(row[: self.dim], copy=True)
        if memory.path is not None:
            cx, cy = memory.carrot(xy)
            bearing = math.remainder(math.atan2(cy - xy[1], cx - xy[0]) - pose[2], math.tau)
            seen[self.angle] = bearing
            seen[self.distance] = math.hypot(cx - xy[0], cy - xy[1])
        return seen, memory

    def predict(
        self,
        observation: Any,
        state: Any = None,
        episode_start: Any = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]:
        """SB3's ``predict``: the controller's actions for the observations the supervisor
        lets it read. ``state`` is the pair (one map per row, the controller's own state);
        pass it back with the next observations of the same episodes. The plain loop (one
        unbatched observation, no state) is safe too: the supervisor then keeps the map
        itself, afresh at ``episode_start=True``, after :meth:`reset_state`, or when the
        robot or the goal jumps
        (:func:`~facl_nav.agents.observations.pose_and_goal_continue`), as at a reset."""
        batch, single = observation_batch(observation, self.width)
        plain = single and state is None
        if plain:
            state, episode_start = self._plain.recall(batch[0], episode_start)
        memories, inner = self._memories(state, episode_start, len(batch))
        pairs = [self._supervise(row, m) for row, m in zip(batch, memories)]
        seen = np.stack([p[0] for p in pairs])
        actions, inner = self.controller.predict(
            seen, state=inner, episode_start=episode_start, deterministic=deterministic
        )
        actions = np.asarray(actions)
        state = ([p[1] for p in pairs], inner)
        if plain:
            self._plain.keep(batch[0], state)
        return (actions[0] if single else actions), state

    def __repr__(self) -> str:
        return f"MapSupervisor({self.controller!r})"


class MappedRule(MapSupervisor):
    """The project's reactive rule given the map and the planner: ``rule+map`` of
    ``facl-nav eval --agent``. ``env`` is :func:`wrap_env` of a fused env."""

    def __init__(self, env: gym.Env) -> None:
        from facl_nav.agents.rule import ReactiveRule

        super().__init__(ReactiveRule(env), env)
