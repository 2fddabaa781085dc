"""The ``facl-nav tune`` subcommand: an Optuna study of one agent's hyperparameters on one
env (:mod:`facl_nav.tune.study`; the guide is docs/tuning.md).

Example (FACL on goal seeking, 50 trials of 2 seeds x 20,000 env steps, 2 workers)::

    facl-nav tune --env facl_nav/GoalSeeking-v1 --agent facl --trials 50 --steps 20000 \\
        --out tune_out/facl --workers 2

Writes ``DIR/study.db`` (Optuna's storage; the same command again resumes),
``DIR/best.json`` and ``DIR/<agent>.yml`` (rl-zoo's layout). Exit code: 0 when the study
has its trials, 1 when no trial finished, 2 for bad arguments or a missing extra, 130 if
interrupted.
"""

from __future__ import annotations

import argparse
import shlex
import sys

from facl_nav.bench.backends import BACKENDS
from facl_nav.cli_types import int_at_least
from facl_nav.tune.spaces import TUNABLE_AGENTS

#: Agents that are Stable-Baselines3 algorithms (the 'baselines' extra).
SB3_TUNABLE = tuple(a for a in TUNABLE_AGENTS if a != "facl")

TUNE_DESCRIPTION = (
    "Tune one agent's hyperparameters on one env with Optuna: a seeded TPE sampler, a "
    "median pruner on the validation score reported during each trial's training, and "
    "every trial trained from --seeds training seeds (0, 1, ...) for --steps env steps "
    "each. The score is the success rate on validation episodes reset with seeds 300000 + "
    "k (neither training seeds nor the evaluation seeds 100000 + k), plus 0.01 x SPL (or a "
    "squashed return where there is no goal). Search spaces: rl-baselines3-zoo's "
    "hyperparams_opt.py for the SB3 agents, FACL's own around its presets (docs/tuning.md). "
    "Every agent gets the same budget: trials x steps x seeds env steps.\n\n"
    "Writes DIR/study.db (the same command again resumes: finished trials are kept), "
    "DIR/best.json and DIR/AGENT.yml (rl-zoo's layout).\n\n"
    "Example:\n"
    "  facl-nav tune --env facl_nav/GoalSeeking-v1 --agent facl --trials 50 \\\n"
    "      --steps 20000 --out tune_out/facl --workers 2"
)
EXIT_CODES: dict[str, dict[int, str]] = {
    "tune": {
        0: "the study has its trials (a failed trial is recorded in best.json and the study)",
        1: "no trial finished, so there is no best",
        2: "bad arguments, or a missing extra (the message names it)",
        130: "interrupted; finished trials are kept, the same command resumes",
    }
}


def _tune_env_ids() -> tuple[str, ...]:
    from facl_nav.bench.commands import BENCH_ENV_IDS

    return BENCH_ENV_IDS


def env_id_arg(text: str) -> str:
    """argparse type: one simulated facl-nav behaviour id."""
    ids = _tune_env_ids()
    if text not in ids:
        raise argparse.ArgumentTypeError(f"unknown env id {text!r}; allowed: {', '.join(ids)}")
    return text


def agent_arg(text: str) -> str:
    """argparse type: a tunable agent."""
    if text not in TUNABLE_AGENTS:
        raise argparse.ArgumentTypeError(
            f"unknown agent {text!r}; allowed: {', '.join(TUNABLE_AGENTS)}"
        )
    return text


def positive_int(text: str) -> int:
    return int_at_least(text, 1, "a positive integer", "a positive integer (>= 1)")


