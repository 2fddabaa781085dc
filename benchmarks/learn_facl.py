"""Does FACL learn the paper's three behaviours? Seeds x (train, then held-out evaluation).

For every seed the agent is trained with its preset (``FACL(env, seed=seed)``) for a fixed
step budget, then its greedy policy (``deterministic=True``) is evaluated on held-out
episodes, ``env.reset(seed=100000 + k)`` (never a training seed):

* goal seeking (``GoalSeeking-v0``, open field, random start and goal): success rate
  (goal within 0.3 m before the 1000-step limit); target >= 95 % after <= 20,000 steps;
* obstacle avoidance (``ObstacleAvoidance-v0``, a new random cluttered map per episode):
  the fraction of 1,000-step episodes without a collision; target >= 95 %. Plus the two
  named traps, ``tight_corner`` and ``u_dead_end`` (fixed start, 1,000 steps): *escaped*
  when there is no collision and the robot leaves the trap (tight corner: it rises above
  y = 2.2 m, over the slanted bar; U: it ends outside the U's bounding box);
* fusion (``FusedNavigation-v0``, held-out random cluttered maps with concave obstacles):
  success and collision rates; targets >= 90 % and <= 5 %.

Reported per behaviour: median over seeds with the quartiles and the range. Raw
per-seed results go to ``--out`` (JSON).

``--env-kwargs`` (JSON) passes env options to the *training* env only (e.g. the documented
``success_reward``, ``collision_reward``, ``avoidance_horizon``): the held-out evaluation
always runs on the env's defaults, the paper's rewards and terminations. ``--params`` and
``--fis`` override FACL parameters and peaks.

Usage::

    python benchmarks/learn_facl.py --seeds 10 --workers 2 \
        [--goal-steps 20000] [--avoid-steps 50000] [--fused-steps 100000] [--episodes 100] \
        [--only goal|avoid|fused] [--params JSON] [--env-kwargs JSON] [--fis JSON]
"""

from __future__ import annotations

import argparse
import json
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

EVAL_SEED_BASE = 100_000
GOAL = "facl_nav/GoalSeeking-v0"
AVOID = "facl_nav/ObstacleAvoidance-v0"
FUSED = "facl_nav/FusedNavigation-v0"


def _escaped(name: str, path: np.ndarray, collided: bool) -> bool:
    if collided:
        return False
    if name == "tight_corner":
        return bool(np.any(path[:, 1] > 2.2))
    # u_dead_end: the U spans x 4.0-6.8, y 3.2-7.0 (scenarios.py)
    x, y = path[-1]
    return not (4.0 <= x <= 6.8 and 3.2 <= y <= 7.0)


def run_one(job: dict[str, Any]) -> dict[str, Any]:
    """Train one seed on one behaviour and evaluate it (runs in a worker process)."""
    import gymnasium as gym

    import facl_nav  # noqa: F401
    from facl_nav.agents.commands import evaluate_agent
    from facl_nav.agents.facl import FACL

    env_id, seed, steps, episodes = job["env"], job["seed"], job["steps"], job["episodes"]
    t0 = time.perf_counter()
    env_kwargs = job.get("env_kwargs", {})
    agent = FACL(
        gym.make(env_id, **env_kwargs), seed=seed, fis=job.get("fis"), **job.get("params", {})
    )
    agent.learn(steps)
    train_s = time.perf_counter() - t0
    seeds = [EVAL_SEED_BASE + k for k in range(episodes)]
    # Held-out evaluation always on the env's defaults (the paper's rewards): the env
    # options only change the training reward, never what counts as success.
    metrics, _ = evaluate_agent(agent, gym.make(env_id), seeds)
    out = {"env": env_id, "seed": seed, "steps": steps, "train_s": train_s, **metrics}
    if env_id == AVOID:
        for name in ("tight_corner", "u_dead_end"):
            env = gym.make(env_id, scenario=name)
            m, runs = evaluate_agent(agent, env, [EVAL_SEED_BASE])
            result, p = runs[0]
            out[f"{name}_escaped"] = _escaped(name, p.xy, result.outcome == "collision")
            out[f"{name}_outcome"] = result.outcome
    return out


def _stats(values: list[float]) -> str:
    v = np.asarray(values, dtype=float)
    q1, med, q3 = np.percentile(v, [25, 50, 75])
    return f"{med:.1%} (IQR {q1:.1%}-{q3:.1%}, range {v.min():.1%}-{v.max():.1%})"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--goal-steps", type=int, default=20_000)
    parser.add_argument("--avoid-steps", type=int, default=50_000)
    parser.add_argument("--fused-steps", type=int, default=100_000)
    parser.add_argument("--only", choices=("goal", "avoid", "fused"), default=None)
    parser.add_argument(
        "--params", type=json.loads, default=None, help="JSON FACL overrides for every run"
    )
    parser.add_argument(
        "--env-kwargs",
        type=json.loads,
        default=None,
        help="JSON env options for training only (e.g. success_reward); evaluation: defaults",
    )
    parser.add_argument(
        "--fis", type=json.loads, default=None, help="JSON peak overrides for make_fis"
    )
    parser.add_argument("--out", type=Path, default=Path("benchmarks/results/learn_facl.json"))
    args = parser.parse_args()

    budgets = {"goal": (GOAL, args.goal_steps), "avoid": (AVOID, args.avoid_steps),
               "fused": (FUSED, args.fused_steps)}  # fmt: skip
    names = [args.only] if args.only else list(budgets)
    jobs = [
        {"env": budgets[n][0], "seed": s, "steps": budgets[n][1], "episodes": args.episodes,
         "params": args.params or {}, "env_kwargs": args.env_kwargs or {}, "fis": args.fis}
        for n in names for s in range(args.seeds)
    ]  # fmt: skip
    t0 = time.perf_counter()
    with ProcessPoolExecutor(max_workers=args.workers) as pool:
        results = list(pool.map(run_one, jobs))
    wall = time.perf_counter() - t0
    for n in names:
        env_id, steps = budgets[n]
        rows = [r for r in results if r["env"] == env_id]
        print(f"{env_id}, {steps} steps, {len(rows)} seeds:")
        print(f"  success   {_stats([r['success_rate'] for r in rows])}")
        print(f"  collision {_stats([r['collision_rate'] for r in rows])}")
        if n != "avoid":
            print(f"  timeout   {_stats([r['timeout_rate'] for r in rows])}")
            ttg = [r["mean_time_to_goal_s"] for r in rows if r["mean_time_to_goal_s"]]
            if ttg:
                print(f"  time to goal (s), median over seeds: {np.median(ttg):.1f}")
        else:
            for trap in ("tight_corner", "u_dead_end"):
                k = sum(r[f"{trap}_escaped"] for r in rows)
                print(f"  {trap}: escaped in {k} of {len(rows)} seeds")
    print(f"wall time {wall:.0f} s with {args.workers} workers")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    record = {"args": {k: (str(v) if isinstance(v, Path) else v) for k, v in vars(args).items()},
              "wall_s": wall, "results": results}  # fmt: skip
    args.out.write_text(json.dumps(record, indent=2, default=float) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
