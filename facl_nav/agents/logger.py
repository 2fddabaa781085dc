"""FACL's training log: Stable-Baselines3's keys, to SB3's logger or to a small built-in one.

:meth:`FACL.learn <facl_nav.agents.facl.FACL.learn>` records, at the end of every
``log_interval``-th episode (SB3's off-policy convention), the keys of :data:`KEYS`:

=========================  =============================================================
``rollout/ep_rew_mean``    mean return of the last ``stats_window_size`` episodes
``rollout/ep_len_mean``    their mean length (steps)
``rollout/success_rate``   the share of them that ended with ``info["is_success"]``
``rollout/collision_rate`` the share of them that ended with ``info["collision"]``
``time/episodes``          episodes finished (not sent to TensorBoard, as in SB3)
``time/fps``               env steps per second of wall-clock time since ``learn`` began
``time/time_elapsed``      seconds since ``learn`` began (not sent to TensorBoard)
``time/total_timesteps``   :attr:`~facl_nav.agents.facl.FACL.num_timesteps` (idem)
``train/td_error``         mean absolute TD error (12) over the steps since the last dump
``train/critic_rate``      mean critic rate beta (13) over the rules
``train/rules_visited``    share of the rules that have elected an action at least once
=========================  =============================================================

The logger is any object with SB3's ``record(key, value, exclude=None)`` and
``dump(step)``: SB3's own :class:`stable_baselines3.common.logger.Logger` (stdout, CSV,
JSON, TensorBoard: ``agent.set_logger(stable_baselines3.common.logger.configure(folder,
["stdout", "csv", "tensorboard"]))``), or :class:`Logger` of this module, which needs no
SB3: :func:`configure` ``(folder, ["stdout", "csv"])`` writes ``folder/progress.csv`` in
SB3's CSV format (``pandas.read_csv`` reads it) and prints SB3's table.

Without :meth:`~facl_nav.agents.facl.FACL.set_logger`, ``learn`` makes one with
:func:`default_logger`, as SB3 does: TensorBoard (SB3's logger) when the agent has a
``tensorboard_log`` folder, the built-in stdout table when ``verbose >= 1``, else a logger
without outputs (then nothing is written, and ``learn`` skips its per-step statistics).
"""

from __future__ import annotations

import csv
import sys
from collections import defaultdict
from pathlib import Path
from typing import Any, TextIO

#: The keys FACL records (see the module docstring).
KEYS = (
    "rollout/ep_rew_mean",
    "rollout/ep_len_mean",
    "rollout/success_rate",
    "rollout/collision_rate",
    "time/episodes",
    "time/fps",
    "time/time_elapsed",
    "time/total_timesteps",
    "train/td_error",
    "train/critic_rate",
    "train/rules_visited",
)
#: The output formats the built-in logger writes.
FORMATS = ("stdout", "csv")
#: What to install for TensorBoard logging (SB3's writer and tensorboard).
TENSORBOARD_HINT = "pip install 'facl-nav[baselines,tensorboard]'"

Exclude = str | tuple[str, ...] | None


def _excluded(exclude: Exclude, fmt: str) -> bool:
    if exclude is None:
        return False
    return fmt in ((exclude,) if isinstance(exclude, str) else exclude)


class HumanOutputFormat:
    """SB3's stdout table: one ``| key | value |`` row per key, grouped by prefix."""

    name = "stdout"

    def __init__(self, stream: TextIO | None = None, max_length: int = 36) -> None:
        self.stream = stream
        self.max_length = max_length

    def write(self, values: dict[str, Any], excluded: dict[str, Exclude], step: int = 0) -> None:
        rows: list[tuple[str, str]] = []
        section = ""
        for key in sorted(values):
            if _excluded(excluded.get(key), "stdout") or _excluded(excluded.get(key), "log"):
                continue
            value = values[key]
            text = f"{value:<8.3g}" if isinstance(value, float) else str(value)
            head, _, tail = key.partition("/") if "/" in key else ("", "", key)
            if head and head != section:
                rows.append((head + "/", ""))
                section = head
            rows.append(((f"   {tail}" if head else key)[: self.max_length], text[:50]))
        if not rows:
            return
        wk = max(len(k) for k, _ in rows)
        wv = max(len(v) for _, v in rows)
        dashes = "-" * (wk + wv + 7)
        lines = [dashes] + [f"| {k:<{wk}} | {v:<{wv}} |" for k, v in rows] + [dashes]
        stream = self.stream if self.stream is not None else sys.stdout
        stream.write("\n".join(lines) + "\n")
        stream.flush()

    def close(self) -> None:
        """Nothing to close (the stream is not ours)."""


class CSVOutputFormat:
    """SB3's ``progress.csv``: a header of keys and one row per dump. A key first seen in
    a later dump widens the file (earlier rows get an empty cell), as SB3's writer does."""

    name = "csv"

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.keys: list[str] = []
        self.rows: list[dict[str, Any]] = []
        self.path.write_text("")

    def write(self, values: dict[str, Any], excluded: dict[str, Exclude], step: int = 0) -> None:
        row = {k: v for k, v in values.items() if not _excluded(excluded.get(k), "csv")}
        new = [k for k in row if k not in self.keys]
        self.keys.extend(new)
        self.rows.append(row)
        if new or len(self.rows) == 1:  # (re)write the whole file with the wider header
            with open(self.path, "w", newline="") as fh:
                writer = csv.DictWriter(fh, fieldnames=self.keys, restval="")
                writer.writeheader()
                writer.writerows(self.rows)
        else:
            with open(self.path, "a", newline="") as fh:
                csv.DictWriter(fh, fieldnames=self.keys, restval="").writerow(row)

    def close(self) -> None:
        """Nothing to close (the file is opened for each dump)."""


