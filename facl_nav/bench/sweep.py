"""A sweep: the runs of a benchmark command, their files, resuming, and progress bars.

Layout of an output directory ``DIR``::

    DIR/runs/<run_id>.json   one record per run, written atomically when the run ends
    DIR/summary.json         statistics over the runs (see :mod:`facl_nav.bench.report`)
    DIR/report.md            the tables, with the PNG plots embedded
    DIR/*.png                the plots

Resuming: a run whose record file passes :func:`facl_nav.bench.records.record_problem`
(it parses whole, its run id, spec and identity are this run's, its status is ``"ok"``,
and it holds well formed everything the report reads) is skipped and its record reused. A
run with no record (never started, or interrupted) is executed; a run whose record fails a
check (an error record, a record copied from another run, a truncated or hand-edited file)
is executed again with a :class:`~facl_nav.bench.records.RecordWarning` saying why, and
:attr:`SweepResult.rejected` keeps the reason. The run id hashes the whole spec and the
agent's hyperparameters, so changing the budget or the table makes new runs instead of
reusing stale ones.
"""

from __future__ import annotations

import json
import os
import tempfile
import warnings
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from tqdm.auto import tqdm

from facl_nav.bench.agents import get_agent
from facl_nav.bench.backends import BACKENDS, run_local, run_ray
from facl_nav.bench.records import (
    RecordFileError,
    RecordWarning,
    json_default,
    read_record_file,
    record_problem,
)
from facl_nav.bench.runner import RunSpec


def plan_runs(
    env_ids: Sequence[str],
    agents: Sequence[str],
    seeds: Iterable[int],
    steps: int,
    eval_every: int,
    eval_episodes: int,
    scenario: str | None = None,
    torch_threads: int = 1,
) -> list[RunSpec]:
    """Every (seed, env, agent) run, seed-major so that an early stop leaves balanced data.

    Raises ValueError if ``steps`` is not a multiple of the env copies an agent steps at
    once (PPO's 8, say): such a budget could not be met exactly, so agents would differ.
    """
    for env_id in env_ids:
        for agent in agents:
            multiple = get_agent(agent).step_multiple(env_id)
            if steps % multiple:
                raise ValueError(
                    f"--steps must be a multiple of {multiple}: {agent} steps {multiple} env "
                    f"copies at once on {env_id}, so it cannot stop exactly at {steps} steps "
                    f"(try {steps - steps % multiple or multiple})"
                )
    return [
        RunSpec(
            env_id=env_id,
            agent=agent,
            seed=int(seed),
            steps=steps,
            eval_every=eval_every,
            eval_episodes=eval_episodes,
            scenario=scenario,
            torch_threads=torch_threads,
        )
        for seed in seeds
        for env_id in env_ids
        for agent in agents
    ]


def runs_dir(out: Path) -> Path:
    """``out/runs``."""
    return Path(out) / "runs"