def seeds_arg(text: str) -> int:
    return int_at_least(text, 2, "an integer >= 2", "at least 2 training seeds per trial")


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``tune`` to the ``facl-nav`` subcommands."""
    p = subparsers.add_parser(
        "tune", help="tune an agent's hyperparameters with Optuna", description=TUNE_DESCRIPTION
    )
    p.add_argument(
        "--env", required=True, type=env_id_arg, metavar="ID",
        help="the env id to tune on (required): one of " + ", ".join(_tune_env_ids()),
    )  # fmt: skip
    p.add_argument(
        "--agent", required=True, type=agent_arg, metavar="AGENT",
        help="the agent to tune (required): " + ", ".join(TUNABLE_AGENTS)
        + "; the SB3 agents need the 'baselines' extra",
    )  # fmt: skip
    p.add_argument(
        "--trials", required=True, type=positive_int,
        help="trials the study should have (required); those of an earlier run count",
    )  # fmt: skip
    p.add_argument(
        "--steps", required=True, type=positive_int,
        help="env-step budget of each training run (required), at least one per evaluation "
        "point (times the agent's env copies)",
    )  # fmt: skip
    p.add_argument(
        "--seeds", type=seeds_arg, default=2,
        help="training seeds per trial (at least 2), 0 .. N-1; the objective is their mean",
    )  # fmt: skip
    p.add_argument(
        "--eval-points", type=positive_int, default=3,
        help="validation evaluations per training run, every steps // N env steps, the last "
        "at the end (the pruner sees each)",
    )  # fmt: skip
    p.add_argument(
        "--val-episodes", type=positive_int, default=20,
        help="validation episodes per evaluation (seeds 300000, 300001, ...)",
    )  # fmt: skip
    p.add_argument(
        "--sampler-seed", type=int, default=0,
        help="seed of the TPE sampler (trial k: this + k)",
    )  # fmt: skip
    p.add_argument(
        "--out", required=True, metavar="DIR",
        help="output directory (required): study.db, best.json, AGENT.yml; rerun to resume",
    )  # fmt: skip
    p.add_argument("--workers", type=positive_int, default=1, help="trials run in parallel")
    p.add_argument(
        "--backend", choices=BACKENDS, default="local",
        help="local: a process pool; ray: Ray tasks (needs the 'ray' extra; every node must "
        "see DIR, whose sqlite file is the study)",
    )  # fmt: skip
    p.add_argument(
        "--ray-address", default=None, metavar="ADDR",
        help="join this Ray cluster (HOST:PORT, 'auto' or ray://HOST:PORT) instead of "
        "starting a local instance; only with --backend ray (default: a local instance)",
    )  # fmt: skip
    p.add_argument("--no-progress", action="store_true", help="do not show the progress bar")
    p.set_defaults(func=run_tune, _tune_parser=p)


def canonical_command(args: argparse.Namespace) -> str:
    """The command line that reproduces these arguments (recorded in best.json)."""
    parts = [
        "facl-nav", "tune", "--env", args.env, "--agent", args.agent,
        "--trials", str(args.trials), "--steps", str(args.steps), "--seeds", str(args.seeds),
        "--eval-points", str(args.eval_points), "--val-episodes", str(args.val_episodes),
        "--sampler-seed", str(args.sampler_seed), "--out", args.out,
        "--workers", str(args.workers), "--backend", args.backend,
    ]  # fmt: skip
    if args.ray_address:
        parts += ["--ray-address", args.ray_address]
    return " ".join(shlex.quote(p) for p in parts)


def run_tune(args: argparse.Namespace) -> int:
    """Run the ``tune`` subcommand; returns the exit code."""
    from facl_nav.cli import require_extra

    parser: argparse.ArgumentParser = args._tune_parser
    if args.ray_address and args.backend != "ray":
        parser.error("--ray-address needs --backend ray")
    from facl_nav.tune.study import StudyMismatch, TuneConfig, run_study

    try:
        config = TuneConfig(
            env_id=args.env, agent=args.agent, steps=args.steps, out=args.out,
            seeds=args.seeds, eval_points=args.eval_points, val_episodes=args.val_episodes,
            sampler_seed=args.sampler_seed,
        )  # fmt: skip
    except ValueError as exc:
        parser.error(str(exc))
    require_extra("optuna", "tune")
    if args.agent in SB3_TUNABLE:
        require_extra("stable_baselines3", "tune", f"--agent {args.agent}")
    if args.backend == "ray":
        require_extra("ray", "tune", "--backend ray")
    if args.ray_address:
        from facl_nav.bench.commands import ray_address_problem

        problem = ray_address_problem(args.ray_address)
        if problem:
            parser.error(problem)
    try:
        summary = run_study(
            config, args.trials, workers=args.workers, backend=args.backend,
            ray_address=args.ray_address, progress=not args.no_progress,
            command=canonical_command(args),
        )  # fmt: skip
    except StudyMismatch as exc:
        parser.error(str(exc))
    best = summary["best_value"]
    print(
        f"{summary['trials_done']} trials done ({summary['trial_states']}); best "
        + ("n/a" if best is None else f"{best:.4f} (trial {summary['best_trial']})")
        + f"; {summary['env_steps_used']} env steps; {args.out}/best.json"
        + ("" if best is None else f", {args.out}/{args.agent}.yml")
    )
    for f in summary["failed"]:
        print(f"FAILED trial {f['number']}: {f['error']}", file=sys.stderr)
    if summary.get("interrupted"):
        print(
            f"interrupted: finished trials are kept in {args.out}/study.db; run the same "
            "command again to resume",
            file=sys.stderr,
        )
        return 130
    return 0 if best is not None else 1
