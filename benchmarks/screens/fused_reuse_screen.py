"""Screen: start the fused v1 rules from what the two elementary v1 behaviours learned.

The paper calls the fusion a fusion of two elementary behaviours. Here FACL first learns
GoalSeeking-v1 (20,000 steps) and ObstacleAvoidance-v1 (50,000 steps) with their presets;
each fused rule's qualities start as ``scale * (0.7 * A + 0.3 * G)``, A and G the
elementary agents' qualities (each rule's row scaled to [-1, 1], goal seeking's maximised
over its translations) interpolated at the fused rule's peaks; then FusedNavigation-v1
learns for the rest of a 300,000-step budget. Evaluated greedy on 100 held-out maps.
Not part of any preset (RESULTS.md, issue 12: "leads").

Usage::

    python benchmarks/screens/fused_reuse_screen.py [SCALE] [WORKERS] [TASK_OPTIONS_JSON]

TASK_OPTIONS_JSON: task options of the fused training env, e.g. '{"side_tie_m": 0.05}'
(an option screened and removed; the default {} is the v1 task).
"""

from __future__ import annotations

import itertools
import json
import sys
import warnings
from concurrent.futures import ProcessPoolExecutor

import gymnasium as gym
import numpy as np

import facl_nav  # noqa: F401  (registers the ids)
from facl_nav.agents.facl import FACL
from facl_nav.evaluation import batch_policy, eval_seeds, run_episodes, summarize


def unit_rows(q: np.ndarray) -> np.ndarray:
    """Each row scaled by its largest magnitude (rows of zeros stay zeros)."""
    s = np.max(np.abs(q), axis=1, keepdims=True)
    return q / np.where(s > 0, s, 1.0)


def composed_start(fused: FACL, goal: FACL, avoid: FACL, scale: float) -> None:
    """Set the fused rules' qualities from the elementary agents' (see the docstring)."""
    ntr = len(goal.translations)
    rows = [goal.rotations.index(r) for r in fused.rotations]
    qg = unit_rows(
        np.stack([goal.arrays.q[:, i * ntr : (i + 1) * ntr].max(axis=1) for i in rows], axis=1)
    )
    qa = unit_rows(avoid.arrays.q)
    parts = fused.fis.partitions
    for i, combo in enumerate(itertools.product(*[range(p.size) for p in parts])):
        x = np.array([parts[j].peaks[k] for j, k in enumerate(combo)])
        ra, pa = avoid.fis.fire(x[:4])
        rg, pg = goal.fis.fire(x[4:6])
        va = sum(p * qa[r] for r, p in zip(ra, pa))
        vg = sum(p * qg[r] for r, p in zip(rg, pg))
        fused.arrays.q[i] = scale * (0.7 * va + 0.3 * vg)


KW = json.loads(sys.argv[3]) if len(sys.argv) > 3 else {}


def one(seed: int, scale: float = 5.0, goal_steps: int = 20_000, avoid_steps: int = 50_000,
        total: int = 300_000) -> tuple[int, float, float, float]:  # fmt: skip
    warnings.filterwarnings("ignore", message=".*is out of date.*")
    goal = FACL(gym.make("facl_nav/GoalSeeking-v1"), seed=seed).learn(goal_steps)
    avoid = FACL(gym.make("facl_nav/ObstacleAvoidance-v1"), seed=seed).learn(avoid_steps)
    fused = FACL(gym.make("facl_nav/FusedNavigation-v1", **KW), seed=seed)
    composed_start(fused, goal, avoid, scale)
    fused.learn(total - goal_steps - avoid_steps)
    envs = [gym.make("facl_nav/FusedNavigation-v1") for _ in range(100)]
    m = summarize(run_episodes(envs, batch_policy(fused), eval_seeds(100), True), True)
    return seed, scale, m["success_rate"], m["collision_rate"]


if __name__ == "__main__":
    scale = float(sys.argv[1]) if len(sys.argv) > 1 else 5.0
    workers = int(sys.argv[2]) if len(sys.argv) > 2 else 1
    with ProcessPoolExecutor(workers) as pool:
        results = list(pool.map(one, range(4), [scale] * 4))
    print("scale", scale, results, "median", np.median([r[2] for r in results]))
