"""Procedural indoor floors: rooms, corridors and doors, with furniture.

After the indoor environment generator of McGuire, de Croon and Tuyls ("A comparative study
of bug algorithms for robot navigation", Robotics and Autonomous Systems 121, 2019), read
for its method (docs/design.md section 4c), written here anew:

1. The floor is a grid of :data:`CELL_M` (2 m) cells, ``nx`` by ``ny``, each side drawn in
   ``[min_size, max_size]`` m (whole cells).
2. Corridors: a random-walk "corridor agent" starts on a random cell heading a random way,
   goes straight with probability :data:`GO_STRAIGHT` (0.8) and otherwise turns left or
   right (it also turns at the floor's edge); now and then (:data:`NEW_AGENT`) a new agent
   starts from a corridor cell already made, so the corridors branch and stay one
   connected network. Agents walk until ``corridor_fraction`` (0.35) of the cells are
   corridor.
3. Rooms: the cells left are cut into rectangular rooms, each grown greedily from a cell
   taken in random order to a side of 2 to :data:`MAX_ROOM_CELLS` cells where there is
   room (down to one cell where there is not).
4. Walls (:data:`WALL_THICKNESS_M` thick) stand on every cell edge between two different
   spaces (a room and the corridor, or two rooms); the floor's bounds are its outer walls.
5. Doors: a spanning tree over the spaces, grown from the corridor (a room that touches a
   joined space gets one door into it, into the corridor when it touches it), then an
   extra door on each other shared wall with probability ``extra_door_prob``. A door is a
   gap of a width drawn in ``[min_door_width, max_door_width]`` m at a random place along
   one 2 m cell edge, clear of the walls that meet it. So every space is joined to every
   other by construction.
6. Furniture (desks, tables, cabinets: axis-aligned boxes :data:`FURNITURE_SIZE_M`) in the
   rooms, a Poisson number of pieces of mean ``furniture`` per room cell, each either
   against a wall or free-standing with room for the robot around it, and never within
   :data:`DOOR_KEEPOUT_M` of a door: furniture never blocks a door.
7. Start and goal: drawn in free space (:data:`~facl_nav.envs.scenarios.START_CLEARANCE`
   from every wall) at least ``min_start_goal`` m apart, in different spaces (rooms or the
   corridor) unless ``different_rooms`` is False; the floor is kept only when a path
   search on the map inflated by the robot radius joins them (checked, as for every map of
   facl-nav), else they are drawn again.

Units: metres. The floor's frame has its origin at the bottom-left corner, x right, y up.
:func:`random_floor` returns a :class:`~facl_nav.envs.scenarios.Scenario` named
``"indoor"``, its path-search grid already computed; its options are checked by
:func:`check_floor_options` (a clear :class:`~facl_nav.envs.checks.OptionError` naming the
option and what is allowed).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from facl_nav.envs.checks import OptionError, finite_number, whole_number
from facl_nav.envs.pioneer import RADIUS
from facl_nav.envs.scenarios import MAX_MAP_SIDE, START_CLEARANCE, Scenario

#: Side of a grid cell of the floor plan (m), McGuire et al.'s.
CELL_M = 2.0
#: Thickness of an interior wall (m).
WALL_THICKNESS_M = 0.1
#: Probability that a corridor agent goes straight on at a step (McGuire et al.'s 0.8).
GO_STRAIGHT = 0.8
#: Probability, at each step, that a new corridor agent starts from a corridor cell.
NEW_AGENT = 0.1
#: A room is grown to a side drawn in [MIN_ROOM_TRY, MAX_ROOM_CELLS] cells (4 to 6 m),
#: smaller only where the corridors or other rooms leave less: with 1-cell rooms as
#: likely as others, most floors were closets of 2 x 2 m with a door in every wall.
MIN_ROOM_TRY = 2
MAX_ROOM_CELLS = 3
#: Smallest clear space (m) kept between a door's gap and the wall that meets its edge.
DOOR_END_MARGIN_M = 0.1
#: Widest door (m) a 2 m cell edge takes with :data:`DOOR_END_MARGIN_M` and the walls
#: meeting it at both ends.
MAX_DOOR_WIDTH_M = CELL_M - WALL_THICKNESS_M - 2 * DOOR_END_MARGIN_M
#: Narrowest door (m) allowed: the robot's diameter with 5 cm each side.
MIN_DOOR_WIDTH_M = 2 * RADIUS + 0.1
#: Furniture sides (m): each piece is a box of a long side in [1, 2] and a short one in
#: [3, 4] of these, a desk or a table at most, a cabinet at least.
FURNITURE_SIZE_M = (0.6, 1.6, 0.4, 0.8)
#: No furniture within this distance (m) of a door's centre: the robot's diameter and the
#: room to turn into or out of the door.
DOOR_KEEPOUT_M = 1.1
#: A free-standing piece keeps this much room (m) to walls and other furniture, so the
#: robot (0.5 m wide) passes round it.
FURNITURE_GAP_M = 2 * RADIUS + 0.15
#: Places tried for one piece of furniture before it is left out.
FURNITURE_TRIES = 8
#: Start-goal pairs drawn on one floor before a new floor is drawn.
START_GOAL_TRIES = 50
#: Smallest side of a floor (m): three cells, so that there is a corridor and rooms.
MIN_FLOOR_SIDE = 3 * CELL_M

#: The options of :func:`random_floor` and their defaults (``map_options`` of an env
#: whose scenario is ``"indoor"``).
FLOOR_DEFAULTS: dict[str, Any] = {
    "min_size": 10.0,
    "max_size": 20.0,
    "min_door_width": 0.8,
    "max_door_width": 1.3,
    "furniture": 0.3,
    "corridor_fraction": 0.35,
    "extra_door_prob": 0.2,
    "min_start_goal": 4.0,
    "different_rooms": True,
    "max_tries": 20,
}
FLOOR_OPTIONS: tuple[str, ...] = tuple(FLOOR_DEFAULTS)

_STEPS = ((1, 0), (0, 1), (-1, 0), (0, -1))  # (dx, dy) in cells: E, N, W, S


def check_floor_options(options: Mapping[str, Any] | None, where: str = "{}") -> dict[str, Any]:
    """The options of :func:`random_floor`, defaults filled in and each checked.

    A non-mapping, an unknown key or a bad value is an
    :class:`~facl_nav.envs.checks.OptionError` that names it and says what is allowed
    (``where`` formats the name, e.g. ``"map_options[{!r}]"``).
    """
    if options is None:
        options = {}
    if not isinstance(options, Mapping):
        raise OptionError(
            f"map_options of indoor floors must be a dict of {', '.join(FLOOR_OPTIONS)} "
            f"(or None), got {type(options).__name__} {options!r}"
        )
    unknown = sorted(map(str, set(options) - set(FLOOR_OPTIONS)))
    if unknown:
        raise OptionError(
            f"unknown map_options {unknown} for indoor floors; allowed: {', '.join(FLOOR_OPTIONS)}"
        )
    o = {**FLOOR_DEFAULTS, **options}
    name = where.format
    out: dict[str, Any] = {}
    side = f"m, a floor side, {MIN_FLOOR_SIDE:g} to {MAX_MAP_SIDE:g}"
    out["min_size"] = finite_number(
        o["min_size"], name("min_size"), low=MIN_FLOOR_SIDE, high=MAX_MAP_SIDE, unit=side
    )
    out["max_size"] = finite_number(
        o["max_size"], name("max_size"), low=out["min_size"], high=MAX_MAP_SIDE,
        unit=f"{side}, at least min_size",
    )  # fmt: skip
    if math.floor(out["max_size"] / CELL_M) < math.ceil(out["min_size"] / CELL_M):
        raise OptionError(
            f"{name('min_size')} {out['min_size']:g} and {name('max_size')} "
            f"{out['max_size']:g} hold no whole number of {CELL_M:g} m cells; allowed: a "
            f"range that holds a multiple of {CELL_M:g} m"
        )
    door = f"m, {MIN_DOOR_WIDTH_M:g} to {MAX_DOOR_WIDTH_M:g}"
    out["min_door_width"] = finite_number(
        o["min_door_width"], name("min_door_width"), low=MIN_DOOR_WIDTH_M,
        high=MAX_DOOR_WIDTH_M, unit=door,
    )  # fmt: skip
    out["max_door_width"] = finite_number(
        o["max_door_width"], name("max_door_width"), low=out["min_door_width"],
        high=MAX_DOOR_WIDTH_M, unit=f"{door}, at least min_door_width",
    )  # fmt: skip
    out["furniture"] = finite_number(
        o["furniture"], name("furniture"), low=0, high=2,
        unit="mean pieces per 2 m room cell, 0 to 2",
    )  # fmt: skip
    out["corridor_fraction"] = finite_number(
        o["corridor_fraction"], name("corridor_fraction"), low=0.05, high=0.8,
        unit="a fraction of the cells, 0.05 to 0.8",
    )  # fmt: skip
    out["extra_door_prob"] = finite_number(
        o["extra_door_prob"], name("extra_door_prob"), low=0, high=1, unit="a probability"
    )
    out["min_start_goal"] = finite_number(
        o["min_start_goal"], name("min_start_goal"), low=0, high=out["min_size"],
        unit="m, at most min_size",
    )  # fmt: skip
    different = o["different_rooms"]
    if not isinstance(different, (bool, np.bool_)):
        raise OptionError(f"{name('different_rooms')} must be True or False, got {different!r}")
    out["different_rooms"] = bool(different)
    out["max_tries"] = whole_number(o["max_tries"], name("max_tries"), low=1)
    return out


class _Uniforms:
    """Uniform doubles in [0, 1) from ``rng``, drawn in blocks (one numpy call a block,
    not one a number: a floor takes a few thousand)."""

    BLOCK = 1024

    def __init__(self, rng: np.random.Generator) -> None:
        self.rng = rng
        self.values: list[float] = []

    def __call__(self) -> float:
        if not self.values:
            self.values = self.rng.random(self.BLOCK).tolist()
        return self.values.pop()

    def below(self, n: int) -> int:
        """An integer in [0, n)."""
        return min(int(self() * n), n - 1)

    def between(self, low: float, high: float) -> float:
        """A number in [low, high)."""
        return low + (high - low) * self()


class FloorPlan:
    """One floor's plan on the cell grid: which space each cell belongs to, and the doors.

    ``space[iy][ix]`` is 0 for a corridor cell and 1, 2, ... for the room holding it;
    ``doors`` maps a cell edge to its door ``(offset m, width m)`` along the edge from its
    lower-left end. An edge is ``(0, ix, iy)``, the vertical edge at x = ix * CELL_M
    spanning row iy, or ``(1, ix, iy)``, the horizontal edge at y = iy * CELL_M spanning
    column ix.
    """

    def __init__(self, nx: int, ny: int) -> None:
        self.nx, self.ny = nx, ny
        self.space = [[-1] * nx for _ in range(ny)]
        self.rooms = 0
        self.doors: dict[tuple[int, int, int], tuple[float, float]] = {}
        self._shared: dict[tuple[int, int], list[tuple[int, int, int]]] | None = None

    def shared_edges(self) -> dict[tuple[int, int], list[tuple[int, int, int]]]:
        """Every pair of different neighbouring spaces (lower number first) -> the cell
        edges between them (computed once the spaces are drawn)."""
        if self._shared is None:
            pairs: dict[tuple[int, int], list[tuple[int, int, int]]] = {}
            space, nx, ny = self.space, self.nx, self.ny
            for iy in range(ny):
                row = space[iy]
                for ix in range(nx):
                    a = row[ix]
                    if ix + 1 < nx and row[ix + 1] != a:
                        b = row[ix + 1]
                        pairs.setdefault((min(a, b), max(a, b)), []).append((0, ix + 1, iy))
                    if iy + 1 < ny and space[iy + 1][ix] != a:
                        b = space[iy + 1][ix]
                        pairs.setdefault((min(a, b), max(a, b)), []).append((1, ix, iy + 1))
            self._shared = pairs
        return self._shared

    def space_of(self, x: float, y: float) -> int:
        """The space (0 corridor, 1.. a room) holding the point (m)."""
        ix = min(max(int(x / CELL_M), 0), self.nx - 1)
        iy = min(max(int(y / CELL_M), 0), self.ny - 1)
        return self.space[iy][ix]


def _corridors(plan: FloorPlan, u: _Uniforms, fraction: float) -> None:
    """Mark corridor cells (0) by random-walk corridor agents (the module's step 2)."""
    nx, ny, space = plan.nx, plan.ny, plan.space
    target = max(1, round(fraction * nx * ny))
    x, y, heading = u.below(nx), u.below(ny), u.below(4)
    space[y][x] = 0
    cells = [(x, y)]
    for _ in range(200 * nx * ny):
        if len(cells) >= target:
            break
        if u() < NEW_AGENT:
            x, y = cells[u.below(len(cells))]
            heading = u.below(4)
        if u() >= GO_STRAIGHT:
            heading = (heading + (1 if u() < 0.5 else 3)) % 4
        dx, dy = _STEPS[heading]
        if not (0 <= x + dx < nx and 0 <= y + dy < ny):
            turns = [h for h in (1, 3) if 0 <= x + _STEPS[(heading + h) % 4][0] < nx
                     and 0 <= y + _STEPS[(heading + h) % 4][1] < ny]  # fmt: skip
            heading = (heading + (turns[u.below(len(turns))] if turns else 2)) % 4
            dx, dy = _STEPS[heading]
        x, y = x + dx, y + dy
        if space[y][x] != 0:
            space[y][x] = 0
            cells.append((x, y))


def _rooms(plan: FloorPlan, u: _Uniforms) -> None:
    """Cut the cells left into rectangular rooms (step 3)."""
    nx, ny, space = plan.nx, plan.ny, plan.space
    left = [(ix, iy) for iy in range(ny) for ix in range(nx) if space[iy][ix] < 0]
    for k in range(len(left) - 1, 0, -1):  # a Fisher-Yates shuffle
        j = u.below(k + 1)
        left[k], left[j] = left[j], left[k]
    for ix, iy in left:
        if space[iy][ix] >= 0:
            continue
        w_max, h_max = (
            MIN_ROOM_TRY + u.below(MAX_ROOM_CELLS - MIN_ROOM_TRY + 1),
            MIN_ROOM_TRY + u.below(MAX_ROOM_CELLS - MIN_ROOM_TRY + 1),
        )
        w = 1
        while w < w_max and ix + w < nx and space[iy][ix + w] < 0:
            w += 1
        h = 1
        while h < h_max and iy + h < ny and all(c < 0 for c in space[iy + h][ix : ix + w]):
            h += 1
        plan.rooms += 1
        for row in space[iy : iy + h]:
            row[ix : ix + w] = [plan.rooms] * w


def _doors(plan: FloorPlan, u: _Uniforms, widths: tuple[float, float],
           extra_prob: float) -> None:  # fmt: skip
    """Open doors (step 5): a spanning tree from the corridor, then extra ones."""
    pairs = plan.shared_edges()
    spaces = {c for row in plan.space for c in row}
    joined = {0} if 0 in spaces else {plan.space[0][0]}
    opened: set[tuple[int, int]] = set()
    low = WALL_THICKNESS_M / 2 + DOOR_END_MARGIN_M

    def open_door(pair: tuple[int, int]) -> None:
        edges = pairs[pair]
        edge = edges[u.below(len(edges))]
        width = u.between(*widths)
        plan.doors[edge] = (u.between(low, CELL_M - low - width), width)
        opened.add(pair)

    ordered = sorted(pairs)
    touching: dict[int, list[tuple[int, int]]] = {}
    for pair in ordered:
        touching.setdefault(pair[0], []).append(pair)
        touching.setdefault(pair[1], []).append(pair)
    frontier = set(touching.get(next(iter(joined)), []))
    while len(joined) < len(spaces):
        ahead = sorted(frontier)
        to_corridor = [p for p in ahead if p[0] == 0]
        choice = to_corridor or ahead
        pair = choice[u.below(len(choice))]
        open_door(pair)
        new = pair[1] if pair[0] in joined else pair[0]
        joined.add(new)
        for p in touching[new]:
            frontier.symmetric_difference_update((p,))  # in the frontier iff one end joined
    for pair in ordered:
        if pair not in opened and u() < extra_prob:
            open_door(pair)


def _wall_rectangles(plan: FloorPlan) -> list[np.ndarray]:
    """The interior walls as rectangles (step 4): along each grid line, the walled cell
    edges less their door gaps, joined where they touch, each run grown by half the wall
    thickness at an end that meets another wall (not at a door, not past the bounds)."""
    t = WALL_THICKNESS_M / 2
    width, height = plan.nx * CELL_M, plan.ny * CELL_M
    walled = {edge for edges in plan.shared_edges().values() for edge in edges}
    boxes: list[tuple[tuple[float, float], ...]] = []
    for orientation, lines, spans, extent in ((0, plan.nx, plan.ny, height),
                                               (1, plan.ny, plan.nx, width)):  # fmt: skip
        for line in range(1, lines):
            runs: list[list[Any]] = []  # [start, end, start grows, end grows]
            for k in range(spans):
                edge = (0, line, k) if orientation == 0 else (1, k, line)
                if edge not in walled:
                    continue
                a, b = k * CELL_M, (k + 1) * CELL_M
                door = plan.doors.get(edge)
                if door is None:
                    pieces = [[a, b, True, True]]
                else:
                    offset, w = door
                    pieces = [[a, a + offset, True, False], [a + offset + w, b, False, True]]
                for piece in pieces:
                    if runs and runs[-1][3] and piece[2] and abs(runs[-1][1] - piece[0]) < 1e-9:
                        runs[-1][1], runs[-1][3] = piece[1], piece[3]
                    else:
                        runs.append(piece)
            at = line * CELL_M
            for start, end, grow_start, grow_end in runs:
                lo = max(0.0, start - t) if grow_start else start
                hi = min(extent, end + t) if grow_end else end
                if orientation == 0:  # a vertical wall at x = at
                    boxes.append(((at - t, lo), (at + t, lo), (at + t, hi), (at - t, hi)))
                else:
                    boxes.append(((lo, at - t), (hi, at - t), (hi, at + t), (lo, at + t)))
    return [np.array(box, dtype=np.float64) for box in boxes]


def _door_centres(plan: FloorPlan) -> list[tuple[float, float]]:
    """The centre (x, y m) of every door gap."""
    centres = []
    for (orientation, i, j), (offset, w) in plan.doors.items():
        if orientation == 0:
            centres.append((i * CELL_M, j * CELL_M + offset + w / 2))
        else:
            centres.append((i * CELL_M + offset + w / 2, j * CELL_M))
    return centres


def _room_boxes(plan: FloorPlan) -> list[tuple[int, int, int, int, int]]:
    """Each room's cells as (ix0, iy0, ix1, iy1, cells), ix1 and iy1 exclusive."""
    extent: dict[int, list[int]] = {}
    for iy, row in enumerate(plan.space):
        for ix, room in enumerate(row):
            if room > 0:
                e = extent.setdefault(room, [ix, iy, ix + 1, iy + 1, 0])
                e[0], e[1] = min(e[0], ix), min(e[1], iy)
                e[2], e[3] = max(e[2], ix + 1), max(e[3], iy + 1)
                e[4] += 1
    return [tuple(extent[room]) for room in sorted(extent)]


def _furniture(plan: FloorPlan, rng: np.random.Generator, u: _Uniforms,
               mean_per_cell: float) -> list[np.ndarray]:  # fmt: skip
    """Boxes in the rooms (step 6), clear of the doors and of each other."""
    if mean_per_cell <= 0:
        return []
    doors = _door_centres(plan)
    t, gap = WALL_THICKNESS_M / 2, FURNITURE_GAP_M
    a, b, c, d = FURNITURE_SIZE_M
    rooms = _room_boxes(plan)
    counts = rng.poisson(mean_per_cell * np.array([r[4] for r in rooms], dtype=float)).tolist()
    boxes: list[tuple[float, float, float, float]] = []
    for (ix0, iy0, ix1, iy1, _), count in zip(rooms, counts):
        x0, y0 = ix0 * CELL_M + t, iy0 * CELL_M + t
        x1, y1 = ix1 * CELL_M - t, iy1 * CELL_M - t
        k = DOOR_KEEPOUT_M
        near = [(x, y) for x, y in doors if x0 - k < x < x1 + k and y0 - k < y < y1 + k]
        for _ in range(count):
            for _try in range(FURNITURE_TRIES):
                long_side, short_side = u.between(a, b), u.between(c, d)
                w, h = (long_side, short_side) if u() < 0.5 else (short_side, long_side)
                if w > x1 - x0 - gap or h > y1 - y0 - gap:
                    continue
                against = u.below(5)  # 0-3: against a wall (W, E, S, N); 4: free-standing
                bx = u.between(x0 + gap, x1 - gap - w) if x1 - x0 - 2 * gap > w else (
                    x0 + (x1 - x0 - w) / 2)  # fmt: skip
                by = u.between(y0 + gap, y1 - gap - h) if y1 - y0 - 2 * gap > h else (
                    y0 + (y1 - y0 - h) / 2)  # fmt: skip
                bx = x0 if against == 0 else x1 - w if against == 1 else bx
                by = y0 if against == 2 else y1 - h if against == 3 else by
                box = (bx, by, bx + w, by + h)
                if _box_clear(box, boxes, near):
                    boxes.append(box)
                    break
    return [np.array(((p, q), (r, q), (r, s), (p, s)), dtype=np.float64) for p, q, r, s in boxes]


def _box_clear(box: tuple[float, float, float, float], others: list,
               doors: list[tuple[float, float]]) -> bool:  # fmt: skip
    """Is the box :data:`DOOR_KEEPOUT_M` from every door centre and
    :data:`FURNITURE_GAP_M` from every other box?"""
    a, b, c, d = box
    for x, y in doors:
        dx, dy = min(max(x, a), c) - x, min(max(y, b), d) - y
        if dx * dx + dy * dy < DOOR_KEEPOUT_M**2:
            return False
    for oa, ob, oc, od in others:
        if max(oa - c, a - oc, ob - d, b - od) < FURNITURE_GAP_M:
            return False
    return True


def floor_plan(
    rng: np.random.Generator, options: Mapping[str, Any], uniforms: _Uniforms | None = None
) -> FloorPlan:
    """A floor's plan (steps 1-5) drawn with ``rng`` (through ``uniforms``, if given);
    ``options`` as checked by :func:`check_floor_options`."""
    low = math.ceil(options["min_size"] / CELL_M - 1e-9)
    high = math.floor(options["max_size"] / CELL_M + 1e-9)
    u = _Uniforms(rng) if uniforms is None else uniforms
    plan = FloorPlan(low + u.below(high - low + 1), low + u.below(high - low + 1))
    _corridors(plan, u, options["corridor_fraction"])
    _rooms(plan, u)
    _doors(plan, u, (options["min_door_width"], options["max_door_width"]),
           options["extra_door_prob"])  # fmt: skip
    return plan


def random_floor(rng: np.random.Generator, **options: Any) -> Scenario:
    """A seeded random indoor floor with a start and a goal joined by a path.

    ``options``: :data:`FLOOR_DEFAULTS` (checked by :func:`check_floor_options`). Raises
    RuntimeError if ``max_tries`` floors in a row have no start and goal that fit
    (never seen with the defaults).
    """
    from facl_nav.envs.planning import OccupancyGrid

    opts = check_floor_options(options)
    for _ in range(opts["max_tries"]):
        u = _Uniforms(rng)
        plan = floor_plan(rng, opts, u)
        obstacles = tuple(_wall_rectangles(plan) + _furniture(plan, rng, u, opts["furniture"]))
        bounds = (0.0, 0.0, plan.nx * CELL_M, plan.ny * CELL_M)
        scenario = Scenario(bounds=bounds, obstacles=obstacles, name="indoor")
        found = _start_goal(scenario, plan, rng, opts, OccupancyGrid)
        if found is not None:
            return found
    raise RuntimeError(
        f"no indoor floor with a start and goal {opts['min_start_goal']} m apart after "
        f"{opts['max_tries']} floors; lower map_options['min_start_goal']"
    )


def _start_goal(scenario: Scenario, plan: FloorPlan, rng: np.random.Generator,
                opts: Mapping[str, Any], grid_class: Any) -> Scenario | None:  # fmt: skip
    """``scenario`` with a start and goal (step 7), its grids cached; None if none fit."""
    start_grid = grid_class(scenario, clearance=START_CLEARANCE)
    cells = start_grid.free_cells
    if len(cells) < 2:
        return None
    grid = grid_class(scenario)
    columns = start_grid.free.shape[1]
    xs, ys, half = start_grid.xs, start_grid.ys, start_grid.resolution / 2
    for _ in range(START_GOAL_TRIES):
        i, j = (int(v) for v in rng.integers(len(cells), size=2))
        row, col = divmod(int(cells[i]), columns)
        sx = float(xs[col] + rng.uniform(-half, half))
        sy = float(ys[row] + rng.uniform(-half, half))
        heading = float(rng.uniform(-np.pi, np.pi))
        row, col = divmod(int(cells[j]), columns)
        gx, gy = float(xs[col]), float(ys[row])
        if math.hypot(sx - gx, sy - gy) < opts["min_start_goal"]:
            continue
        if opts["different_rooms"] and plan.space_of(sx, sy) == plan.space_of(gx, gy):
            continue
        if scenario.clearance(sx, sy) <= START_CLEARANCE:
            continue
        if not grid.connected((sx, sy), (gx, gy)):
            continue
        found = Scenario(scenario.bounds, scenario.obstacles, (sx, sy, heading), (gx, gy),
                         name="indoor")  # fmt: skip
        for cached in ("_vertices", "segments"):
            if cached in scenario.__dict__:
                found.__dict__[cached] = scenario.__dict__[cached]
        found.__dict__["grid"] = grid
        found.__dict__["start_grid"] = start_grid
        return found
    return None
