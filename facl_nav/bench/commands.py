"""The ``facl-nav bench`` subcommand.

Example (the three tasks, FACL against PPO and DQN, 5 seeds)::

    facl-nav bench --env all --agents facl,ppo,dqn --seeds 5 --steps 20000 \\
        --eval-every 2000 --eval-episodes 10 --out bench_out --workers 2

Running the same command again skips the runs already finished in ``--out``.
Exit code: 0 if every run finished, 1 if any run failed, 130 if interrupted, 2 for bad
arguments.
"""

from __future__ import annotations

import argparse
import shlex
import sys
from collections.abc import Callable

from facl_nav.bench.agents import AGENTS
from facl_nav.bench.backends import BACKENDS
from facl_nav.bench.metrics import METRICS

#: The env ids the benchmark accepts (``all`` selects every one).
BENCH_ENV_IDS = (
    "facl_nav/GoalSeeking-v0",
    "facl_nav/ObstacleAvoidance-v0",
    "facl_nav/FusedNavigation-v0",
)


def positive_int(text: str) -> int:
    """argparse type: an integer >= 1."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer (>= 1), got {value}")
    return value


def nonnegative_int(text: str) -> int:
    """argparse type: an integer >= 0."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer >= 0, got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"expected an integer >= 0, got {value}")
    return value


