"""facl-nav: Fuzzy Actor-Critic Learning navigation for the Pioneer P2-DX.

Importing the package registers the Gymnasium env ids (idempotently):

- ``facl_nav/GoalSeeking-v0``
- ``facl_nav/ObstacleAvoidance-v0``
- ``facl_nav/FusedNavigation-v0``
- ``facl_nav/P2OS-v0`` (a physical Pioneer, or the emulator, over P2OS)
"""

from __future__ import annotations

__version__ = "0.1.0"

from facl_nav.registration import register_envs

register_envs()

__all__ = ["__version__", "register_envs"]
