"""Figures of a training run: the learning curve and the robot's paths (paper figs 4, 7, 9, 10).

Everything is drawn with matplotlib's Agg backend into files; nothing opens a window.
Each figure explains itself: the trajectory figure has one legend for the start, the
heading, the goal and the three ways an episode ends, and every figure is laid out by
matplotlib's layout engine (titles, labels and legends never overlap or leave the
figure, whatever the number of panels). :func:`trajectories_figure` and
:func:`learning_curve_figure` return the figure; the ``plot_*`` functions save it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from facl_nav.envs.pioneer import RADIUS

#: Goal radius (m) drawn when a path does not say its own.
GOAL_RADIUS = 0.3
#: Length (m) of the heading arrows at a path's start and end.
HEADING_LENGTH = 0.6
#: How an episode's end is marked: outcome -> (marker, colour, legend text).
OUTCOME_MARKS: dict[str, tuple[str, str, str]] = {
    "success": ("*", "tab:green", "end: goal reached"),
    "collision": ("X", "tab:red", "end: collision"),
    "timeout": ("s", "tab:purple", "end: time limit"),
    "no collision": ("o", "tab:green", "end: time limit, no collision"),
}
#: Width (in) of one map panel.
PANEL_SIZE = 4.3


def _PATH_COLOURS(t: float) -> Any:  # noqa: N802  (a colormap, called like one)
    """The colour (viridis) of the path at fraction ``t`` of a panel's order."""
    import matplotlib

    return matplotlib.colormaps["viridis"](0.15 + 0.7 * t)


@dataclass
class Path2D:
    """One episode's path on its map: ``xy`` (T, 2) metres, and how it ended.

    ``theta`` (T,) is the heading (rad, counter-clockwise from +x) at each point, if known:
    it draws heading arrows at the start and the end. ``goal`` (x m, y m) is the episode's
    goal, None for a task without one (obstacle avoidance), or by default the scenario's;
    ``goal_radius`` (m) is the success radius drawn around it.
    """

    xy: np.ndarray
    scenario: Any
    outcome: str = ""
    label: str = ""
    theta: np.ndarray | None = None
    goal: Any = "scenario"
    goal_radius: float = GOAL_RADIUS

    def goal_xy(self) -> tuple[float, float] | None:
        """The goal drawn for this path (see the class), or None."""
        if isinstance(self.goal, str) and self.goal == "scenario":
            goal = getattr(self.scenario, "goal", None)
        else:
            goal = self.goal
        return None if goal is None else (float(goal[0]), float(goal[1]))


@dataclass
class Panel:
    """One map with the paths driven on it."""

    title: str
    scenario: Any
    paths: list[Path2D] = field(default_factory=list)


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def same_map(a: Any, b: Any) -> bool:
    """Do two scenarios have the same bounds and obstacles?"""
    if a is b:
        return True
    if tuple(a.bounds) != tuple(b.bounds) or len(a.obstacles) != len(b.obstacles):
        return False
    return all(np.array_equal(p, q) for p, q in zip(a.obstacles, b.obstacles))


def draw_scenario(ax: Any, scenario: Any) -> None:
    """Walls, obstacles (filled polygons), and the map's extent on ``ax`` (axes in m)."""
    from matplotlib.patches import Polygon, Rectangle

    xmin, ymin, xmax, ymax = scenario.bounds
    ax.add_patch(Rectangle((xmin, ymin), xmax - xmin, ymax - ymin, fill=False, lw=2, ec="k"))
    for poly in scenario.obstacles:
        ax.add_patch(Polygon(np.asarray(poly), closed=True, fc="0.55", ec="0.2", lw=0.8))
    ax.set_xlim(xmin - 0.2, xmax + 0.2)
    ax.set_ylim(ymin - 0.2, ymax + 0.2)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")


def _heading_arrow(ax: Any, x: float, y: float, theta: float, colour: Any) -> None:
    ax.annotate(
        "",
        xy=(x + HEADING_LENGTH * np.cos(theta), y + HEADING_LENGTH * np.sin(theta)),
        xytext=(x, y),
        arrowprops={"arrowstyle": "-|>", "color": colour, "lw": 1.2, "mutation_scale": 9},
        annotation_clip=False,
    )