def _choice_list(allowed: tuple[str, ...], what: str, all_ok: bool) -> Callable[[str], list[str]]:
    def parse(text: str) -> list[str]:
        items = [t.strip() for t in text.split(",") if t.strip()]
        if all_ok and items == ["all"]:
            return list(allowed)
        if not items:
            raise argparse.ArgumentTypeError(f"expected a comma-separated list of {what}")
        bad = [t for t in items if t not in allowed]
        if bad:
            extra = " (or 'all')" if all_ok else ""
            raise argparse.ArgumentTypeError(
                f"unknown {what} {', '.join(map(repr, bad))}; allowed: {', '.join(allowed)}{extra}"
            )
        if len(set(items)) != len(items):
            raise argparse.ArgumentTypeError(f"{what} listed twice in {text!r}")
        return items

    return parse


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``bench`` to the ``facl-nav`` subcommands."""
    p = subparsers.add_parser(
        "bench",
        help="benchmark FACL against Stable-Baselines3 baselines, with statistics",
        description=(
            "Train every agent on every env with every seed (same env, seeds, env-step budget "
            "and held-out evaluation seeds for all), evaluate periodically with the "
            "deterministic policy, and write DIR/runs/*.json, DIR/summary.json, "
            "DIR/report.md and PNG plots. Re-running the same command resumes. "
            "Metrics: " + ", ".join(METRICS) + "."
        ),
    )
    p.add_argument(
        "--env",
        required=True,
        type=_choice_list(BENCH_ENV_IDS, "env id", all_ok=True),
        metavar="ID[,ID...]",
        help="env ids, comma-separated, or 'all'; allowed: " + ", ".join(BENCH_ENV_IDS),
    )
    p.add_argument(
        "--agents",
        default="facl,ppo,dqn",
        type=_choice_list(tuple(AGENTS), "agent", all_ok=False),
        metavar="A[,A...]",
        help="agents, comma-separated; allowed: "
        + ", ".join(AGENTS)
        + " (default facl,ppo,dqn). The probability of improvement compares facl (or, "
        "if it is not listed, the first agent) with each other agent",
    )
    p.add_argument(
        "--seeds", type=positive_int, default=5, help="number of training seeds (default 5)"
    )
    p.add_argument(
        "--seed-offset",
        type=nonnegative_int,
        default=0,
        help="first training seed; seeds are OFFSET .. OFFSET+N-1 (default 0)",
    )
    p.add_argument("--steps", type=positive_int, required=True, help="env-step budget per run")
    p.add_argument(
        "--eval-every",
        type=positive_int,
        required=True,
        help="env steps between evaluations (also evaluated at 0 and at the end)",
    )
    p.add_argument(
        "--eval-episodes",
        type=positive_int,
        default=10,
        help="evaluation episodes, one per held-out evaluation seed (default 10)",
    )
    p.add_argument("--out", required=True, metavar="DIR", help="output directory")
    p.add_argument(
        "--scenario",
        default=None,
        help="scenario kwarg of the training and evaluation envs: a scenario name or "
        "'random' (seeded random cluttered maps). Default: each env's own default (goal "
        "seeking: open field with a random start and goal per episode; avoidance and "
        "fusion: random maps)",
    )
    p.add_argument(
        "--workers", type=positive_int, default=1, help="runs executed in parallel (default 1)"
    )
    p.add_argument(
        "--backend",
        choices=BACKENDS,
        default="local",
        help="local: process pool; ray: Ray tasks (needs the 'ray' extra). Default local",
    )
    p.add_argument(
        "--ray-address",
        default=None,
        metavar="ADDR",
        help="join this Ray cluster (e.g. 'auto' or 'ray://host:10001') instead of starting "
        "a local instance; only with --backend ray",
    )
    p.add_argument(
        "--torch-threads",
        type=positive_int,
        default=1,
        help="torch intra-op threads per run, fixed and recorded (default 1)",
    )
    p.add_argument(
        "--bootstrap-reps",
        type=positive_int,
        default=2000,
        help="bootstrap resamples of each interval (default 2000)",
    )
    p.add_argument("--no-progress", action="store_true", help="do not show progress bars")
    p.set_defaults(func=run_bench, _bench_parser=p)


def canonical_command(args: argparse.Namespace) -> str:
    """The command line that reproduces these arguments (recorded in the report)."""
    parts = [
        "facl-nav", "bench",
        "--env", ",".join(args.env),
        "--agents", ",".join(args.agents),
        "--seeds", str(args.seeds),
        "--steps", str(args.steps),
        "--eval-every", str(args.eval_every),
        "--eval-episodes", str(args.eval_episodes),
        "--out", args.out,
    ]  # fmt: skip
    if args.seed_offset:
        parts += ["--seed-offset", str(args.seed_offset)]
    if args.scenario is not None:
        parts += ["--scenario", args.scenario]
    parts += ["--workers", str(args.workers), "--backend", args.backend]
    if args.ray_address:
        parts += ["--ray-address", args.ray_address]
    parts += ["--torch-threads", str(args.torch_threads)]
    if args.bootstrap_reps != 2000:
        parts += ["--bootstrap-reps", str(args.bootstrap_reps)]
    return " ".join(shlex.quote(p) for p in parts)


def run_bench(args: argparse.Namespace) -> int:
    """Run the ``bench`` subcommand; returns the exit code."""
    from facl_nav.bench.benchmark import run_benchmark

    parser: argparse.ArgumentParser = args._bench_parser
    if args.ray_address and args.backend != "ray":
        parser.error("--ray-address needs --backend ray")
    command = canonical_command(args)
    from facl_nav.bench.sweep import plan_runs

    try:
        plan_runs(args.env, args.agents, [0], args.steps, args.eval_every, 1)
    except ValueError as exc:
        parser.error(str(exc))
    outcome = run_benchmark(
        env_ids=args.env,
        agents=args.agents,
        seeds=range(args.seed_offset, args.seed_offset + args.seeds),
        steps=args.steps,
        eval_every=args.eval_every,
        eval_episodes=args.eval_episodes,
        out=args.out,
        scenario=args.scenario,
        backend=args.backend,
        workers=args.workers,
        ray_address=args.ray_address,
        torch_threads=args.torch_threads,
        bootstrap_reps=args.bootstrap_reps,
        progress=not args.no_progress,
        command=command,
    )
    runs = outcome.summary["runs"]
    print(
        f"{runs['ok']}/{runs['total']} runs finished "
        f"({len(outcome.sweep.skipped)} reused, {len(outcome.sweep.executed)} executed); "
        f"report: {args.out}/report.md"
    )
    for f in runs["failed"]:
        print(f"FAILED {f['run_id']}: {f['error_type']}: {f['error']}", file=sys.stderr)
    if outcome.interrupted:
        print(
            f"interrupted: finished runs are kept in {args.out}/runs; run the same command "
            "again to resume",
            file=sys.stderr,
        )
        return 130
    return 1 if runs["failed"] else 0
