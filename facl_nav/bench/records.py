"""When a stored run record may stand for a run: the checks made before a record is reused.

A sweep reuses the record file ``DIR/runs/<run_id>.json`` of a run instead of executing the
run again only if :func:`record_problem` finds nothing wrong with it:

* the file parses whole as strict JSON: one object, nothing after it, no ``NaN`` or
  ``Infinity`` (the writer never writes them, so a file holding one was not written here);
* its ``run_id``, ``spec`` and ``identity`` are those of the run it stands for (a record
  copied from another run, or written under another configuration, is refused);
* its ``status`` is ``"ok"``;
* it holds, well formed, everything the report reads (:func:`content_problem`): the
  evaluations (``evals``, non-empty, at increasing env steps from 0, every metric of
  :data:`~facl_nav.evaluation.METRICS` a finite number or None), ``final`` (the last
  evaluation), ``env_steps``, ``train_wall_time_s``, ``agent_info`` and ``hardware``.

Anything else is run again; the sweep warns with a :class:`RecordWarning` saying why.
"""

from __future__ import annotations

import json
import math
import numbers
from pathlib import Path
from typing import Any

from facl_nav.bench.runner import RunSpec
from facl_nav.evaluation import METRICS


class RecordWarning(UserWarning):
    """A stored run record was not trusted: the run is executed again."""


class RecordFileError(ValueError):
    """A record file that does not parse whole as strict JSON."""


def _refuse_constant(name: str) -> Any:
    raise ValueError(f"{name} is not allowed in a run record")


def read_record_file(path: Path) -> Any:
    """The JSON value of a record file; :class:`RecordFileError` if it does not parse whole
    (truncated, trailing bytes, ``NaN``/``Infinity``, not UTF-8). OSError if unreadable."""
    raw = Path(path).read_bytes()
    try:
        return json.loads(raw.decode("utf-8"), parse_constant=_refuse_constant)
    except (UnicodeDecodeError, ValueError) as exc:
        raise RecordFileError(f"it does not parse as a JSON record ({exc})") from None


def json_default(value: Any) -> Any:
    """``json.dump``'s ``default`` for run records: numpy numbers and arrays as plain data."""
    import numpy as np

    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")


def plain(value: Any) -> Any:
    """``value`` as it reads back from a record file (tuples become lists, numpy numbers
    plain numbers): what a stored field is compared with."""
    return json.loads(json.dumps(value, default=json_default))


def _is_number(value: Any) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, bool) and math.isfinite(value)


def _is_count(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool) and value >= 0


def _differences(stored: dict[str, Any], expected: dict[str, Any]) -> str:
    keys = sorted(set(stored) | set(expected))
    diffs = [
        f"{k}={stored.get(k, '<missing>')!r} (this run: {expected.get(k, '<missing>')!r})"
        for k in keys
        if stored.get(k, "<missing>") != expected.get(k, "<missing>")
    ]
    return ", ".join(diffs[:4]) + (", ..." if len(diffs) > 4 else "")


def _stored_differs(
    record: dict[str, Any], key: str, expected: dict[str, Any], missing: str
) -> str | None:
    """``missing`` if ``record[key]`` is not an object, how it differs from ``expected``
    if it does, else None."""
    stored = record.get(key)
    if not isinstance(stored, dict):
        return missing
    if stored != expected:
        return f"its {key} differs: {_differences(stored, expected)}"
    return None


def _eval_problem(i: int, entry: Any) -> str | None:
    if not isinstance(entry, dict):
        return f"evals[{i}] is not an object"
    if not _is_count(entry.get("env_steps")):
        return f"evals[{i}] env_steps is {entry.get('env_steps')!r}, not a count"
    if not _is_number(entry.get("wall_time_s")) or entry["wall_time_s"] < 0:
        return f"evals[{i}] wall_time_s is {entry.get('wall_time_s')!r}, not a time >= 0"
    for metric in METRICS:
        if metric not in entry:
            return f"evals[{i}] has no {metric}"
        value = entry[metric]
        if value is not None and not _is_number(value):
            return f"evals[{i}] {metric} is {value!r}, not a finite number or null"
    return None


def content_problem(record: dict[str, Any]) -> str | None:
    """What is missing or malformed among the fields the report reads, or None."""
    evals = record.get("evals")
    if not isinstance(evals, list) or not evals:
        return "it has no evaluations (evals)"
    for i, entry in enumerate(evals):
        problem = _eval_problem(i, entry)
        if problem:
            return problem
    steps = [e["env_steps"] for e in evals]
    if steps[0] != 0 or any(b <= a for a, b in zip(steps, steps[1:])):
        return f"its evaluations are not at increasing env steps from 0: {steps}"
    if record.get("final") != evals[-1]:
        return "its final evaluation is not its last one (final != evals[-1])"
    if not _is_count(record.get("env_steps")) or record["env_steps"] != steps[-1]:
        return f"env_steps is {record.get('env_steps')!r}, not the last evaluation's {steps[-1]}"
    wall = record.get("train_wall_time_s")
    if not _is_number(wall) or wall < 0:
        return f"train_wall_time_s is {wall!r}, not a time >= 0"
    for key in ("agent_info", "hardware"):
        if not isinstance(record.get(key), dict):
            return f"{key} is {record.get(key)!r}, not an object"
    return None


def record_problem(record: Any, spec: RunSpec, check_identity: bool = True) -> str | None:
    """Why ``record`` may not stand for the finished run ``spec``, or None if it may.

    ``check_identity=False`` skips the comparison of ``identity`` (the agent's parameters
    and the record format), for records built by hand (the report's tests).
    """
    if not isinstance(record, dict):
        return f"it is a JSON {type(record).__name__}, not a run record object"
    if record.get("run_id") != spec.run_id:
        return f"its run_id is {record.get('run_id')!r}, not {spec.run_id!r} (another run's)"
    problem = _stored_differs(record, "spec", plain(spec.to_dict()), "it has no spec")
    if problem:
        return problem
    if check_identity:
        missing = "it has no identity (agent parameters, record version)"
        problem = _stored_differs(record, "identity", plain(spec.identity()), missing)
        if problem:
            return problem
    status = record.get("status")
    if status != "ok":
        err = record.get("error") if isinstance(record.get("error"), dict) else {}
        reason = f": {err.get('type', '?')}: {err.get('message', '')}" if err else ""
        return f"its status is {status!r}, not 'ok'{reason}"
    return content_problem(record)