def _draw_path(ax: Any, p: Path2D, colour: Any) -> None:
    """One path: the line, the start (a circle of the robot's radius), the heading at the
    start and the end, and the end marked by the outcome."""
    from matplotlib.patches import Circle

    xy = np.asarray(p.xy, dtype=float).reshape(-1, 2)
    if not len(xy):
        return
    ax.plot(xy[:, 0], xy[:, 1], "-", color=colour, lw=1.3, label=p.label or None)
    ax.add_patch(Circle(xy[0], RADIUS, fill=False, ec="tab:blue", lw=1.2))
    if p.theta is not None and len(p.theta):
        _heading_arrow(ax, *xy[0], float(p.theta[0]), "tab:blue")
        if len(xy) > 1:
            _heading_arrow(ax, *xy[-1], float(p.theta[-1]), colour)
    mark = OUTCOME_MARKS.get(p.outcome)
    if mark and len(xy) > 1:
        ax.plot(*xy[-1], marker=mark[0], color=mark[1], ms=9, ls="", mec="k", mew=0.5)
    goal = p.goal_xy()
    if goal is not None:
        ax.add_patch(Circle(goal, p.goal_radius, fill=False, ec="tab:green", lw=1.5))
        ax.plot(*goal, "+", color="tab:green", ms=6)


def legend_handles(paths: Sequence[Path2D], ordered: bool = False) -> list[Any]:
    """The legend of a trajectory figure: the start, the headings (when known), the goal,
    each way the drawn paths end, and (``ordered``: several paths share a panel) what the
    paths' colours mean."""
    from matplotlib.lines import Line2D

    handles = [
        Line2D([], [], color="tab:blue", marker="o", mfc="none", ls="", ms=9,
               label=f"start (robot, radius {RADIUS:g} m)"),
    ]  # fmt: skip
    if any(p.theta is not None for p in paths):
        handles.append(Line2D([], [], color="tab:blue", marker=r"$\rightarrow$", ls="", ms=12,
                              label="heading at start and end"))  # fmt: skip
    radii = sorted({p.goal_radius for p in paths if p.goal_xy() is not None})
    if radii:
        text = "/".join(f"{r:g}" for r in radii)
        handles.append(Line2D([], [], color="tab:green", marker="o", mfc="none", ls="", ms=11,
                              label=f"goal (success radius {text} m)"))  # fmt: skip
    outcomes = {p.outcome for p in paths}
    for outcome, (marker, colour, text) in OUTCOME_MARKS.items():
        if outcome in outcomes:
            handles.append(Line2D([], [], marker=marker, color=colour, mec="k", mew=0.5,
                                  ls="", ms=9, label=text))  # fmt: skip
    if ordered:
        handles.append(Line2D([], [], color=_PATH_COLOURS(0.5), lw=1.3,
                              label="paths, first to last: purple to yellow"))  # fmt: skip
    else:
        handles.append(Line2D([], [], color="k", lw=1.3, label="path"))
    return handles


