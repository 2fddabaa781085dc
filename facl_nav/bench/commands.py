"""The ``facl-nav bench`` subcommand.

Example (the three behaviours, FACL against PPO and DQN, 5 seeds)::

    facl-nav bench --env all --agents facl,ppo,dqn --seeds 5 --steps 20000 \\
        --eval-every 2000 --eval-episodes 10 --out bench_out --workers 2

``--env`` takes any simulated facl-nav behaviour id of any reward version
(:data:`BENCH_ENV_IDS`: ``facl_nav/GoalSeeking-v0`` ... ``facl_nav/FusedNavigation-v1``,
``facl_nav/IndoorNavigation-v1``, and the fusion's v2 ids ``facl_nav/FusedNavigation-v2``
and ``facl_nav/IndoorNavigation-v2``), comma-separated, and these groups
(:data:`ENV_GROUPS`), which may be combined:

* ``all``: every behaviour at the latest version all three have (today v1, the project's
  reading of the rewards, ``facl_nav/GoalSeeking-v1,facl_nav/ObstacleAvoidance-v1,
  facl_nav/FusedNavigation-v1``);
* ``all-v0``: version 0 of each, the paper's rewards (what ``all`` meant before the v1 ids
  existed; use it to resume or repeat an earlier ``--env all`` benchmark);
* ``all-v1``: version 1 of each (``all-v0,all-v1`` is all six); ``all-v2``: the fusion's
  version 2 (FusedNavigation-v2, the only behaviour with one).

The indoor floors (IndoorNavigation) are in no group: name them.

The report's command line records the ids a group stood for, so it always reproduces.

Budgets and seeds may differ per agent (``--steps 1000000,dqn=300000``, ``--seeds
10,ppo=5,dqn=5``), and evaluations may be a number per run (``--eval-points 20``), evenly or
log-spaced (``--eval-spacing log``), the last one longer (``--final-episodes 50``); the
guide is docs/benchmark.md.

Running the same command again skips the runs already finished in ``--out``.
Exit code: 0 if every run finished, 1 if any run failed, 130 if interrupted, 2 for bad
arguments.
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
from collections.abc import Callable

from facl_nav.bench.agents import AGENTS
from facl_nav.bench.backends import BACKENDS
from facl_nav.bench.runner import EVAL_SPACINGS
from facl_nav.cli_types import int_at_least, scenario_arg, scenario_text
from facl_nav.evaluation import METRICS
from facl_nav.registration import ENV_SPECS


def _behaviour_ids() -> dict[str, tuple[str, int]]:
    """Simulated behaviour ids of the registration table -> (task name, reward version).

    ``facl_nav/P2OS-v0`` is left out: it drives a robot (or the emulator) and takes its
    behaviour at ``gym.make``.
    """
    return {
        env_id: (kwargs["task"], int(kwargs.get("version", 0)))
        for env_id, (entry_point, _, kwargs) in ENV_SPECS.items()
        if entry_point.startswith("facl_nav.envs.") and "task" in kwargs
    }


_BEHAVIOURS = _behaviour_ids()
#: The env ids the benchmark accepts: every behaviour, every version, in registration order.
BENCH_ENV_IDS: tuple[str, ...] = tuple(_BEHAVIOURS)


def _env_groups() -> dict[str, tuple[str, ...]]:
    """``all`` (every behaviour at the latest version they all have: v1) and ``all-vN``
    for each version N, each behaviour on its own maps: an id on another map family
    (IndoorNavigation) is named alone, and so is a version only the fusion has (v2)."""
    own_maps = {
        env_id: tv for env_id, tv in _BEHAVIOURS.items() if "scenario" not in ENV_SPECS[env_id][2]
    }
    tasks = set(task for task, _ in own_maps.values())
    versions = sorted({version for _, version in own_maps.values()})
    common = max(v for v in versions if {t for t, w in own_maps.values() if w == v} == tasks)
    groups = {"all": tuple(env_id for env_id, (_, v) in own_maps.items() if v == common)}
    for version in versions:
        groups[f"all-v{version}"] = tuple(
            env_id for env_id, (_, v) in own_maps.items() if v == version
        )
    return groups


#: Names that stand for several env ids in ``--env`` (see the module docstring).
ENV_GROUPS: dict[str, tuple[str, ...]] = _env_groups()


def positive_int(text: str) -> int:
    """argparse type: an integer >= 1."""
    return int_at_least(text, 1, "a positive integer", "a positive integer (>= 1)")


def nonnegative_int(text: str) -> int:
    """argparse type: an integer >= 0."""
    return int_at_least(text, 0, "an integer >= 0")


#: The key of a per-agent value that stands for every agent not named.
ANY_AGENT = "*"


def per_agent_int(text: str) -> dict[str, int]:
    """argparse type: a positive integer for every agent (``1000000``), one per agent
    (``facl=1000000,dqn=300000``) or both (``1000000,dqn=300000``: DQN 300,000, every other
    agent 1,000,000). Returns agent -> value, :data:`ANY_AGENT` for the bare number."""
    out: dict[str, int] = {}
    for item in (t.strip() for t in text.split(",")):
        if not item:
            raise argparse.ArgumentTypeError(f"empty item in {text!r}")
        name, sep, number = item.rpartition("=")
        name = name.strip() if sep else ANY_AGENT
        if name in out:
            raise argparse.ArgumentTypeError(f"{name!r} given twice in {text!r}")
        if sep and name not in AGENTS:
            raise argparse.ArgumentTypeError(
                f"unknown agent {name!r} in {text!r}; allowed: {', '.join(AGENTS)}"
            )
        out[name] = positive_int(number.strip())
    return out


def resolve_per_agent(values: dict[str, int], agents: list[str], option: str) -> dict[str, int]:
    """agent -> value for the agents of the run; ValueError names an agent without one or a
    value for an agent that is not run."""
    extra = [a for a in values if a != ANY_AGENT and a not in agents]
    if extra:
        raise ValueError(f"{option} names {', '.join(extra)}, not in --agents")
    missing = [a for a in agents if a not in values and ANY_AGENT not in values]
    if missing:
        raise ValueError(f"{option} has no value for {', '.join(missing)} (give N or AGENT=N)")
    return {a: values.get(a, values.get(ANY_AGENT, 0)) for a in agents}


def budgets_and_seeds(
    args: argparse.Namespace,
) -> tuple[dict[str, int], dict[str, list[int]]]:
    """The parsed ``bench`` arguments' budget and training seeds of each agent; ValueError
    as :func:`resolve_per_agent`."""
    steps = resolve_per_agent(args.steps, args.agents, "--steps")
    counts = resolve_per_agent(args.seeds, args.agents, "--seeds")
    seeds = {a: list(range(args.seed_offset, args.seed_offset + n)) for a, n in counts.items()}
    return steps, seeds


def format_per_agent(values: dict[str, int]) -> str:
    """The inverse of :func:`per_agent_int` (the canonical command line)."""
    return ",".join(str(v) if k == ANY_AGENT else f"{k}={v}" for k, v in values.items())


def _choice_list(
    allowed: tuple[str, ...], what: str, groups: dict[str, tuple[str, ...]] | None = None
) -> Callable[[str], list[str]]:
    """argparse type: a comma-separated list of ``allowed`` items; a name of ``groups``
    stands for its items. An unknown item, an empty list or an item listed twice (a group's
    included) is an error naming the allowed items."""
    groups = groups or {}

    def parse(text: str) -> list[str]:
        items = [t.strip() for t in text.split(",") if t.strip()]
        if not items:
            raise argparse.ArgumentTypeError(f"expected a comma-separated list of {what}s")
        bad = [t for t in items if t not in allowed and t not in groups]
        if bad:
            extra = f" (or {', '.join(map(repr, groups))})" if groups else ""
            raise argparse.ArgumentTypeError(
                f"unknown {what} {', '.join(map(repr, bad))}; allowed: {', '.join(allowed)}{extra}"
            )
        expanded = [x for t in items for x in (groups[t] if t in groups else (t,))]
        twice = [t for t in dict.fromkeys(expanded) if expanded.count(t) > 1]
        if twice:
            raise argparse.ArgumentTypeError(f"{what} listed twice in {text!r}: {', '.join(twice)}")
        return expanded

    return parse


def _env_help() -> str:
    def short(ids: tuple[str, ...]) -> str:
        return ", ".join(env_id.split("/")[-1] for env_id in ids)

    groups = []
    for name, ids in ENV_GROUPS.items():
        if name == "all":
            what = "every behaviour at the latest version all have"
        elif name == "all-v0":
            what = "the paper's rewards; what 'all' meant before the v1 ids"
        else:
            what = f"version {name.removeprefix('all-v')} of each behaviour that has one"
        groups.append(f"'{name}' = {short(ids)} ({what})")
    return (
        "env ids, comma-separated, or groups of them (combinable): "
        + "; ".join(groups)
        + ". Ids: "
        + ", ".join(BENCH_ENV_IDS)
    )


#: What ``facl-nav bench --help`` says before the options (plain text).
BENCH_DESCRIPTION = (
    "Train every agent on every env with every seed (the same envs, seeds, env-step budget "
    "and held-out evaluation seeds for all), evaluate periodically with the deterministic "
    "policy, and write DIR/runs/*.json, DIR/summary.json, DIR/report.md and PNG plots. "
    "Running the same command again resumes: finished runs are kept.\n"
    "Metrics: " + ", ".join(METRICS) + ".\n"
    "Example (the three behaviours, FACL against PPO and DQN, 5 seeds):\n"
    "  facl-nav bench --env all --agents facl,ppo,dqn --seeds 5 --steps 20000 \\\n"
    "      --eval-every 2000 --eval-episodes 10 --out bench_out --workers 2"
)
#: Exit codes of ``facl-nav bench`` (its ``--help`` epilog).
EXIT_CODES: dict[str, dict[int, str]] = {
    "bench": {
        0: "every run finished",
        1: "a run failed (the others are kept; the report says which and why)",
        2: "bad arguments, or a missing extra (the message names it)",
        130: "interrupted; finished runs are kept, the same command resumes",
    }
}
#: Agents that are Stable-Baselines3 algorithms (the 'baselines' extra).
SB3_AGENTS = ("ppo", "dqn", "a2c", "sac", "td3")


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``bench`` to the ``facl-nav`` subcommands."""
    p = subparsers.add_parser(
        "bench",
        help="benchmark FACL against Stable-Baselines3 baselines, with statistics",
        description=BENCH_DESCRIPTION,
    )
    p.add_argument(
        "--env",
        required=True,
        type=_choice_list(BENCH_ENV_IDS, "env id", ENV_GROUPS),
        metavar="ID[,ID...]",
        help=_env_help(),
    )
    p.add_argument(
        "--agents",
        default="facl,ppo,dqn",
        type=_choice_list(tuple(AGENTS), "agent"),
        metavar="A[,A...]",
        help="agents, comma-separated; allowed: "
        + ", ".join(AGENTS)
        + ". The probability of improvement compares facl (or, if it is not listed, the first"
        " agent) with each other agent. ppo, dqn, a2c, sac and td3 need the 'baselines' extra",
    )
    p.add_argument(
        "--seeds",
        type=per_agent_int,
        default={ANY_AGENT: 5},
        metavar="N[,AGENT=N...]",
        help="number of training seeds, for every agent (N) or per agent "
        "(e.g. 10,ppo=5,dqn=5: 5 for PPO and DQN, 10 for the others); default 5",
    )
    p.add_argument(
        "--seed-offset",
        type=nonnegative_int,
        default=0,
        help="first training seed; the seeds are OFFSET .. OFFSET+N-1",
    )
    p.add_argument(
        "--steps",
        type=per_agent_int,
        required=True,
        metavar="N[,AGENT=N...]",
        help="env-step budget per run (required), for every agent (N) or per agent "
        "(e.g. 1000000,dqn=300000)",
    )
    when = p.add_mutually_exclusive_group(required=True)
    when.add_argument(
        "--eval-every",
        type=positive_int,
        help="env steps between evaluations, also made at 0 and at the end "
        "(this or --eval-points is required)",
    )
    when.add_argument(
        "--eval-points",
        type=positive_int,
        help="evaluations per run after the one at step 0, whatever its budget: every "
        "budget // N env steps, and at the end",
    )
    p.add_argument(
        "--eval-spacing",
        choices=EVAL_SPACINGS,
        default="linear",
        help="with --eval-points: evenly spaced (linear), or geometrically from budget/100 "
        "to the budget (log: fine early, where time to competence is read)",
    )
    p.add_argument(
        "--eval-episodes",
        type=positive_int,
        default=10,
        help="evaluation episodes, one per held-out evaluation seed (100000, 100001, ...)",
    )
    p.add_argument(
        "--final-episodes",
        type=positive_int,
        default=None,
        help="episodes of the last evaluation (at least --eval-episodes; default the same)",
    )
    p.add_argument(
        "--out", required=True, metavar="DIR", help="output directory; rerun to resume (required)"
    )
    p.add_argument(
        "--scenario",
        type=scenario_arg,
        default=None,
        help="scenario kwarg of the training and evaluation envs: a scenario name, "
        "'random' (seeded random cluttered maps), 'indoor' (seeded floors) or a scenario "
        "file NAME.json; default: each env's own (goal seeking: "
        "the open field with a random start and goal per episode; avoidance and fusion: "
        "random maps)",
    )
    p.add_argument("--workers", type=positive_int, default=1, help="runs executed in parallel")
    p.add_argument(
        "--backend",
        choices=BACKENDS,
        default="local",
        help="local: a process pool; ray: Ray tasks (needs the 'ray' extra)",
    )
    p.add_argument(
        "--ray-address",
        default=None,
        metavar="ADDR",
        help="join this Ray cluster (e.g. 'auto' or 'ray://host:10001') instead of starting "
        "a local instance; only with --backend ray (default: a local instance)",
    )
    p.add_argument(
        "--torch-threads",
        type=positive_int,
        default=1,
        help="torch intra-op threads per run, fixed and recorded",
    )
    p.add_argument(
        "--bootstrap-reps",
        type=positive_int,
        default=2000,
        help="bootstrap resamples of each 95 %% interval",
    )
    p.add_argument("--no-progress", action="store_true", help="do not show progress bars")
    p.set_defaults(func=run_bench, _bench_parser=p)


