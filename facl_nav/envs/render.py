"""Drawing of the env: walls, obstacles, the robot, its sonar cones, the goal and the path.

``rgb_array`` draws on an off-screen pygame Surface and never touches ``pygame.display``;
``human`` opens a window. pygame is imported lazily (the ``render`` extra).

:func:`frame_figure` puts an ``rgb_array`` frame on axes in metres, with the start
marked and a legend of what each colour is (:func:`save_frame_figure` writes it: what
``facl-nav render`` draws).
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from facl_nav.envs.pioneer import RADIUS, SONAR_BEAM_WIDTH, SONAR_MOUNTS

if TYPE_CHECKING:
    from facl_nav.envs.nav_env import NavEnv

#: Frame size (pixels) of the longer map side.
FRAME_SIZE = 600
BACKGROUND = (250, 250, 245)
WALL = (40, 40, 40)
OBSTACLE = (120, 120, 130)
ROBOT = (200, 50, 40)
SONAR = (60, 140, 220)
GOAL = (30, 160, 60)
PATH = (230, 140, 30)


class Renderer:
    """Draws a :class:`~facl_nav.envs.nav_env.NavEnv` frame by frame."""

    def __init__(self, mode: str, fps: int) -> None:
        try:
            import pygame
        except ImportError as exc:  # pragma: no cover - depends on the install
            raise ImportError("rendering needs pygame: pip install 'facl-nav[render]'") from exc
        self.pygame = pygame
        self.mode, self.fps = mode, fps
        self.window = None
        self.clock = None

    def draw(self, env: NavEnv) -> np.ndarray | None:
        pg = self.pygame
        xmin, ymin, xmax, ymax = env.scenario.bounds
        scale = FRAME_SIZE / max(xmax - xmin, ymax - ymin)
        w, h = int(round((xmax - xmin) * scale)), int(round((ymax - ymin) * scale))

        def px(x: float, y: float) -> tuple[int, int]:
            return int(round((x - xmin) * scale)), int(round((ymax - y) * scale))

        surf = pg.Surface((w, h))
        surf.fill(BACKGROUND)
        for poly in env.scenario.obstacles:
            pts = [px(x, y) for x, y in poly]
            pg.draw.polygon(surf, OBSTACLE, pts)
            pg.draw.polygon(surf, WALL, pts, 2)
        pg.draw.rect(surf, WALL, pg.Rect(0, 0, w, h), 3)
        if len(env.path) > 1:
            pg.draw.lines(surf, PATH, False, [px(x, y) for x, y in env.path], 2)
        if env.goal is not None:
            pg.draw.circle(surf, GOAL, px(*env.goal), max(3, int(env.task.goal_radius * scale)), 2)
            pg.draw.circle(surf, GOAL, px(*env.goal), 4)
        x, y, th = env.world.pose
        sonar = env.reading.sonar
        c, s = np.cos(th), np.sin(th)
        for (mx, my, mh), rng in zip(SONAR_MOUNTS, sonar):
            ox, oy = x + c * mx - s * my, y + s * mx + c * my
            pts = [px(ox, oy)]
            for a in np.linspace(-SONAR_BEAM_WIDTH / 2, SONAR_BEAM_WIDTH / 2, 7):
                pts.append(px(ox + rng * np.cos(th + mh + a), oy + rng * np.sin(th + mh + a)))
            pg.draw.polygon(surf, SONAR, pts, 1)
        pg.draw.circle(surf, ROBOT, px(x, y), max(2, int(RADIUS * scale)))
        pg.draw.line(surf, (255, 255, 255), px(x, y), px(x + RADIUS * c, y + RADIUS * s), 3)

        if self.mode == "human":
            if self.window is None:
                pg.display.init()
                self.window = pg.display.set_mode((w, h))
                pg.display.set_caption("facl-nav")
                self.clock = pg.time.Clock()
            pg.event.pump()
            self.window.blit(surf, (0, 0))
            pg.display.flip()
            self.clock.tick(self.fps)
            return None
        return np.ascontiguousarray(np.transpose(pg.surfarray.array3d(surf), (1, 0, 2)))

    def close(self) -> None:
        if self.window is not None:
            self.pygame.display.quit()
            self.window = None


def _rgb(colour: tuple[int, int, int]) -> tuple[float, float, float]:
    return (colour[0] / 255, colour[1] / 255, colour[2] / 255)


def frame_figure(env: Any, title: str = "") -> Any:
    """``env``'s ``rgb_array`` frame (an env made with ``render_mode="rgb_array"``, after
    ``reset``) on axes in metres, with the episode's start marked and a legend of the
    walls and obstacles, the robot and its heading, the sonar cones, the path, the start
    and the goal with its radius. Returns the matplotlib Figure."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    u = env.unwrapped
    frame = u.render()
    xmin, ymin, xmax, ymax = u.scenario.bounds
    # The map's longer side is 6.5 in; the legend and the labels get room beside it.
    side = 6.5 / max(xmax - xmin, ymax - ymin)
    map_w, map_h = (xmax - xmin) * side, (ymax - ymin) * side
    fig, ax = plt.subplots(figsize=(map_w + 3.6, max(map_h, 3.0) + 1.2), layout="compressed")
    ax.imshow(frame, extent=(xmin, xmax, ymin, ymax), origin="upper", interpolation="none")
    handles: list[Any] = [
        Patch(fc=_rgb(OBSTACLE), ec=_rgb(WALL), label="walls and obstacles"),
        Line2D([], [], ls="", marker="o", ms=10, mfc=_rgb(ROBOT), mec=_rgb(ROBOT),
               label="robot (white line: heading)"),
        Line2D([], [], color=_rgb(SONAR), lw=1, label="sonar cones (range read)"),
    ]  # fmt: skip
    if len(u.path) > 1:
        handles.append(Line2D([], [], color=_rgb(PATH), lw=2, label="path"))
    if u.path:
        sx, sy = u.path[0]
        ax.plot(sx, sy, "s", ms=8, mfc="none", mec="k", mew=1.5)
        handles.append(Line2D([], [], ls="", marker="s", ms=8, mfc="none", mec="k", mew=1.5,
                              label="start"))  # fmt: skip
    if u.goal is not None and u.task.uses_goal:
        handles.append(Line2D([], [], ls="", marker="o", ms=10, mfc="none", mec=_rgb(GOAL),
                              mew=2, label=f"goal (radius {u.task.goal_radius:g} m)"))  # fmt: skip
    ax.set_xlim(xmin, xmax)
    ax.set_ylim(ymin, ymax)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    if title:
        ax.set_title(title, fontsize=10)
    fig.legend(handles=handles, loc="outside right upper", fontsize=8, frameon=False)
    return fig


def save_frame_figure(env: Any, path: str | Path, title: str = "") -> Path:
    """Save :func:`frame_figure` as a PNG at ``path``; returns ``path``."""
    import matplotlib.pyplot as plt

    fig = frame_figure(env, title)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path
