"""FACL against PPO and DQN where the baselines have converged (issue 8): run it, record it.

Two steps (the first takes hours; it resumes where it stopped)::

    python benchmarks/bench_converged.py run [--only v1|v0] [--out benchmarks/results/converged]
    python benchmarks/bench_converged.py record [--out benchmarks/results/converged]

``run`` executes :data:`COMMANDS` one after the other (``v1`` first: the project's rewards,
then ``v0``, the paper's), each a ``facl-nav bench`` sweep into ``OUT/<version>``. A killed
sweep loses only the runs in flight: running the same step again reuses every finished
run (``OUT/<version>/runs/*.json``) and shows the estimated time left
(``OUT/<version>/progress.json`` too). Each call appends a chunk to ``OUT/recording.json``:
the exact command, the commit, the hardware, when it started and ended and how many runs
it executed, so that a recording spread over several sessions says what ran where.

``record`` writes the time-to-competence tables of both versions at the top of
``benchmarks/RESULTS.md`` (between the ``converged`` markers) and the full reports next to
the runs (``OUT/<version>/report.md``, plots in ``OUT/<version>/``), rebuilt from the run
records on disk, so that a recording still under way gives a partial report.

Budgets (issue 8): PPO and FACL 1,000,000 env steps, DQN 300,000 (A2C and SAC are left
out: the budget of the machine, planned at about 4 hours of its 2 cores, goes to the agents
the project compares; ``record`` writes what the recording cost, in core-hours). The
rule is evaluated once (it learns nothing). 20 evaluations per run, log-spaced from
budget/100 to the budget, of 20 held-out episodes (seeds 100000-100019), the last one of 50
(100000-100049). Seeds: on v1, FACL and the rule 10, PPO and DQN 5; on
v0, FACL and the rule 5, PPO and DQN 3. One worker per run (2 at a time on the 2 cores),
one torch thread per run. Wall time is training time only, measured in the run's process
(``time.perf_counter``, the evaluations subtracted).
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
RESULTS = HERE / "RESULTS.md"
DEFAULT_OUT = HERE / "results" / "converged"
START = "<!-- converged:start (written by benchmarks/bench_converged.py record) -->"
END = "<!-- converged:end -->"

_COMMON = (
    "--agents facl,rule,ppo,dqn --steps 1000000,dqn=300000 --eval-points 20 "
    "--eval-spacing log --eval-episodes 20 --final-episodes 50 --workers 2 --torch-threads 1"
)
#: version -> the recorded ``facl-nav bench`` command; ``{out}`` is replaced by ``--out``.
COMMANDS: dict[str, str] = {
    "v1": f"facl-nav bench --env all-v1 --seeds 10,ppo=5,dqn=5 {_COMMON} --out {{out}}/v1",
    "v0": f"facl-nav bench --env all-v0 --seeds 5,ppo=3,dqn=3 {_COMMON} --out {{out}}/v0",
}


#: What RESULTS.md says of the method, above the tables.
METHOD = """\
Budgets: PPO and FACL 1,000,000 env steps, DQN 300,000 (A2C and SAC left out, for the
machine's budget). 20 evaluations per run, log-spaced from budget/100 to the budget, of 20
held-out episodes (seeds 100000-100019), the last of 50 (100000-100049): the same maps for
every agent. Seeds: on v1, FACL and the rule 10, PPO and DQN 5; on v0, 5 and 3. The rule
learns nothing and is evaluated once. One run per worker, two at a time on the 2 cores, one
torch thread per run. Wall time is training time only, measured in the run's process
(`time.perf_counter`, the evaluations subtracted); the machine was shared with other work
during the recording, so wall times are upper bounds. Runs go seed by seed (seed 0 of
every agent and env first), so a partial recording compares the agents on the same seeds.
On avoidance "success" is an episode without a collision, which an untrained policy that
turns on the spot already achieves: its time to competence is 0 for every agent."""


def _recording_log(out: Path) -> list[dict]:
    path = out / "recording.json"
    return json.loads(path.read_text(encoding="utf-8")) if path.exists() else []


def run(out: Path, versions: list[str]) -> int:
    """Execute (or resume) the sweeps of ``versions``; log each chunk in recording.json."""
    from facl_nav.bench.runner import hardware_info
    from facl_nav.bench.sweep import write_json_atomic
    from facl_nav.cli import main

    out.mkdir(parents=True, exist_ok=True)
    code = 0
    for version in versions:
        command = COMMANDS[version].format(out=out)
        runs = out / version / "runs"
        before = len(list(runs.glob("*.json"))) if runs.exists() else 0
        chunk = {
            "version": version,
            "command": command,
            "hardware": hardware_info(),
            "started_at": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        }
        print(f"{version}: {command}", flush=True)
        try:
            code = main(shlex.split(command)[1:])
        finally:
            chunk["finished_at"] = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
            chunk["runs_written"] = len(list(runs.glob("*.json"))) - before
            chunk["exit_code"] = code
            write_json_atomic(out / "recording.json", [*_recording_log(out), chunk])
        if code not in (0, 1):  # interrupted: stop here, the next call resumes
            return code
    return code


def summarize_runs(out: Path, version: str) -> tuple[dict | None, list[dict]]:
    """Write ``OUT/<version>``'s summary.json, report.md and plots from the run records
    on disk (finished or not: a partial sweep gives a partial summary); the summary (None
    if no run) and the records it was built from."""
    from facl_nav.bench.benchmark import write_outputs
    from facl_nav.bench.commands import budgets_and_seeds
    from facl_nav.bench.sweep import load_records, plan_runs
    from facl_nav.cli import build_parser

    command = COMMANDS[version].format(out=out)
    args = build_parser().parse_args(shlex.split(command)[1:])
    steps, seeds = budgets_and_seeds(args)
    specs = plan_runs(
        args.env, args.agents, seeds, steps, None, args.eval_episodes,
        torch_threads=args.torch_threads, final_episodes=args.final_episodes,
        eval_points=args.eval_points, eval_spacing=args.eval_spacing,
    )  # fmt: skip
    records, _ = load_records(out / version, specs)
    if not records:
        return None, []
    config = {"envs": args.env, "agents": args.agents, "seeds": seeds, "steps": steps,
              "eval_points": args.eval_points, "eval_spacing": args.eval_spacing,
              "eval_episodes": args.eval_episodes, "final_episodes": args.final_episodes,
              "workers": args.workers, "torch_threads": args.torch_threads}  # fmt: skip
    extra = {"command": command.replace(str(out), "benchmarks/results/converged"),
             "config": config}  # fmt: skip
    return write_outputs(out / version, specs, records, extra=extra), list(records.values())


def record(out: Path) -> None:
    """The competence tables of every recorded version at the top of RESULTS.md."""
    from facl_nav.bench.report import competence_markdown

    parts = [START, "## Time to competence: FACL, the rule, PPO and DQN at convergence", ""]
    parts.append(
        "From `python benchmarks/bench_converged.py run` (the commands, budgets and seeds are "
        "in its docstring and below; full reports with curves against env steps and wall "
        "time: `benchmarks/results/converged/<version>/report.md`)."
    )
    parts += ["", METHOD]
    for version in COMMANDS:
        summary_path = out / version / "summary.json"
        records: list[dict] = []
        if (out / version / "runs").exists():  # rebuilt from the runs, finished or not
            summary, records = summarize_runs(out, version)
        elif summary_path.exists():
            summary = json.loads(summary_path.read_text(encoding="utf-8"))
        else:
            summary = None
        if summary is None:
            parts += ["", f"### {version}: not recorded yet"]
            continue
        runs = summary["runs"]
        cost = recording_cost(records)
        parts += [
            "",
            f"### {version} ({runs['ok']} of {runs['total']} runs"
            + ("; the recording is under way)" if runs["ok"] < runs["total"] else ")"),
            "",
            f"`{summary.get('command')}`",
            "",
            "\n".join(competence_markdown(summary, heading="####")).strip(),
            "",
            f"Report and plots: [results/converged/{version}/report.md]"
            f"(results/converged/{version}/report.md).",
        ]
        if cost:
            parts += [
                "",
                "Cost of the recording (each run's duration, training and evaluations, "
                f"summed): {sum(cost.values()) / 3600:.1f} core-hours; "
                + ", ".join(f"{agent} {sec / 3600:.2f}" for agent, sec in cost.items())
                + ".",
            ]
    chunks = _recording_log(out)
    if chunks:
        commits = sorted({c["hardware"].get("facl_nav_commit") or "?" for c in chunks})
        cpu = chunks[-1]["hardware"].get("processor", "?")
        n_cpu = chunks[-1]["hardware"].get("cpu_count", "?")
        parts += [
            "",
            f"Recorded in {len(chunks)} chunk(s) (`{out.name}/recording.json`), commit(s) "
            f"{', '.join(f'`{c[:10]}`' for c in commits)}, on {cpu} ({n_cpu} cores).",
        ]
    section = "\n".join([*parts, END])
    text = RESULTS.read_text(encoding="utf-8")
    RESULTS.write_text(place_at_top(text, section), encoding="utf-8")
    print(f"wrote the converged section of {RESULTS}")


def recording_cost(records: list[dict]) -> dict[str, float]:
    """Seconds of one core per agent, the ``duration_s`` of the run records summed, most
    expensive first."""
    cost: dict[str, float] = {}
    for record in records:
        agent = record["spec"]["agent"]
        cost[agent] = cost.get(agent, 0.0) + float(record.get("duration_s") or 0.0)
    return dict(sorted(cost.items(), key=lambda item: -item[1]))


def place_at_top(text: str, section: str) -> str:
    """``text`` with its converged section replaced by ``section`` where it stands (the
    notes after it stay after it), or, without one, ``section`` put after the first
    heading and its opening paragraph."""
    if START in text and END in text:
        start, end = text.index(START), text.index(END) + len(END)
        return text[:start] + section + text[end:]
    head, sep, rest = text.partition("\n## ")
    return head.rstrip("\n") + "\n\n" + section + "\n" + (sep + rest if sep else "\n")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("step", choices=("run", "record"))
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, help="sweep output directory")
    parser.add_argument("--only", choices=tuple(COMMANDS), default=None, help="one version")
    args = parser.parse_args(argv)
    if args.step == "run":
        return run(args.out, [args.only] if args.only else list(COMMANDS))
    record(args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
