"""The families of generated maps: a name that stands for a new seeded map at every reset.

An env made with ``scenario=NAME`` for a name of :data:`MAP_FAMILIES` draws a new map of
that family at each reset, with its ``map_options``:

* ``"random"``: open rooms with convex and concave clutter
  (:func:`facl_nav.envs.scenarios.random_cluttered`), the maps of FusedNavigation and
  ObstacleAvoidance;
* ``"indoor"``: procedural floors of rooms, corridors and doors with furniture
  (:func:`facl_nav.envs.indoor.random_floor`), the maps of IndoorNavigation.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from facl_nav.envs.indoor import FLOOR_OPTIONS, check_floor_options, random_floor
from facl_nav.envs.scenarios import MAP_OPTIONS, Scenario, check_map_options, random_cluttered


@dataclass(frozen=True)
class MapFamily:
    """A generator of seeded maps and the check of its options."""

    name: str
    #: (generator, **options) -> a map with a start and a goal joined by a path.
    generate: Callable[..., Scenario]
    #: options (a mapping or None) -> the options as given, each checked (OptionError).
    check: Callable[[Mapping[str, Any] | None], dict[str, Any]]
    #: The option names the family takes.
    options: tuple[str, ...]
    description: str

    def draw(self, rng: np.random.Generator, options: Mapping[str, Any]) -> Scenario:
        """A new map of this family drawn with ``rng``."""
        return self.generate(rng, **options)


def _check_floor(options: Mapping[str, Any] | None) -> dict[str, Any]:
    check_floor_options(options, where="map_options[{!r}]")
    return dict(options or {})


MAP_FAMILIES: dict[str, MapFamily] = {
    "random": MapFamily(
        "random",
        random_cluttered,
        check_map_options,
        MAP_OPTIONS,
        "a seeded random cluttered map with convex and concave obstacles",
    ),
    "indoor": MapFamily(
        "indoor",
        random_floor,
        _check_floor,
        FLOOR_OPTIONS,
        "a seeded procedural indoor floor of rooms, corridors and doors with furniture",
    ),
}


def map_family(spec: Any) -> MapFamily | None:
    """The family a scenario argument names (``"random"``, ``"indoor"``), else None."""
    return MAP_FAMILIES.get(spec) if isinstance(spec, str) else None
