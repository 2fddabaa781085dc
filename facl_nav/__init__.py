"""facl-nav: Fuzzy Actor-Critic Learning navigation for the Pioneer P2-DX.

Importing the package registers the Gymnasium env ids (idempotently):

- ``facl_nav/GoalSeeking-v0``, ``facl_nav/ObstacleAvoidance-v0``,
  ``facl_nav/FusedNavigation-v0``: the paper's three behaviours with its rewards to the
  letter;
- ``facl_nav/GoalSeeking-v1``, ``facl_nav/ObstacleAvoidance-v1``,
  ``facl_nav/FusedNavigation-v1``: the same with the project's reading of the rewards
  (``version=1``; defaults in :data:`facl_nav.envs.task_config.VERSION_DEFAULTS`);
- ``facl_nav/P2OS-v0`` (a physical Pioneer, or the emulator, over P2OS): any behaviour and
  version, by ``task=``, ``version=`` or ``task_config=``.

``from facl_nav import FACL`` gives the agent (:class:`facl_nav.agents.facl.FACL`),
imported on first use: ``import facl_nav`` itself loads neither numba nor torch nor
Stable-Baselines3.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

__version__ = "0.1.0"

from facl_nav.registration import register_envs

if TYPE_CHECKING:
    from facl_nav.agents.facl import FACL

register_envs()

__all__ = ["FACL", "__version__", "register_envs"]


def __getattr__(name: str) -> Any:
    if name == "FACL":
        from facl_nav.agents.facl import FACL

        return FACL
    raise AttributeError(f"module 'facl_nav' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted({*globals(), "FACL"})
