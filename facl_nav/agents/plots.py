"""Figures of a training run: the learning curve and the robot's paths (paper figs 4, 7, 9, 10).

Everything is drawn with matplotlib's Agg backend into files; nothing opens a window.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from facl_nav.envs.pioneer import RADIUS


@dataclass
class Path2D:
    """One episode's path on its map: ``xy`` (T, 2) metres, and how it ended."""

    xy: np.ndarray
    scenario: Any
    outcome: str = ""
    label: str = ""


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
    """Walls, obstacles (filled polygons), and the map's extent on ``ax``."""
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


_OUTCOME_MARK = {"success": ("*", "tab:green"), "collision": ("X", "tab:red")}


def plot_trajectories(
    rows: Sequence[Sequence[Panel]], path: str | Path, suptitle: str = ""
) -> None:
    """A grid of panels (one list per row); each panel a map with its paths.

    Each path is drawn from its start (circle of the robot's radius) to its end (a green
    star at a goal, a red cross at a collision); the goal is a green ring of the env's
    radius. Paths in one panel are coloured by order (early light, late dark).
    """
    from matplotlib.patches import Circle

    plt = _pyplot()
    n_rows = len(rows)
    n_cols = max(len(r) for r in rows)
    fig, axes = plt.subplots(n_rows, n_cols, figsize=(4.3 * n_cols, 4.3 * n_rows), squeeze=False)
    for r, row in enumerate(rows):
        for c in range(n_cols):
            ax = axes[r][c]
            if c >= len(row):
                ax.axis("off")
                continue
            panel = row[c]
            draw_scenario(ax, panel.scenario)
            cmap = plt.get_cmap("viridis")
            n = len(panel.paths)
            for k, p in enumerate(panel.paths):
                colour = cmap(0.15 + 0.7 * (k / max(n - 1, 1)))
                xy = np.asarray(p.xy)
                ax.plot(xy[:, 0], xy[:, 1], "-", color=colour, lw=1.3, label=p.label or None)
                ax.add_patch(Circle(xy[0], RADIUS, fill=False, ec=colour, lw=0.8))
                mark = _OUTCOME_MARK.get(p.outcome)
                if mark:
                    ax.plot(*xy[-1], marker=mark[0], color=mark[1], ms=9, ls="")
                goal = getattr(p.scenario, "goal", None)
                if goal is not None:
                    ax.add_patch(Circle(goal, 0.3, fill=False, ec="tab:green", lw=1.5))
            ax.set_title(panel.title, fontsize=9)
            if any(p.label for p in panel.paths) and n <= 8:
                ax.legend(fontsize=6, loc="best")
    if suptitle:
        fig.suptitle(suptitle, fontsize=10)
    fig.tight_layout()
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


def plot_learning_curve(
    rows: Sequence[dict[str, float]], path: str | Path, title: str = "", window: int = 10
) -> None:
    """Episode return, and success / collision rates (moving averages), against steps.

    ``rows``: monitor rows (``r``, ``l``, ``is_success``, ``collision``).
    """
    plt = _pyplot()
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(7, 5.5), sharex=True)
    if rows:
        steps = np.cumsum([row["l"] for row in rows])
        returns = np.array([row["r"] for row in rows])
        w = max(1, min(window, len(rows)))
        kernel = np.ones(w) / w

        def smooth(x: np.ndarray) -> np.ndarray:
            return np.convolve(x, kernel, mode="valid")

        ax1.plot(steps, returns, ".", color="0.6", ms=3, label="episode")
        ax1.plot(steps[w - 1 :], smooth(returns), "-", color="tab:blue", label=f"mean of {w}")
        for key, colour in (("is_success", "tab:green"), ("collision", "tab:red")):
            values = np.array([row.get(key, 0.0) for row in rows], dtype=float)
            ax2.plot(steps[w - 1 :], smooth(values), "-", color=colour, label=key)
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
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