class Logger:
    """The recording API of SB3's ``Logger`` (``record``, ``record_mean``, ``dump``,
    ``get_dir``, ``close``, ``name_to_value``, ``output_formats``), without SB3.

    Args:
        folder: where the files go (None: no file formats).
        output_formats: the writers (:class:`HumanOutputFormat`, :class:`CSVOutputFormat`);
            empty: nothing is written (``FACL.learn`` then skips its per-step statistics).
    """

    def __init__(self, folder: str | Path | None, output_formats: list[Any]) -> None:
        self.dir = None if folder is None else str(folder)
        self.output_formats = list(output_formats)
        self.name_to_value: dict[str, Any] = {}
        self.name_to_excluded: dict[str, Exclude] = {}
        self._sums: dict[str, float] = defaultdict(float)
        self._counts: dict[str, int] = defaultdict(int)

    def record(self, key: str, value: Any, exclude: Exclude = None) -> None:
        """Set ``key`` to ``value`` until the next :meth:`dump`; ``exclude`` names formats
        (``"stdout"``, ``"csv"``, ``"tensorboard"``, ...) that skip the key."""
        self.name_to_value[key] = value
        self.name_to_excluded[key] = exclude

    def record_mean(self, key: str, value: float, exclude: Exclude = None) -> None:
        """Record the mean of every value given for ``key`` until the next :meth:`dump`."""
        self._sums[key] += float(value)
        self._counts[key] += 1
        self.record(key, self._sums[key] / self._counts[key], exclude)

    def dump(self, step: int = 0) -> None:
        """Write the recorded values to every output and forget them."""
        if self.name_to_value:
            for fmt in self.output_formats:
                fmt.write(self.name_to_value, self.name_to_excluded, step)
        self.name_to_value.clear()
        self.name_to_excluded.clear()
        self._sums.clear()
        self._counts.clear()

    def get_dir(self) -> str | None:
        """The folder of the file outputs (None without one)."""
        return self.dir

    def close(self) -> None:
        """Close every output."""
        for fmt in self.output_formats:
            fmt.close()


def configure(folder: str | Path | None = None, format_strings: list[str] | None = None) -> Logger:
    """A built-in :class:`Logger`, called as SB3's ``configure``: ``format_strings`` from
    :data:`FORMATS` (default ``["stdout", "csv"]`` with a folder, ``["stdout"]`` without);
    ``"csv"`` writes ``folder/progress.csv``. Other formats (``"tensorboard"``, ``"json"``,
    ``"log"``) are SB3's: a ValueError says to use ``stable_baselines3.common.logger.configure``.
    """
    if format_strings is None:
        format_strings = ["stdout", "csv"] if folder is not None else ["stdout"]
    formats: list[Any] = []
    for name in format_strings:
        if name == "stdout":
            formats.append(HumanOutputFormat())
        elif name == "csv":
            if folder is None:
                raise ValueError("the csv format needs a folder: configure(folder, ['csv'])")
            formats.append(CSVOutputFormat(Path(folder) / "progress.csv"))
        elif name != "":
            raise ValueError(
                f"the built-in logger writes {', '.join(FORMATS)}, not {name!r}; for"
                f" {name!r} use stable_baselines3.common.logger.configure (then"
                " FACL.set_logger)"
            )
    return Logger(folder, formats)


def default_logger(
    verbose: int, tensorboard_log: str | Path | None, tb_log_name: str, reset_num_timesteps: bool
) -> Any:
    """The logger ``FACL.learn`` makes when none was set (SB3's rule, see the module):
    with ``tensorboard_log``, SB3's ``configure_logger`` (folder
    ``tensorboard_log/<tb_log_name>_<run>``; needs SB3 and tensorboard, else ImportError
    naming them); else the built-in stdout table if ``verbose >= 1``, or no output."""
    if tensorboard_log is not None:
        try:
            from stable_baselines3.common.utils import configure_logger
        except ImportError as exc:
            raise ImportError(
                f"tensorboard_log needs Stable-Baselines3 and tensorboard: {TENSORBOARD_HINT}"
            ) from exc
        try:
            return configure_logger(verbose, str(tensorboard_log), tb_log_name, reset_num_timesteps)
        except ImportError as exc:
            raise ImportError(
                f"tensorboard_log needs tensorboard: pip install 'facl-nav[tensorboard]' ({exc})"
            ) from exc
    return configure(None, ["stdout"] if verbose >= 1 else [])


def writes_anything(logger: Any) -> bool:
    """Does ``logger`` have outputs? (An SB3 or built-in logger without any writes nothing;
    a logger of another kind is assumed to write.)"""
    formats = getattr(logger, "output_formats", None)
    return formats is None or len(formats) > 0
