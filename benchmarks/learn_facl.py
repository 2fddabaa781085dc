"""Does FACL learn the paper's three behaviours? Seeds x (train, then held-out evaluation).

For every seed the agent is trained with the preset of its env id (``FACL(env, seed=seed)``)
for a fixed step budget, then its greedy policy (``deterministic=True``) is evaluated on
held-out episodes, ``env.reset(seed=100000 + k)`` (never a training seed):

* goal seeking (``GoalSeeking-v<version>``, open field, random start and goal): success rate
  (goal within 0.3 m before the 1000-step limit);
* obstacle avoidance (``ObstacleAvoidance-v<version>``, a new random cluttered map per
  episode): the fraction of 1,000-step episodes without a collision. Plus the two named
  traps, ``tight_corner`` and ``u_dead_end`` (fixed start, 1,000 steps): *escaped* when there
  is no collision and the robot leaves the trap (tight corner: it rises above y = 2.2 m,
  over the slanted bar; U: it ends outside the U's bounding box);
* fusion (``FusedNavigation-v<version>``, held-out random cluttered maps with concave
  obstacles): success and collision rates; the same maps with sonar noise
  (``sonar_noise_std=0.05``, ``sonar_dropout=0.02``, evaluation only); and the concave
  trap: the ``u_dead_end`` map (a U whose opening faces the start, the goal behind it) from
  ``--u-episodes`` starts drawn in front of the U (x 1-2.5 m, y 4-6 m, heading +-30 deg),
  success rate. The hand-written rule (:mod:`facl_nav.agents.rule`) is evaluated once on the
  same episodes, for reference.

Reported per behaviour: median over seeds with the quartiles and the range. Raw per-seed
results go to ``--out`` (JSON).

``--env-kwargs`` (JSON) passes task options to the *training* env only (an ablation:
``'{"goal_first": false}'`` switches one departure of v1 off); success and collisions do
not depend on the reward, and the evaluation envs use the id's defaults. ``--params`` and
``--fis`` override FACL parameters and peaks (``'{"residual": false}'`` and so on).

Usage::

    python benchmarks/learn_facl.py --version 1 --seeds 10 --workers 2 \
        [--goal-steps 20000] [--avoid-steps 50000] [--fused-steps 300000] [--episodes 100] \
        [--only goal|avoid|fused] [--params JSON] [--env-kwargs JSON] [--fis JSON] [--out F]
"""

from __future__ import annotations

import argparse
import json
import time
import warnings
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np
from common import DEFAULT_STEPS, NOISE, escaped, evaluate, evaluate_u

NAMES = {"goal": "GoalSeeking", "avoid": "ObstacleAvoidance", "fused": "FusedNavigation"}


def env_id(behaviour: str, version: int) -> str:
    return f"facl_nav/{NAMES[behaviour]}-v{version}"


def run_one(job: dict[str, Any]) -> dict[str, Any]:
    """Train one seed on one behaviour and evaluate it (runs in a worker process)."""
    warnings.filterwarnings("ignore", message=".*is out of date.*")
    import gymnasium as gym

    import facl_nav  # noqa: F401
    from facl_nav.agents.commands import evaluate_agent
    from facl_nav.agents.facl import FACL
    from facl_nav.evaluation import EVAL_SEED_BASE, batch_policy

    eid, seed, steps, episodes = job["env"], job["seed"], job["steps"], job["episodes"]
    t0 = time.perf_counter()
    env = gym.make(eid, **job.get("env_kwargs", {}))
    agent = FACL(env, seed=seed, fis=job.get("fis"), **job.get("params", {}))
    agent.learn(steps)
    train_s = time.perf_counter() - t0
    policy = batch_policy(agent)
    out = {"env": eid, "seed": seed, "steps": steps, "train_s": train_s}
    out.update(evaluate(policy, eid, episodes))
    if job["behaviour"] == "fused":
        out["noisy_success_rate"] = evaluate(policy, eid, episodes, **NOISE)["success_rate"]
        u = evaluate_u(policy, eid, job["u_episodes"])
        out["u_success_rate"], out["u_collision_rate"] = u["success_rate"], u["collision_rate"]
    if job["behaviour"] == "avoid":
        for name in ("tight_corner", "u_dead_end"):
            _, runs = evaluate_agent(agent, gym.make(eid, scenario=name), [EVAL_SEED_BASE])
            result, path = runs[0]
            out[f"{name}_escaped"] = escaped(name, path.xy, result.outcome == "collision")
            out[f"{name}_outcome"] = result.outcome
    return out


def rule_reference(behaviour: str, eid: str, episodes: int, u_episodes: int) -> dict[str, Any]:
    """The hand-written rule on the same held-out episodes."""
    import gymnasium as gym

    import facl_nav  # noqa: F401
    from facl_nav.agents.rule import ReactiveRule
    from facl_nav.evaluation import batch_policy

    policy = batch_policy(ReactiveRule(gym.make(eid)))
    out = evaluate(policy, eid, episodes)
    if behaviour == "fused":
        out["noisy_success_rate"] = evaluate(policy, eid, episodes, **NOISE)["success_rate"]
        out["u_success_rate"] = evaluate_u(policy, eid, u_episodes)["success_rate"]
    return out