def write_json_atomic(path: Path, data: Any) -> None:
    """Write JSON so that ``path`` holds either the old content or the complete new one."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        os.fchmod(fd, 0o644)  # mkstemp makes 0600; records are meant to be shared
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            json.dump(data, fh, indent=1, allow_nan=False, default=json_default)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def load_record(path: Path) -> dict[str, Any] | None:
    """A record file's JSON object, or None if the file is missing, unreadable, does not
    parse whole (:func:`~facl_nav.bench.records.read_record_file`) or is not an object.
    Nothing is checked against a run: see :func:`stored_record`."""
    try:
        record = read_record_file(path)
    except (OSError, RecordFileError):
        return None
    return record if isinstance(record, dict) else None


def stored_record(out: Path, spec: RunSpec) -> tuple[dict[str, Any] | None, str | None]:
    """The finished record of ``spec`` in ``out/runs`` if it may be reused, and otherwise
    why not: ``(record, None)``, ``(None, reason)``, or ``(None, None)`` with no file."""
    path = runs_dir(out) / f"{spec.run_id}.json"
    try:
        record = read_record_file(path)
    except FileNotFoundError:
        return None, None
    except (OSError, RecordFileError) as exc:
        return None, str(exc)
    problem = record_problem(record, spec)
    return (record, None) if problem is None else (None, problem)


def load_records(
    out: Path, specs: Sequence[RunSpec]
) -> tuple[dict[str, dict[str, Any]], dict[str, str]]:
    """The reusable records in ``out/runs`` for these specs by run id, and the reason each
    other record file present was refused, by run id."""
    found: dict[str, dict[str, Any]] = {}
    refused: dict[str, str] = {}
    for spec in specs:
        record, problem = stored_record(out, spec)
        if record is not None:
            found[spec.run_id] = record
        elif problem is not None:
            refused[spec.run_id] = problem
    return found, refused


@dataclass
class SweepResult:
    """What a sweep did: all records of its specs and which runs it skipped or executed."""

    records: dict[str, dict[str, Any]] = field(default_factory=dict)
    skipped: list[str] = field(default_factory=list)
    executed: list[str] = field(default_factory=list)
    #: run id -> why its stored record was not reused (the run was executed again).
    rejected: dict[str, str] = field(default_factory=dict)

    @property
    def failed(self) -> list[str]:
        """Run ids whose record is an error."""
        return [rid for rid, rec in self.records.items() if rec.get("status") != "ok"]


def run_sweep(
    specs: Sequence[RunSpec],
    out: Path,
    backend: str = "local",
    workers: int = 1,
    ray_address: str | None = None,
    progress: bool = True,
    result: SweepResult | None = None,
) -> SweepResult:
    """Execute the specs that have no finished record in ``out/runs``; write each record.

    ``result`` (optional) is filled in as runs end, so that a caller that catches
    KeyboardInterrupt still knows what finished. Raises ValueError for a bad backend.
    """
    if backend not in BACKENDS:
        raise ValueError(f"unknown backend {backend!r}; allowed: {', '.join(BACKENDS)}")
    out = Path(out)
    runs_dir(out).mkdir(parents=True, exist_ok=True)
    result = result if result is not None else SweepResult()
    existing, refused = load_records(out, specs)
    todo = []
    for spec in specs:
        rec = existing.get(spec.run_id)
        if rec is not None:
            result.records[spec.run_id] = rec
            result.skipped.append(spec.run_id)
        else:
            todo.append(spec)
            if spec.run_id in refused:
                result.rejected[spec.run_id] = refused[spec.run_id]
                warnings.warn(
                    RecordWarning(
                        f"run {spec.run_id}: its stored record is not reused, "
                        f"{refused[spec.run_id]}; running it again"
                    ),
                    stacklevel=2,
                )

    run_bar = tqdm(total=len(todo), desc="runs", unit="run", disable=not progress, position=0)
    step_bar = tqdm(
        total=sum(s.steps for s in todo),
        desc="env steps",
        unit="step",
        unit_scale=True,
        disable=not progress,
        position=1,
    )
    if result.skipped and progress:
        tqdm.write(f"skipping {len(result.skipped)} finished run(s) found in {runs_dir(out)}")

    def on_result(spec: RunSpec, record: dict[str, Any]) -> None:
        write_json_atomic(runs_dir(out) / f"{spec.run_id}.json", record)
        result.records[spec.run_id] = record
        result.executed.append(spec.run_id)
        run_bar.update(1)
        if record.get("status") != "ok":
            err = record.get("error") or {}
            tqdm.write(
                f"run {spec.run_id} FAILED: {err.get('type', '?')}: {err.get('message', '')}"
            )

    def on_progress(n: int) -> None:
        step_bar.update(n)

    try:
        if backend == "ray":
            run_ray(todo, workers, on_result, on_progress, address=ray_address)
        else:
            run_local(todo, workers, on_result, on_progress)
    finally:
        step_bar.close()
        run_bar.close()
    return result
