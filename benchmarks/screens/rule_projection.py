"""Screen: how well can the fused 216-rule system express the hand-written rule?

Each rule of FACL's fuzzy system elects the action the rule (``facl_nav/agents/rule.py``)
takes at the rule's peaks (the nearest of the 5 rotations); the greedy FACL policy of those
qualities then drives FusedNavigation-v1 on held-out random maps. No learning: this
measures the partitions, not FACL. Maps ``reset(seed=200000 + k)``, none an evaluation seed.

Usage (each argument a JSON dict of peak overrides, as ``benchmarks/learn_facl.py --fis``;
``{}`` is the v1 preset)::

    python benchmarks/screens/rule_projection.py --maps 100 '{}' \\
        '{"min_d90_d50": [0.35, 0.8, 1.6], "min_g90_g50": [0.35, 0.8, 1.6]}'
"""

from __future__ import annotations

import argparse
import itertools
import json
import warnings
from concurrent.futures import ProcessPoolExecutor

import gymnasium as gym
import numpy as np

import facl_nav  # noqa: F401  (registers the ids)
from facl_nav.agents.facl import FACL
from facl_nav.agents.rule import ReactiveRule
from facl_nav.evaluation import batch_policy, eval_seeds, run_episodes, summarize

ENV = "facl_nav/FusedNavigation-v1"


def projected(peaks: dict) -> FACL:
    """A FACL agent whose every rule elects the rule's rotation at the rule's peaks."""
    env = gym.make(ENV)
    agent = FACL(env, seed=0, fis=peaks or None)
    rule = ReactiveRule(env)
    rotations = np.array(agent.rotations)
    parts = agent.fis.partitions
    for i, combo in enumerate(itertools.product(*[range(p.size) for p in parts])):
        x = np.array([parts[j].peaks[k] for j, k in enumerate(combo)])
        rot, _ = rule.command(x)
        agent.arrays.q[i] = 0.0
        agent.arrays.q[i, int(np.argmin(np.abs(rotations - rot)))] = 1.0
    return agent


def evaluate(peaks_json: str, maps: int) -> tuple[str, float, float]:
    warnings.filterwarnings("ignore", message=".*is out of date.*")
    agent = projected(json.loads(peaks_json))
    envs = [gym.make(ENV) for _ in range(maps)]
    m = summarize(run_episodes(envs, batch_policy(agent), eval_seeds(maps, 200_000), True), True)

    return peaks_json, m["success_rate"], m["collision_rate"]


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("peaks", nargs="+", help="JSON peak overrides ({} = the v1 preset)")
    parser.add_argument("--maps", type=int, default=100)
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    with ProcessPoolExecutor(args.workers) as pool:
        for peaks, success, collision in pool.map(
            evaluate, args.peaks, [args.maps] * len(args.peaks)
        ):
            print(f"success {success:.0%}  collisions {collision:.0%}  peaks {peaks}")
