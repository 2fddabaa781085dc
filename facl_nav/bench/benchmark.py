"""The benchmark as a Python call: plan the runs, execute them, write the outputs.

:func:`run_benchmark` is what ``facl-nav bench`` does after parsing its arguments::

    from facl_nav.bench.benchmark import run_benchmark
    outcome = run_benchmark(
        env_ids=["facl_nav/GoalSeeking-v0"], agents=["facl", "ppo", "dqn"], seeds=range(5),
        steps=20_000, eval_every=2_000, eval_episodes=10, out="bench_out",
    )
    outcome.summary["final"]["facl_nav/GoalSeeking-v0"]["facl"]["success_rate"]
"""

from __future__ import annotations

import time
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from facl_nav.bench import stats
from facl_nav.bench.plots import write_plots
from facl_nav.bench.report import render_markdown, summarize
from facl_nav.bench.runner import RunSpec
from facl_nav.bench.sweep import SweepResult, plan_runs, run_sweep, write_json_atomic


@dataclass
class BenchmarkOutcome:
    """The sweep's records and the summary written to ``out``."""

    specs: list[RunSpec]
    sweep: SweepResult
    summary: dict[str, Any]
    interrupted: bool = False


def write_outputs(
    out: Path,
    specs: Sequence[RunSpec],
    records: dict[str, dict[str, Any]],
    extra: dict[str, Any] | None = None,
    reps: int = stats.DEFAULT_REPS,
) -> dict[str, Any]:
    """Compute the summary of the records and write summary.json, the plots and report.md."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    summary = summarize(specs, records, reps=reps, extra=extra)
    plots = write_plots(summary, out) if summary["runs"]["ok"] else []
    summary["plots"] = [p.name for p in plots]
    write_json_atomic(out / "summary.json", summary)
    report = render_markdown(summary, plots)
    tmp = out / ".report.md.tmp"
    tmp.write_text(report, encoding="utf-8")
    tmp.replace(out / "report.md")
    return summary


def run_benchmark(
    env_ids: Sequence[str],
    agents: Sequence[str],
    seeds: Iterable[int] | Mapping[str, Iterable[int]],
    steps: int | Mapping[str, int],
    eval_every: int | None,
    eval_episodes: int,
    out: str | Path,
    scenario: str | None = None,
    backend: str = "local",
    workers: int = 1,
    ray_address: str | None = None,
    torch_threads: int = 1,
    bootstrap_reps: int = stats.DEFAULT_REPS,
    progress: bool = True,
    command: str | None = None,
    eval_points: int | None = None,
    final_episodes: int | None = None,
    eval_spacing: str = "linear",
) -> BenchmarkOutcome:
    """Run (or resume) the sweep and write its outputs; see :mod:`facl_nav.bench.sweep`.

    On KeyboardInterrupt the outputs are written for the runs finished so far and the
    outcome has ``interrupted=True``; the interrupted runs have no record and are executed
    by the next call with the same arguments. A stored record that is not reused (see
    :mod:`facl_nav.bench.records`) is run again with a warning; the summary's
    ``rejected_records`` maps its run id to the reason.

    ``seeds`` and ``steps`` are one value for every agent or a mapping agent -> value;
    ``eval_every`` or ``eval_points`` sets the evaluations (:func:`~facl_nav.bench.sweep.
    plan_runs`); ``final_episodes`` the episodes of the last one.
    """
    seeds = {a: list(v) for a, v in seeds.items()} if isinstance(seeds, Mapping) else list(seeds)
    specs = plan_runs(
        env_ids, agents, seeds, steps, eval_every, eval_episodes, scenario, torch_threads,
        final_episodes, eval_points, eval_spacing,
    )  # fmt: skip
    last = final_episodes or eval_episodes
    config = {
        "envs": list(env_ids),
        "agents": list(agents),
        "seeds": seeds,
        "steps": dict(steps) if isinstance(steps, Mapping) else steps,
        "eval_every": eval_every,  # None: --eval-points (the specs hold each agent's steps)
        "eval_points": eval_points,
        "eval_spacing": eval_spacing,
        "eval_episodes": eval_episodes,
        "final_episodes": last,
        "eval_seeds": f"{specs[0].eval_seed_base} .. {specs[0].eval_seed_base + last - 1}"
        if specs
        else None,
        "scenario": scenario,
        "backend": backend,
        "workers": workers,
        "torch_threads": torch_threads,
    }
    result = SweepResult()
    interrupted = False
    t0 = time.perf_counter()
    try:
        run_sweep(specs, Path(out), backend, workers, ray_address, progress, result)
    except KeyboardInterrupt:
        interrupted = True
    extra = {
        "command": command,
        "config": config,
        "sweep_wall_time_s": time.perf_counter() - t0,
        "interrupted": interrupted,
        "skipped_runs": len(result.skipped),
        "executed_runs": len(result.executed),
        "rejected_records": dict(result.rejected),
    }
    summary = write_outputs(Path(out), specs, result.records, extra=extra, reps=bootstrap_reps)
    return BenchmarkOutcome(specs, result, summary, interrupted)
