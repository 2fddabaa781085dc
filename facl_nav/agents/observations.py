"""The observation checks every facl-nav policy's ``predict`` shares (numpy only, so that a
hand-written agent loads without the FACL package and numba)."""

from __future__ import annotations

from typing import Any

import numpy as np


def observation_batch(observation: Any, dim: int) -> tuple[np.ndarray, bool]:
    """``(batch (n, dim) float64, whether one observation (dim,) was given)``, for the
    ``predict`` of every facl-nav policy; a wrong shape or a NaN is a ValueError."""
    obs = np.asarray(observation, dtype=np.float64)
    single = obs.ndim == 1
    batch = obs.reshape(1, -1) if single else obs
    if batch.ndim != 2 or batch.shape[1] != dim:
        raise ValueError(
            f"expected an observation of shape ({dim},) or (n, {dim}), got {obs.shape}"
        )
    if not np.all(np.isfinite(batch)):
        raise ValueError("the observation has a NaN or infinite entry")
    return batch, single
