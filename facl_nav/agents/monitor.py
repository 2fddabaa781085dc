"""An episode log in Stable-Baselines3's Monitor CSV format, without needing SB3.

The file starts with one ``#`` line holding JSON (``t_start``, ``env_id``), then a header
``r,l,t,is_success,collision`` and one row per finished episode: return, length (steps),
wall-clock seconds since the start, and the last step's ``is_success`` and ``collision``.
``stable_baselines3.common.monitor.load_results`` reads it (name it ``*monitor.csv``).
"""

from __future__ import annotations

import csv
import json
import time
from pathlib import Path
from typing import Any

import gymnasium as gym

#: Columns after the SB3 ones (r, l, t): copied from the last step's info.
INFO_KEYWORDS = ("is_success", "collision")


class EpisodeMonitor(gym.Wrapper):
    """Write one CSV row per finished episode to ``path`` (SB3 Monitor format)."""

    def __init__(self, env: gym.Env, path: str | Path) -> None:
        super().__init__(env)
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.t_start = time.time()
        self._file = open(self.path, "w", newline="")  # noqa: SIM115 - closed in close()
        spec = getattr(env, "spec", None)
        header = {"t_start": self.t_start, "env_id": getattr(spec, "id", None)}
        self._file.write("#" + json.dumps(header) + "\n")
        self._writer = csv.DictWriter(self._file, fieldnames=("r", "l", "t", *INFO_KEYWORDS))
        self._writer.writeheader()
        self._file.flush()
        self._return = 0.0
        self._length = 0
        #: The rows written so far, as dicts.
        self.rows: list[dict[str, Any]] = []

    def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
        self._return, self._length = 0.0, 0
        return self.env.reset(**kwargs)

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        self._return += float(reward)
        self._length += 1
        if terminated or truncated:
            row = {
                "r": round(self._return, 6),
                "l": self._length,
                "t": round(time.time() - self.t_start, 6),
                **{k: int(bool(info.get(k, False))) for k in INFO_KEYWORDS},
            }
            self._writer.writerow(row)
            self._file.flush()
            self.rows.append(row)
        return obs, reward, terminated, truncated, info

    def close(self) -> None:
        if not self._file.closed:
            self._file.close()
        super().close()


def read_monitor(path: str | Path) -> list[dict[str, float]]:
    """The rows of a monitor CSV as dicts of floats (the ``#`` line skipped)."""
    with open(path, newline="") as fh:
        first = fh.readline()
        if not first.startswith("#"):
            raise ValueError(f"{path} is not a Monitor CSV (no '#' header line)")
        return [{k: float(v) for k, v in row.items()} for row in csv.DictReader(fh)]
