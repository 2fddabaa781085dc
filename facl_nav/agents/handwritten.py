"""The hand-written agents, one table for ``facl-nav eval --agent`` and ``facl-nav bench``.

Each learns nothing and drives through SB3's ``predict`` shape; some read more than the
paper's observation, through a wrapper of the env (:attr:`Handwritten.wrap`):

* ``rule``: the reactive rule (:mod:`facl_nav.agents.rule`), the paper's observation only;
* ``bug2``: Lumelsky and Stepanov's Bug2 (:mod:`facl_nav.agents.bug2`) on the sonar groups
  and the odometry (the env's pose appended, :class:`facl_nav.envs.wrappers.PoseObservation`);
* ``rule+map``: the rule given a sonar occupancy map and a planner
  (:mod:`facl_nav.agents.mapper`: the pose and the 8 sonar ranges appended,
  ``PoseObservation(env, sonar=True)``);
* ``oracle``: A* on the true map inflated by the robot radius and a path follower
  (:mod:`facl_nav.agents.oracle`): the ceiling of a map family, not a competitor.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import gymnasium as gym


@dataclass(frozen=True)
class Handwritten:
    """Where a hand-written agent lives: ``module.cls(env)`` builds it, and
    ``module.wrap_env(env)``, if the module has one, gives the env it must drive."""

    name: str
    module: str
    cls: str
    summary: str

    def _module(self) -> Any:
        return importlib.import_module(self.module)

    def wrap(self, env: gym.Env) -> gym.Env:
        """The env as the agent must see it (the env itself when it reads no more than
        the task's observation)."""
        wrap_env: Callable[[gym.Env], gym.Env] | None = getattr(self._module(), "wrap_env", None)
        return env if wrap_env is None else wrap_env(env)

    def build(self, env: gym.Env) -> Any:
        """The agent for ``env``'s task."""
        return getattr(self._module(), self.cls)(env)

    def describe(self) -> dict[str, Any]:
        """The agent's constants (module-level names in capitals that are numbers), for a
        benchmark run's identity: a changed constant makes new runs."""
        module = self._module()
        return {
            name.lower(): value
            for name, value in sorted(vars(module).items())
            if name.isupper() and isinstance(value, (int, float)) and not isinstance(value, bool)
        }


HANDWRITTEN: dict[str, Handwritten] = {
    "rule": Handwritten(
        "rule",
        "facl_nav.agents.rule",
        "ReactiveRule",
        "the reactive rule: away from the nearer side near an obstacle, else at the goal",
    ),
    "bug2": Handwritten(
        "bug2",
        "facl_nav.agents.bug2",
        "Bug2",
        "Bug2 (Lumelsky and Stepanov): the start-goal line, wall following, sonar and odometry",
    ),
    "rule+map": Handwritten(
        "rule+map",
        "facl_nav.agents.mapper",
        "MappedRule",
        "the rule steered along a path planned on a sonar map built with odometry",
    ),
    "oracle": Handwritten(
        "oracle",
        "facl_nav.agents.oracle",
        "Oracle",
        "A* on the true map plus a path follower: the ceiling, not a competitor",
    ),
}


def get_handwritten(name: str) -> Handwritten:
    """The entry of a hand-written agent; ValueError naming the allowed ones otherwise."""
    try:
        return HANDWRITTEN[name]
    except KeyError:
        raise ValueError(
            f"unknown hand-written agent {name!r}; allowed: {', '.join(HANDWRITTEN)}"
        ) from None
