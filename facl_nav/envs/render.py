"""Drawing of the env: walls, obstacles, the robot, its sonar cones, the goal and the path.

``rgb_array`` draws on an off-screen pygame Surface and never touches ``pygame.display``;
``human`` opens a window. pygame is imported lazily (the ``render`` extra).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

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
