"""A sweep: the runs of a benchmark command, their files, resuming, and progress bars.

Layout of an output directory ``DIR``::

    DIR/runs/<run_id>.json   one record per run, written atomically when the run ends
    DIR/summary.json         statistics over the runs (see :mod:`facl_nav.bench.report`)
    DIR/report.md            the tables, with the PNG plots embedded
    DIR/*.png                the plots
    DIR/progress.json        runs done and the estimated time left, after each run

Progress: a bar of runs (with the estimated time left, :class:`TimeLeft`) and one of env
steps, and a line per finished run; ``progress.json`` holds the same for a sweep that runs
in the background.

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
import time
import warnings
from collections.abc import Iterable, Mapping, Sequence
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

#: A value for every agent, or one per agent (``{"ppo": 1_000_000, "dqn": 300_000}``).
PerAgent = int | Mapping[str, int]


def per_agent(value: Any, agents: Sequence[str], what: str) -> dict[str, Any]:
    """``value`` for each agent: a mapping must name every agent and no other."""
    if not isinstance(value, Mapping):
        return {agent: value for agent in agents}
    missing = [a for a in agents if a not in value]
    extra = [a for a in value if a not in agents]
    if missing or extra:
        parts = [f"no {what} for {', '.join(missing)}"] if missing else []
        parts += [f"{what} for agents not run: {', '.join(extra)}"] if extra else []
        raise ValueError(f"{'; '.join(parts)} (agents: {', '.join(agents)})")
    return {agent: value[agent] for agent in agents}


def eval_interval(steps: int, eval_every: int | None, eval_points: int | None) -> int:
    """Env steps between evaluations: ``eval_every``, or ``steps // eval_points`` (at least
    1) so that a run has ``eval_points`` evaluations after the one at step 0."""
    if (eval_every is None) == (eval_points is None):
        raise ValueError("give exactly one of eval_every and eval_points")
    if eval_every is not None:
        return eval_every
    if isinstance(eval_points, bool) or not isinstance(eval_points, int) or eval_points < 1:
        raise ValueError(f"eval_points must be a positive integer, got {eval_points!r}")
    return max(1, steps // eval_points)


def plan_runs(
    env_ids: Sequence[str],
    agents: Sequence[str],
    seeds: Iterable[int] | Mapping[str, Iterable[int]],
    steps: PerAgent,
    eval_every: int | None,
    eval_episodes: int,
    scenario: str | None = None,
    torch_threads: int = 1,
    final_episodes: int | None = None,
    eval_points: int | None = None,
    eval_spacing: str = "linear",
) -> list[RunSpec]:
    """Every (seed, env, agent) run, seed-major so that an early stop leaves balanced data.

    ``steps`` and ``seeds`` are one value for all agents or a mapping agent -> value (each
    agent its own budget, its own seeds). The evaluations are every ``eval_every`` env
    steps, or ``eval_points`` per run whatever its budget (see :func:`eval_interval`),
    evenly or (``eval_spacing="log"``, with ``eval_points`` only) geometrically spaced.

    Raises ValueError if a budget is not a multiple of the env copies an agent steps at
    once (PPO's 8, say): such a budget could not be met exactly, so agents would differ.
    """
    if eval_spacing == "log" and eval_points is None:
        raise ValueError("log-spaced evaluations need eval_points, not eval_every")
    budgets = per_agent(steps, agents, "budget")
    if not isinstance(seeds, Mapping):
        seeds = list(seeds)  # one iterator for every agent
    seed_lists = {a: [int(x) for x in v] for a, v in per_agent(seeds, agents, "seeds").items()}
    for env_id in env_ids:
        for agent in agents:
            multiple = get_agent(agent).step_multiple(env_id)
            budget = budgets[agent]
            if budget % multiple:
                raise ValueError(
                    f"--steps must be a multiple of {multiple}: {agent} steps {multiple} env "
                    f"copies at once on {env_id}, so it cannot stop exactly at {budget} steps "
                    f"(try {budget - budget % multiple or multiple})"
                )
    all_seeds = sorted({s for lst in seed_lists.values() for s in lst})
    return [
        RunSpec(
            env_id=env_id,
            agent=agent,
            seed=seed,
            steps=budgets[agent],
            eval_every=eval_interval(budgets[agent], eval_every, eval_points),
            eval_episodes=eval_episodes,
            scenario=scenario,
            torch_threads=torch_threads,
            final_episodes=final_episodes,
            eval_spacing=eval_spacing,
        )
        for seed in all_seeds
        for env_id in env_ids
        for agent in agents
        if seed in seed_lists[agent]
    ]


def format_duration(seconds: float | None) -> str:
    """``2h05m``, ``4m10s``, ``12s``; ``?`` for None."""
    if seconds is None:
        return "?"
    s = max(0, round(seconds))
    if s >= 3600:
        return f"{s // 3600}h{s % 3600 // 60:02d}m"
    return f"{s // 60}m{s % 60:02d}s" if s >= 60 else f"{s}s"


class TimeLeft:
    """Estimates a sweep's remaining wall time from the runs that finished in it.

    Each finished run gives its cost in seconds per env step of budget (``duration_s /
    steps``) for its (agent, env); a pending run costs its budget times that rate, or the
    agent's mean rate on other envs, or the mean of all rates. The estimate is the pending
    cost divided by the workers (runs in flight count whole: it errs long by up to one run
    per worker). None until a run has finished.
    """

    def __init__(self, specs: Sequence[RunSpec], workers: int) -> None:
        self.pending = {s.run_id: s for s in specs}
        self.workers = max(1, workers)
        self.rates: dict[tuple[str, str], list[float]] = {}

    def finished(self, spec: RunSpec, record: dict[str, Any]) -> None:
        self.pending.pop(spec.run_id, None)
        duration = record.get("duration_s")
        if record.get("status") == "ok" and isinstance(duration, (int, float)) and spec.steps:
            self.rates.setdefault((spec.agent, spec.env_id), []).append(duration / spec.steps)

    def _rate(self, spec: RunSpec) -> float | None:
        exact = self.rates.get((spec.agent, spec.env_id))
        if exact:
            return sum(exact) / len(exact)
        same_agent = [r for (a, _), v in self.rates.items() if a == spec.agent for r in v]
        every = [r for v in self.rates.values() for r in v]
        pool = same_agent or every
        return sum(pool) / len(pool) if pool else None

    def seconds(self) -> float | None:
        """Estimated seconds until every pending run has finished (None: no estimate yet)."""
        if not self.pending:
            return 0.0
        rates = [self._rate(s) for s in self.pending.values()]
        if any(r is None for r in rates):
            return None
        cost = sum(r * s.steps for r, s in zip(rates, self.pending.values(), strict=True))
        return cost / self.workers


#: The sweep's progress (runs done, estimated time left), rewritten after each run.
PROGRESS_FILE = "progress.json"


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
        total=sum(s.steps for s in todo if get_agent(s.agent).learns),  # the rule steps none
        desc="env steps",
        unit="step",
        unit_scale=True,
        disable=not progress,
        position=1,
    )
    if result.skipped and progress:
        tqdm.write(f"skipping {len(result.skipped)} finished run(s) found in {runs_dir(out)}")
    time_left = TimeLeft(todo, workers)
    total = len(specs)

    def on_result(spec: RunSpec, record: dict[str, Any]) -> None:
        write_json_atomic(runs_dir(out) / f"{spec.run_id}.json", record)
        result.records[spec.run_id] = record
        result.executed.append(spec.run_id)
        time_left.finished(spec, record)
        eta = time_left.seconds()
        done = len(result.skipped) + len(result.executed)
        write_json_atomic(
            out / PROGRESS_FILE,
            {
                "runs_done": done,
                "runs_total": total,
                "runs_executed": len(result.executed),
                "runs_reused": len(result.skipped),
                "last_run": spec.run_id,
                "eta_s": eta,
                "updated_at": time.time(),
            },
        )
        run_bar.set_postfix_str(f"time left ~{format_duration(eta)}", refresh=False)
        run_bar.update(1)
        if progress:
            tqdm.write(
                f"[{done}/{total}] {spec.agent} on {spec.env_id} seed {spec.seed}: "
                f"{record.get('status')} in {format_duration(record.get('duration_s'))}; "
                f"time left ~{format_duration(eta)}"
            )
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
