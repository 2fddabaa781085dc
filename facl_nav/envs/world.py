"""The simulated body: a pymunk space with static walls and obstacles and a dynamic P2-DX.

The robot is a dynamic circle of :data:`~facl_nav.envs.pioneer.RADIUS` driven by
differential-drive velocity commands: before each physics step its velocity is set to the
commanded forward speed along its heading (less any part pointing into a current contact)
and its angular velocity to the commanded turn rate; the contact solver keeps it out of
walls. Sonars are cast from their mounts on the
map's own segment array (:mod:`facl_nav.envs.geometry`), a cone of rays per transducer.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pymunk

from facl_nav.envs import geometry
from facl_nav.envs.checks import finite_number, whole_number
from facl_nav.envs.pioneer import (
    MASS,
    RADIUS,
    SONAR_BEAM_WIDTH,
    SONAR_MAX_RANGE,
    SONAR_MIN_RANGE,
    SONAR_MOUNTS,
    SONAR_RAYS_PER_BEAM,
)
from facl_nav.envs.scenarios import Scenario
from facl_nav.envs.tasks import Reading

#: A robot closer than this to a wall (m, beyond its radius) is touching it: a collision.
CONTACT_TOLERANCE = 0.005
#: Physics substeps per control period.
SUBSTEPS = 1


class World:
    """A scenario's map with one simulated P2-DX in it.

    Args:
        scenario: the validated map.
        rays_per_beam: rays cast across each 30 degree sonar beam (1 = the axis only).
        sonar_noise_std: standard deviation (m) of Gaussian range noise (0 = none).
        sonar_dropout: probability that a sonar returns no echo (reads the max range).
    """

    def __init__(
        self,
        scenario: Scenario,
        rays_per_beam: int = SONAR_RAYS_PER_BEAM,
        sonar_noise_std: float = 0.0,
        sonar_dropout: float = 0.0,
    ) -> None:
        options = self.check_options(rays_per_beam, sonar_noise_std, sonar_dropout)
        self.scenario = scenario
        self.segments = scenario.segments
        self.sonar_noise_std = options["sonar_noise_std"]
        self.sonar_dropout = options["sonar_dropout"]
        n = options["rays_per_beam"]
        half = SONAR_BEAM_WIDTH / 2
        self.ray_offsets = np.linspace(-half, half, n) if n > 1 else np.zeros(1)
        self._build_space()

    @staticmethod
    def check_options(
        rays_per_beam: Any, sonar_noise_std: Any, sonar_dropout: Any
    ) -> dict[str, Any]:
        """The sonar options normalised (an int and two floats), or
        :class:`~facl_nav.envs.checks.OptionError` naming the bad one and what is allowed:
        ``rays_per_beam`` an integer >= 1, ``sonar_noise_std`` a finite number >= 0 (m),
        ``sonar_dropout`` a finite number in [0, 1]."""
        return {
            "rays_per_beam": whole_number(rays_per_beam, "rays_per_beam", low=1),
            "sonar_noise_std": finite_number(sonar_noise_std, "sonar_noise_std", low=0, unit="m"),
            "sonar_dropout": finite_number(
                sonar_dropout, "sonar_dropout", low=0, high=1, unit="a probability"
            ),
        }

    def _build_space(self) -> None:
        space = pymunk.Space()
        space.gravity = (0.0, 0.0)
        space.collision_slop = 0.001
        # Friction and elasticity combine as products: the robot's zeros make every contact
        # frictionless and inelastic, so the walls keep pymunk's defaults.
        static = space.static_body
        space.add(*(pymunk.Segment(static, (s[0], s[1]), (s[2], s[3]), 0.0)
                    for s in self.segments.tolist()))  # fmt: skip
        body = pymunk.Body(MASS, pymunk.moment_for_circle(MASS, 0.0, RADIUS))
        shape = pymunk.Circle(body, RADIUS)
        shape.friction = 0.0
        shape.elasticity = 0.0
        space.add(body, shape)
        self.space, self.body = space, body
        self._normals: list[tuple[float, float]] = []

    # pymunk objects are rebuilt on unpickling; the body's full state is carried over.
    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        del state["space"], state["body"]
        b = self.body
        state["_body_state"] = (tuple(b.position), b.angle, tuple(b.velocity), b.angular_velocity)
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        body_state = state.pop("_body_state")
        self.__dict__.update(state)
        self._build_space()
        pos, angle, vel, ang_vel = body_state
        self.body.position, self.body.angle = pos, angle
        self.body.velocity, self.body.angular_velocity = vel, ang_vel
        self.space.reindex_shapes_for_body(self.body)

    def set_pose(self, x: float, y: float, theta: float) -> None:
        """Place the robot at rest at (x, y) (m) with heading theta (rad)."""
        self.body.position = (float(x), float(y))
        self.body.angle = float(theta)
        self.body.velocity = (0.0, 0.0)
        self.body.angular_velocity = 0.0
        self.space.reindex_shapes_for_body(self.body)

    @property
    def pose(self) -> np.ndarray:
        """x (m), y (m), theta (rad, wrapped to (-pi, pi])."""
        b = self.body
        x, y = b.position
        a = b.angle
        return np.array([x, y, math.atan2(math.sin(a), math.cos(a))])

    def step(self, v: float, w: float, dt: float) -> None:
        """Drive at forward speed v (m/s) and turn rate w (rad/s, + CCW) for dt seconds.

        The wheels cannot push into what the robot touches: the part of the commanded
        velocity that points into a contact (pymunk's arbiters) is removed, so the robot
        stops at a wall or slides along it.
        """
        body = self.body
        h = dt / SUBSTEPS
        for _ in range(SUBSTEPS):
            a = body.angle
            vx, vy = v * math.cos(a), v * math.sin(a)
            self._normals.clear()
            body.each_arbiter(self._collect_normal)
            for nx, ny in self._normals:
                into = vx * nx + vy * ny
                if into > 0.0:
                    vx, vy = vx - into * nx, vy - into * ny
            body.velocity = (vx, vy)
            body.angular_velocity = w
            self.space.step(h)

    def _collect_normal(self, arbiter: pymunk.Arbiter) -> None:
        """Record the unit normal (world frame) pointing from the robot into a contact."""
        n = arbiter.normal
        if arbiter.shapes[0].body is not self.body:
            n = -n
        self._normals.append((n.x, n.y))

    def clearance(self) -> float:
        """Gap (m) between the robot's circle and the nearest wall or obstacle edge."""
        x, y = self.body.position
        return float(geometry.point_segments_distance(x, y, self.segments)) - RADIUS

    def in_collision(self) -> bool:
        """Is the robot touching a wall or an obstacle?"""
        return self.clearance() <= CONTACT_TOLERANCE

    def read_sonar(self, rng: np.random.Generator | None = None) -> np.ndarray:
        """The 8 sonar ranges (m), ring index 0..7, in [0.1, 5].

        Noise and dropouts are drawn from ``rng`` (required when either is enabled).
        """
        x, y = self.body.position
        ranges = geometry.sonar_ranges(
            x,
            y,
            self.body.angle,
            SONAR_MOUNTS,
            self.ray_offsets,
            self.segments,
            SONAR_MIN_RANGE,
            SONAR_MAX_RANGE,
        )
        if self.sonar_noise_std > 0 or self.sonar_dropout > 0:
            ranges = self._corrupt(ranges, rng)
        return ranges

    def _corrupt(self, ranges: np.ndarray, rng: np.random.Generator | None) -> np.ndarray:
        """Add the configured Gaussian noise and dropouts, drawn from ``rng``."""
        if rng is None:
            raise ValueError("sonar noise or dropout needs a random generator")
        if self.sonar_noise_std > 0:
            ranges = ranges + rng.normal(0.0, self.sonar_noise_std, size=ranges.shape)
        if self.sonar_dropout > 0:
            ranges[rng.random(ranges.shape) < self.sonar_dropout] = SONAR_MAX_RANGE
        return np.clip(ranges, SONAR_MIN_RANGE, SONAR_MAX_RANGE)

    def reading(self, rng: np.random.Generator | None = None) -> Reading:
        """Sonar, pose and collision flag, as the task consumes them (one kernel call)."""
        b = self.body
        x, y = b.position
        a = b.angle
        ranges, gap = geometry.sense(
            x, y, a, SONAR_MOUNTS, self.ray_offsets, self.segments,
            SONAR_MIN_RANGE, SONAR_MAX_RANGE,
        )  # fmt: skip
        if self.sonar_noise_std > 0 or self.sonar_dropout > 0:
            ranges = self._corrupt(ranges, rng)
        pose = np.array([x, y, math.atan2(math.sin(a), math.cos(a))])
        return Reading(ranges, pose, gap - RADIUS <= CONTACT_TOLERANCE)
