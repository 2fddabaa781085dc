"""Path search on the map inflated by the robot radius.

Used to prove that a generated goal is reachable, to compute the shortest path
length for SPL, and to give the oracle its path (:meth:`OccupancyGrid.path_waypoints`,
:meth:`OccupancyGrid.path_cells`, with an optional per-cell cost; one A* serves them all).
The map is rasterised on a grid (``resolution`` metres a cell); a cell
is free when its centre is outside every obstacle and farther than the robot radius
from every wall and obstacle edge. Paths move between 8-connected free cells.
"""

from __future__ import annotations

import heapq
from typing import TYPE_CHECKING

import numpy as np
from scipy import ndimage

from facl_nav.envs import geometry
from facl_nav.envs.pioneer import RADIUS

if TYPE_CHECKING:
    from facl_nav.envs.scenarios import Scenario

#: Default grid cell size (m).
GRID_RESOLUTION = 0.1


class OccupancyGrid:
    """Free-space grid of a scenario inflated by ``clearance`` metres."""

    def __init__(
        self,
        scenario: Scenario,
        resolution: float = GRID_RESOLUTION,
        clearance: float = RADIUS,
    ) -> None:
        xmin, ymin, xmax, ymax = scenario.bounds
        self.resolution = float(resolution)
        self.origin = (xmin, ymin)
        self.xs = xmin + (np.arange(int(np.floor((xmax - xmin) / resolution))) + 0.5) * resolution
        self.ys = ymin + (np.arange(int(np.floor((ymax - ymin) / resolution))) + 0.5) * resolution
        points, starts = scenario.packed_polygons()
        self.free = geometry.free_grid(
            self.xs, self.ys, scenario.segments, points, starts, float(clearance)
        )
        self._labels: np.ndarray | None = None
        self._free_cells: np.ndarray | None = None

    def cell(self, xy: tuple[float, float] | np.ndarray) -> tuple[int, int]:
        """(row, col) of the cell holding the point (clipped into the grid)."""
        c = int((xy[0] - self.origin[0]) / self.resolution)
        r = int((xy[1] - self.origin[1]) / self.resolution)
        return (min(max(r, 0), len(self.ys) - 1), min(max(c, 0), len(self.xs) - 1))

    def nearest_free(self, xy: tuple[float, float] | np.ndarray) -> tuple[int, int] | None:
        """The free cell nearest the point within one robot radius, or None."""
        r0, c0 = self.cell(xy)
        if self.free[r0, c0]:
            return r0, c0
        reach = int(np.ceil(RADIUS / self.resolution))
        best, best_d = None, np.inf
        for r in range(max(r0 - reach, 0), min(r0 + reach + 1, len(self.ys))):
            for c in range(max(c0 - reach, 0), min(c0 + reach + 1, len(self.xs))):
                if self.free[r, c]:
                    d = (r - r0) ** 2 + (c - c0) ** 2
                    if d < best_d:
                        best, best_d = (r, c), d
        return best

    @property
    def labels(self) -> np.ndarray:
        """The free regions: an int array of the grid's shape, 0 on occupied cells and on
        free cells the number (1, 2, ...) of their 8-connected region."""
        if self._labels is None:
            self._labels, _ = ndimage.label(self.free, structure=np.ones((3, 3)))
        return self._labels

    def region(self, xy: tuple[float, float] | np.ndarray) -> int:
        """The number of the free region holding the point's nearest free cell
        (:meth:`nearest_free`), or 0 if no free cell lies within one robot radius."""
        cell = self.nearest_free(xy)
        return 0 if cell is None else int(self.labels[cell])

    def connected(self, a: tuple[float, float], b: tuple[float, float]) -> bool:
        """Is there an 8-connected free path between the cells of points a and b?

        The cells are those of :meth:`nearest_free`; the answer is that of comparing their
        :meth:`region` numbers, found by a flood fill that stops on reaching b's cell
        (:func:`facl_nav.envs.geometry.grid_connected`) unless :attr:`labels` is known.
        """
        ca, cb = self.nearest_free(a), self.nearest_free(b)
        if ca is None or cb is None:
            return False
        if self._labels is not None:
            return bool(self._labels[ca] == self._labels[cb])
        return bool(geometry.grid_connected(self.free, ca[0], ca[1], cb[0], cb[1]))

    @property
    def free_cells(self) -> np.ndarray:
        """The flat indices (row * columns + column) of the free cells, in row-major order
        (as ``np.nonzero(self.free)`` lists them); computed once."""
        if self._free_cells is None:
            self._free_cells = np.flatnonzero(self.free)
        return self._free_cells

    def shortest_path_length(self, a: tuple[float, float], b: tuple[float, float]) -> float:
        """Length (m) of the shortest 8-connected free path from a to b (inf if none).

        The straight pieces from a and b to their cells' centres are included; the path is
        that of :meth:`path_waypoints`.
        """
        waypoints = self._waypoints(a, b)
        if waypoints is None:
            return float("inf")
        # Summed from b, as the string was pulled (the recorded SPLs used this order).
        length, anchor = 0.0, waypoints[0]
        for point in waypoints[1:]:
            length += float(np.hypot(point[0] - anchor[0], point[1] - anchor[1]))
            anchor = point
        return length

    def path_waypoints(
        self,
        a: tuple[float, float],
        b: tuple[float, float],
        cell_cost: np.ndarray | None = None,
    ) -> np.ndarray | None:
        """The A* path from a to b as waypoints, an (n, 2) array (m) from a to b, or None
        when no free path joins them.

        The path is the cheapest 8-connected free path between the cells of a and b
        (:meth:`nearest_free`; no corner cutting), a step costing its length in cells,
        times ``1 + cell_cost[cell entered]`` when ``cell_cost`` (a float array of the
        grid's shape, >= 0) is given, then pulled taut: a cell centre is kept only where
        the straight line from the last kept point would leave free space
        (:meth:`line_of_sight`). Its ends are a and b themselves. With ``cell_cost`` None
        its length is :meth:`shortest_path_length`.
        """
        waypoints = self._waypoints(a, b, cell_cost)
        return None if waypoints is None else np.array(waypoints[::-1], dtype=np.float64)

    def path_cells(
        self,
        a: tuple[float, float],
        b: tuple[float, float],
        cell_cost: np.ndarray | None = None,
    ) -> list[tuple[int, int]] | None:
        """The cells (row, col) of the A* path of :meth:`path_waypoints` before it is pulled
        taut, from a's cell to b's, or None when no free path joins them."""
        ca, cb = self.nearest_free(a), self.nearest_free(b)
        if ca is None or cb is None:
            return None
        cells = self._astar(ca, cb, cell_cost)
        return None if cells is None else cells[::-1]

    def _waypoints(
        self,
        a: tuple[float, float],
        b: tuple[float, float],
        cell_cost: np.ndarray | None = None,
    ) -> list[tuple[float, float]] | None:
        """The pulled waypoints from b back to a (see :meth:`path_waypoints`), or None."""
        ca, cb = self.nearest_free(a), self.nearest_free(b)
        if ca is None or cb is None:
            return None
        if np.hypot(a[0] - b[0], a[1] - b[1]) < self.resolution:
            return [tuple(b), tuple(a)]
        cells = self._astar(ca, cb, cell_cost)
        if cells is None:
            return None
        # Pull the string taut from the goal: keep a cell only where the straight line
        # from the last kept point would leave free space.
        points = [tuple(b)] + [(self.xs[c], self.ys[r]) for r, c in cells] + [tuple(a)]
        kept, anchor, k = [points[0]], points[0], 1
        while k < len(points) - 1:
            if not self.line_of_sight(anchor, points[k + 1]):
                kept.append(points[k])
                anchor = points[k]
            k += 1
        kept.append(points[-1])
        return kept

    def _astar(
        self, ca: tuple[int, int], cb: tuple[int, int], cell_cost: np.ndarray | None = None
    ) -> list[tuple[int, int]] | None:
        """The cells of the cheapest free path from cell ``ca`` to cell ``cb``, from cb
        back to ca, or None if none: A* over 8-connected free cells with the octile
        heuristic (admissible: every step costs at least its length), no corner cutting."""
        rows, cols = self.free.shape
        diag = np.sqrt(2.0)
        dist = np.full(self.free.shape, np.inf)
        dist[ca] = 0.0

        def h(rc: tuple[int, int]) -> float:
            dr, dc = abs(rc[0] - cb[0]), abs(rc[1] - cb[1])
            return (max(dr, dc) - min(dr, dc)) + diag * min(dr, dc)

        heap = [(h(ca), 0.0, ca)]
        steps = [(dr, dc, diag if dr and dc else 1.0) for dr in (-1, 0, 1) for dc in (-1, 0, 1)]
        steps.remove((0, 0, 1.0))
        parent: dict[tuple[int, int], tuple[int, int]] = {}
        while heap:
            _, g, rc = heapq.heappop(heap)
            if rc == cb:
                break
            if g > dist[rc]:
                continue
            r, c = rc
            for dr, dc, w in steps:
                nr, nc = r + dr, c + dc
                if 0 <= nr < rows and 0 <= nc < cols and self.free[nr, nc]:
                    if dr and dc and not (self.free[r, nc] and self.free[nr, c]):
                        continue  # no corner cutting
                    ng = g + (w if cell_cost is None else w * (1.0 + cell_cost[nr, nc]))
                    if ng < dist[nr, nc]:
                        dist[nr, nc] = ng
                        parent[nr, nc] = rc
                        heapq.heappush(heap, (ng + h((nr, nc)), ng, (nr, nc)))
        if not np.isfinite(dist[cb]):
            return None
        if cell_cost is not None:  # walk the parents back (a costed path is not greedy)
            cells = [cb]
            while cells[-1] != ca:
                cells.append(parent[cells[-1]])
            return cells
        # Walk the cells back from the goal, each time to the neighbour nearest the start
        # (the recorded SPLs used this walk).
        cells = [cb]
        while cells[-1] != ca:
            r, c = cells[-1]
            cells.append(
                min(
                    ((r + dr, c + dc) for dr, dc, _ in steps
                     if 0 <= r + dr < rows and 0 <= c + dc < cols),
                    key=lambda rc: dist[rc] if np.isfinite(dist[rc]) else np.inf,
                )
            )  # fmt: skip
        return cells

    def line_of_sight(self, p: tuple[float, float], q: tuple[float, float]) -> bool:
        """Does the straight segment from p to q (m) stay in free cells?"""
        n = int(np.ceil(np.hypot(q[0] - p[0], q[1] - p[1]) / (0.25 * self.resolution))) + 1
        for t in np.linspace(0.0, 1.0, n):
            r, c = self.cell((p[0] + t * (q[0] - p[0]), p[1] + t * (q[1] - p[1])))
            if not self.free[r, c]:
                return False
        return True


def shortest_path_length(
    scenario: Scenario, start_xy: tuple[float, float], goal_xy: tuple[float, float]
) -> float:
    """Shortest path length (m) from start to goal on the map inflated by the robot radius."""
    return OccupancyGrid(scenario).shortest_path_length(tuple(start_xy), tuple(goal_xy))