def trajectories_figure(rows: Sequence[Sequence[Panel]], suptitle: str = "") -> Any:
    """A grid of panels (one list per row), each a map with its paths, and one legend
    below them (:func:`legend_handles`). Several paths in one panel are coloured by their
    order (viridis: the first purple, the last yellow); a lone path is black. Returns the
    matplotlib Figure."""
    plt = _pyplot()
    n_rows = len(rows)
    n_cols = max(1, max((len(r) for r in rows), default=1))
    width = max(PANEL_SIZE * n_cols, 6.0)
    fig, axes = plt.subplots(
        n_rows, n_cols, figsize=(width, PANEL_SIZE * n_rows + 1.3), squeeze=False,
        layout="compressed",
    )  # fmt: skip
    drawn: list[Path2D] = []
    for r, row in enumerate(rows):
        for c in range(n_cols):
            ax = axes[r][c]
            if c >= len(row):
                ax.axis("off")
                continue
            panel = row[c]
            draw_scenario(ax, panel.scenario)
            n = len(panel.paths)
            for k, p in enumerate(panel.paths):
                _draw_path(ax, p, _PATH_COLOURS(k / max(n - 1, 1)) if n > 1 else "k")
            drawn.extend(panel.paths)
            ax.set_title(panel.title, fontsize=9, wrap=True)
            ax.tick_params(labelsize=8)
    handles = legend_handles(drawn, ordered=any(len(p.paths) > 1 for row in rows for p in row))
    ncol = min(len(handles), max(1, int(width // 2.8)))
    fig.legend(handles=handles, loc="outside lower center", ncol=ncol, fontsize=8,
               frameon=False)  # fmt: skip
    if suptitle:
        fig.suptitle(suptitle, fontsize=10)
    return fig


def plot_trajectories(
    rows: Sequence[Sequence[Panel]], path: str | Path, suptitle: str = ""
) -> None:
    """Save :func:`trajectories_figure` to ``path`` (PNG)."""
    plt = _pyplot()
    fig = trajectories_figure(rows, suptitle)
    fig.savefig(path, dpi=100)
    plt.close(fig)


def panels_of(paths: Sequence[Path2D], what: str, max_panels: int = 3) -> list[Panel]:
    """Arrange paths into panels: all on one map -> one panel (at most 10 paths, evenly
    spaced); on different maps -> up to ``max_panels`` panels spread over the list."""
    if not paths:
        return []
    if all(same_map(paths[0].scenario, p.scenario) for p in paths):
        pick = np.unique(np.linspace(0, len(paths) - 1, min(len(paths), 10)).astype(int))
        return [Panel(f"{what} ({len(pick)} of {len(paths)} episodes)", paths[0].scenario,
                      [paths[i] for i in pick])]  # fmt: skip
    pick = np.unique(np.linspace(0, len(paths) - 1, min(len(paths), max_panels)).astype(int))
    return [Panel(f"{what}: {paths[i].label}", paths[i].scenario, [paths[i]]) for i in pick]


def learning_curve_figure(
    rows: Sequence[dict[str, float]], title: str = "", window: int = 10
) -> Any:
    """Episode return, and success / collision rates (moving averages), against steps.

    ``rows``: monitor rows (``r``, ``l``, ``is_success``, ``collision``). Returns the
    matplotlib Figure.
    """
    plt = _pyplot()
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(7, 5.5), sharex=True, layout="constrained")
    if rows:
        steps = np.cumsum([row["l"] for row in rows])
        returns = np.array([row["r"] for row in rows])
        w = max(1, min(window, len(rows)))
        kernel = np.ones(w) / w

        def smooth(x: np.ndarray) -> np.ndarray:
            return np.convolve(x, kernel, mode="valid")

        line = "-" if len(rows) > w else "o-"  # a single smoothed point still shows
        ax1.plot(steps, returns, ".", color="0.6", ms=3, label="episode return")
        ax1.plot(steps[w - 1 :], smooth(returns), line, color="tab:blue", label=f"mean of {w}")
        labels = {"is_success": "success rate", "collision": "collision rate"}
        for key, colour in (("is_success", "tab:green"), ("collision", "tab:red")):
            values = np.array([row.get(key, 0.0) for row in rows], dtype=float)
            ax2.plot(steps[w - 1 :], smooth(values), line, color=colour, label=labels[key])
        ax1.legend(fontsize=8)
        ax2.legend(fontsize=8)
    else:
        ax1.text(0.5, 0.5, "no episode finished during training", ha="center",
                 transform=ax1.transAxes)  # fmt: skip
    ax1.set_ylabel("return")
    ax2.set_ylabel(f"rate (last {window} episodes)")
    ax2.set_xlabel("environment steps")
    ax2.set_ylim(-0.05, 1.05)
    fig.suptitle(title or "learning curve", fontsize=10)
    return fig


def plot_learning_curve(
    rows: Sequence[dict[str, float]], path: str | Path, title: str = "", window: int = 10
) -> None:
    """Save :func:`learning_curve_figure` to ``path`` (PNG)."""
    plt = _pyplot()
    fig = learning_curve_figure(rows, title, window)
    fig.savefig(path, dpi=100)
    plt.close(fig)