#: Seconds to wait for a Ray head's GCS port to accept a connection.
RAY_CONNECT_TIMEOUT_S = 5.0


def ray_address_problem(address: str, timeout_s: float = RAY_CONNECT_TIMEOUT_S) -> str | None:
    """Why ``--ray-address`` cannot be joined, or None. A ``HOST:PORT`` address must accept
    a TCP connection (the head's GCS port; ``ray.init`` would otherwise retry for minutes);
    ``auto`` and ``ray://`` client addresses are left to Ray."""
    if address == "auto" or "://" in address:
        return None
    host, sep, port_text = address.rpartition(":")
    if not sep or not host or not port_text.isdigit() or not 0 < int(port_text) < 65536:
        return (
            f"--ray-address {address!r}: expected HOST:PORT (the head's GCS port, 6379 by "
            "default), 'auto' or ray://HOST:PORT"
        )
    import socket

    try:
        with socket.create_connection((host.strip("[]"), int(port_text)), timeout=timeout_s):
            return None
    except OSError as exc:
        return (
            f"--ray-address: no Ray cluster answers at {address} ({exc}); start its head with "
            f"'ray start --head --port {port_text}' there, or check the host and port"
        )


def canonical_command(args: argparse.Namespace) -> str:
    """The command line that reproduces these arguments (recorded in the report)."""
    parts = [
        "facl-nav", "bench",
        "--env", ",".join(args.env),
        "--agents", ",".join(args.agents),
        "--seeds", format_per_agent(args.seeds),
        "--steps", format_per_agent(args.steps),
        *(
            ["--eval-every", str(args.eval_every)]
            if args.eval_every is not None
            else ["--eval-points", str(args.eval_points), "--eval-spacing", args.eval_spacing]
        ),
        "--eval-episodes", str(args.eval_episodes),
        *([] if args.final_episodes is None else ["--final-episodes", str(args.final_episodes)]),
        "--out", args.out,
    ]  # fmt: skip
    if args.seed_offset:
        parts += ["--seed-offset", str(args.seed_offset)]
    if args.scenario is not None:
        parts += ["--scenario", scenario_text(args.scenario)]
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
    from facl_nav.cli import require_extra

    sb3 = [a for a in args.agents if a in SB3_AGENTS]
    if sb3:
        require_extra("stable_baselines3", "bench", f"--agents {','.join(sb3)}")
    if args.backend == "ray":
        require_extra("ray", "bench", "--backend ray")
    if args.ray_address:
        problem = ray_address_problem(args.ray_address)
        if problem:
            parser.error(problem)
    command = canonical_command(args)
    from facl_nav.bench.sweep import plan_runs

    try:
        steps, seeds = budgets_and_seeds(args)
        if args.final_episodes is not None and args.final_episodes < args.eval_episodes:
            raise ValueError(
                f"--final-episodes ({args.final_episodes}) must be at least --eval-episodes "
                f"({args.eval_episodes})"
            )
        if args.eval_spacing != "linear" and args.eval_every is not None:
            raise ValueError("--eval-spacing log needs --eval-points (not --eval-every)")
        plan_runs(
            args.env, args.agents, seeds, steps, args.eval_every, 1,
            eval_points=args.eval_points, eval_spacing=args.eval_spacing,
        )  # fmt: skip
    except ValueError as exc:
        parser.error(str(exc))
    outcome = run_benchmark(
        env_ids=args.env,
        agents=args.agents,
        seeds=seeds,
        steps=steps,
        eval_every=args.eval_every,
        eval_points=args.eval_points,
        eval_spacing=args.eval_spacing,
        eval_episodes=args.eval_episodes,
        final_episodes=args.final_episodes,
        out=args.out,
        # a file's scenario travels as its JSON text: a run's identity holds the map itself
        scenario=json.dumps(args.scenario, sort_keys=True)
        if isinstance(args.scenario, dict)
        else args.scenario,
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
