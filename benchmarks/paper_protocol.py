"""The paper's own protocol (section 4.3, figures 9-10): one map, one start, one goal.

FACL learns the fusion on the ``cluttered`` scenario (convex and concave obstacles, a fixed
start and goal) and is evaluated there with sonar noise on (``sonar_noise_std=0.05`` m,
``sonar_dropout=0.02``), which is what spreads the paper's figure-10 trajectories: with a
deterministic policy and exact sonars every episode would be the same. For each seed:
``FACL(gym.make(ID, scenario="cluttered"), seed=s).learn(N)``, then ``--episodes`` greedy
episodes (``reset(seed=100000 + k)``: the noise draws). Writes the per-seed numbers (JSON)
and a figure like figure 10: the greedy noisy paths of one seed on the map.

Usage::

    python benchmarks/paper_protocol.py --seeds 10 --steps 100000 --episodes 100 \
        [--env facl_nav/FusedNavigation-v1] [--figure docs/paper_protocol.png]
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
from common import NOISE

SCENARIO = "cluttered"


def run_one(job: dict[str, Any]) -> dict[str, Any]:
    """Train one seed on the map, evaluate it there with noise; keep a few paths."""
    warnings.filterwarnings("ignore", message=".*is out of date.*")
    import gymnasium as gym

    import facl_nav  # noqa: F401
    from facl_nav.agents.facl import FACL
    from facl_nav.evaluation import batch_policy, eval_seeds, run_episodes, summarize

    t0 = time.perf_counter()
    agent = FACL(gym.make(job["env"], scenario=SCENARIO), seed=job["seed"]).learn(job["steps"])
    train_s = time.perf_counter() - t0
    envs = [gym.make(job["env"], scenario=SCENARIO, **NOISE) for _ in range(job["episodes"])]
    episodes = run_episodes(envs, batch_policy(agent), eval_seeds(job["episodes"]), True)
    metrics = summarize(episodes, True)
    paths = [
        {"xy": np.asarray(env.unwrapped.path).tolist(), "outcome": e.outcome}
        for env, e in zip(envs[: job["keep_paths"]], episodes[: job["keep_paths"]])
    ]
    return {"seed": job["seed"], "train_s": train_s, **metrics, "paths": paths}


def plot(result: dict[str, Any], env_id: str, path: Path) -> None:
    """Figure 10's counterpart: the noisy greedy paths of one trained seed on the map."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from facl_nav.agents.plots import draw_scenario
    from facl_nav.envs.scenarios import get_scenario

    scenario = get_scenario(SCENARIO)
    fig, ax = plt.subplots(figsize=(6.4, 6.4))
    draw_scenario(ax, scenario)
    colours = {"success": "tab:orange", "collision": "tab:red", "timeout": "tab:purple"}
    for p in result["paths"]:
        xy = np.asarray(p["xy"])
        ax.plot(xy[:, 0], xy[:, 1], lw=1.1, alpha=0.8, color=colours.get(p["outcome"], "k"))
    sx, sy, _ = scenario.start
    ax.plot(sx, sy, "o", color="tab:blue", ms=9, label="start")
    ax.plot(*scenario.goal, "*", color="tab:green", ms=16, label="goal")
    for outcome, colour in colours.items():
        if any(p["outcome"] == outcome for p in result["paths"]):
            ax.plot([], [], color=colour, label=f"path: {outcome}")
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.legend(loc="lower right", fontsize=8)
    ax.set_title(
        f"{env_id}, '{SCENARIO}' map, seed {result['seed']}: {len(result['paths'])} greedy runs"
        f"\nwith sonar noise ({result['success_rate']:.0%} of {result['episodes']} reach the goal)",
        fontsize=9,
    )
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", default="facl_nav/FusedNavigation-v1")
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--steps", type=int, default=100_000)
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--keep-paths", type=int, default=12, help="paths drawn in the figure")
    parser.add_argument("--figure", type=Path, default=Path("docs/paper_protocol.png"))
    parser.add_argument("--out", type=Path, default=Path("benchmarks/results/paper_protocol.json"))
    args = parser.parse_args()
    jobs = [
        {"env": args.env, "seed": s, "steps": args.steps, "episodes": args.episodes,
         "keep_paths": args.keep_paths}
        for s in range(args.seeds)
    ]  # fmt: skip
    t0 = time.perf_counter()
    with ProcessPoolExecutor(max_workers=args.workers) as pool:
        results = list(pool.map(run_one, jobs))
    wall = time.perf_counter() - t0
    success = np.array([r["success_rate"] for r in results])
    q1, med, q3 = np.percentile(success, [25, 50, 75])
    print(f"{args.env} on '{SCENARIO}', {args.steps} steps, {args.seeds} seeds, sonar noise on:")
    lo, hi = success.min(), success.max()
    print(f"  success {med:.1%} (IQR {q1:.1%}-{q3:.1%}, range {lo:.1%}-{hi:.1%})")
    print(f"  collision, median {np.median([r['collision_rate'] for r in results]):.1%}")
    print(f"  per seed: {[round(float(s), 2) for s in success]}; wall {wall:.0f} s")
    # The figure shows the median seed (the lower of the two middle ones).
    order = np.argsort(success, kind="stable")
    shown = results[int(order[(len(order) - 1) // 2])]
    plot(shown, args.env, args.figure)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    from facl_nav.bench.runner import hardware_info

    record = {
        "args": {k: str(v) if isinstance(v, Path) else v for k, v in vars(args).items()},
        "hardware": hardware_info(),
        "wall_s": wall,
        "results": [{k: v for k, v in r.items() if k != "paths"} for r in results],
    }
    args.out.write_text(json.dumps(record, indent=2, default=float) + "\n")
    print(f"wrote {args.out} and {args.figure}")


if __name__ == "__main__":
    main()