def stats(values: list[float]) -> dict[str, float]:
    v = np.asarray(values, dtype=float)
    q1, med, q3 = np.percentile(v, [25, 50, 75])
    return {"median": med, "q1": q1, "q3": q3, "min": v.min(), "max": v.max()}


def fmt(values: list[float]) -> str:
    s = stats(values)
    return (
        f"{s['median']:.1%} (IQR {s['q1']:.1%}-{s['q3']:.1%}, range {s['min']:.1%}-{s['max']:.1%})"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--version", type=int, choices=(0, 1), default=1, help="env id version")
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--seed0", type=int, default=0, help="first training seed")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--episodes", type=int, default=100, help="held-out episodes per seed")
    parser.add_argument("--u-episodes", type=int, default=100, help="fusion: U-trap episodes")
    for name, steps in DEFAULT_STEPS.items():
        parser.add_argument(f"--{name}-steps", type=int, default=steps)
    parser.add_argument("--only", choices=tuple(NAMES), action="append", default=None)
    parser.add_argument("--params", type=json.loads, default=None, help="JSON FACL overrides")
    parser.add_argument(
        "--env-kwargs", type=json.loads, default=None, help="JSON task options, training only"
    )
    parser.add_argument("--fis", type=json.loads, default=None, help="JSON peak overrides")
    parser.add_argument("--no-rule", action="store_true", help="skip the rule reference")
    parser.add_argument("--out", type=Path, default=None, help="JSON record (default: by label)")
    args = parser.parse_args()
    warnings.filterwarnings("ignore", message=".*is out of date.*")

    names = args.only or list(NAMES)
    steps = {n: getattr(args, f"{n}_steps") for n in NAMES}
    jobs = [
        {"behaviour": n, "env": env_id(n, args.version), "seed": s, "steps": steps[n],
         "episodes": args.episodes, "u_episodes": args.u_episodes,
         "params": args.params or {}, "env_kwargs": args.env_kwargs or {}, "fis": args.fis}
        for n in names for s in range(args.seed0, args.seed0 + args.seeds)
    ]  # fmt: skip
    t0 = time.perf_counter()
    with ProcessPoolExecutor(max_workers=args.workers) as pool:
        results = list(pool.map(run_one, jobs))
        rules = {}
        if not args.no_rule:
            futures = {
                n: pool.submit(rule_reference, n, env_id(n, args.version), args.episodes,
                               args.u_episodes)
                for n in names
            }  # fmt: skip
            rules = {n: f.result() for n, f in futures.items()}
    wall = time.perf_counter() - t0
    summary: dict[str, Any] = {}
    for n in names:
        rows = [r for r in results if r["env"] == env_id(n, args.version)]
        print(f"{env_id(n, args.version)}, {steps[n]} steps, {len(rows)} seeds:")
        keys = ["success_rate", "collision_rate"]
        keys += ["timeout_rate"] if n != "avoid" else []
        keys += ["noisy_success_rate", "u_success_rate"] if n == "fused" else []
        summary[n] = {k: stats([r[k] for r in rows]) for k in keys}
        summary[n]["train_s"] = stats([r["train_s"] for r in rows])
        for k in keys:
            print(f"  {k:20s} {fmt([r[k] for r in rows])}")
        if n == "fused":
            drop = [r["success_rate"] - r["noisy_success_rate"] for r in rows]
            med, top = 100 * np.median(drop), 100 * max(drop)
            print(f"  noise drop (points)  median {med:.1f}, max {top:.1f}")
        if n == "avoid":
            for trap in ("tight_corner", "u_dead_end"):
                k = sum(r[f"{trap}_escaped"] for r in rows)
                summary[n][f"{trap}_escaped"] = k
                print(f"  {trap}: escaped in {k} of {len(rows)} seeds")
        print(f"  training time (s): median {np.median([r['train_s'] for r in rows]):.1f}")
        if n in rules:
            extra = ", ".join(f"{k} {v:.1%}" for k, v in rules[n].items()
                              if k.endswith("_rate") and v is not None)  # fmt: skip
            print(f"  rule on the same episodes: {extra}")
    print(f"wall time {wall:.0f} s with {args.workers} workers")
    label = f"v{args.version}" + ("_" + "_".join(names) if args.only else "")
    out = args.out or Path(f"benchmarks/results/learn_facl_{label}.json")
    out.parent.mkdir(parents=True, exist_ok=True)
    from facl_nav.bench.runner import hardware_info

    record = {
        "args": {k: (str(v) if isinstance(v, Path) else v) for k, v in vars(args).items()},
        "hardware": hardware_info(),
        "wall_s": wall,
        "summary": summary,
        "rule": rules,
        "results": results,
    }
    out.write_text(json.dumps(record, indent=2, default=float) + "\n")
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
