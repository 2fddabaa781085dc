"""The agents: :class:`~facl_nav.agents.facl.FACL` (the paper's learner, with SB3's
``learn/predict/save/load``), the fuzzy systems (:mod:`~facl_nav.agents.fis`), the
Stable-Baselines3 baselines (:mod:`~facl_nav.agents.baselines`) and the hand-written rule
(:mod:`~facl_nav.agents.rule`).

``from facl_nav.agents import FACL`` works; the import of :mod:`facl_nav.agents.facl`
(numba) happens on first use, so that importing a light module of this package stays
light.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from facl_nav.agents.facl import FACL, FACLFileError, FACLParams

#: The names this package gives from :mod:`facl_nav.agents.facl`, imported on first use.
_FROM_FACL = ("FACL", "FACLParams", "FACLFileError")

__all__ = ["FACL", "FACLFileError", "FACLParams"]


def __getattr__(name: str) -> Any:
    if name in _FROM_FACL:
        from facl_nav.agents import facl

        return getattr(facl, name)
    raise AttributeError(f"module 'facl_nav.agents' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted({*globals(), *_FROM_FACL})
