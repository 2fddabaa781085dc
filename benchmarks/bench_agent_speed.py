"""FACL speed: act + learn per step on the 216-rule fusion system, and training throughput.

1. *Per step*: the agent's ``step`` (learn from one transition, elect and infer the next
   action) fed a recorded stream of FusedNavigation observations, numba path and numpy
   reference path; median over blocks of steps (microseconds per step).
2. *Training*: ``FACL.learn`` and SB3 PPO's ``learn`` (the project's hyperparameter table,
   :mod:`facl_nav.agents.baselines`) for the same number of env steps on
   ``facl_nav/FusedNavigation-v0``, in the same process; steps per second and their ratio.

Goals (the issue): per step at most 30 us (median); FACL training at least 3x PPO's.

Usage::

    python benchmarks/bench_agent_speed.py [--blocks 30] [--block-steps 2000]
        [--train-steps 20000] [--out benchmarks/results/agent_speed.json]
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

import facl_nav  # noqa: F401
from facl_nav.agents.facl import FACL

FUSED = "facl_nav/FusedNavigation-v0"


def record_observations(n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Observations, rewards and episode ends of a FACL run on the fused env (untimed)."""
    env = gym.make(FUSED)
    agent = FACL(env, seed=seed)
    obs_list, rewards, ends = [], [], []

    def cb(locals_, globals_):
        obs_list.append(np.asarray(locals_["obs"], dtype=np.float32))
        rewards.append(float(locals_["reward"]))
        ends.append(bool(locals_["terminated"]))
        return True

    agent.learn(n, callback=cb)
    return np.array(obs_list), np.array(rewards), np.array(ends)


def per_step_us(fast: bool, obs, rewards, blocks: int, block_steps: int) -> dict:
    """Median and quartiles of the per-step time (us) of ``FACL.step`` over blocks."""
    agent = FACL(gym.make(FUSED), seed=1, fast=fast)
    agent.begin(obs[0])
    agent.step(rewards[0], obs[1], False, False)  # compile / warm up
    n = len(obs)
    times = []
    k = 2
    for _ in range(blocks):
        t0 = time.perf_counter()
        for _ in range(block_steps):
            agent.step(rewards[k], obs[k], False, False)
            k = k + 1 if k + 1 < n else 2
        times.append((time.perf_counter() - t0) / block_steps * 1e6)
    q1, med, q3 = (float(v) for v in np.percentile(times, [25, 50, 75]))
    return {"median_us": med, "q1_us": q1, "q3_us": q3, "blocks": blocks,
            "block_steps": block_steps}  # fmt: skip


def train_rate_facl(steps: int, seed: int) -> float:
    env = gym.make(FUSED)
    agent = FACL(env, seed=seed)
    agent.learn(500)  # compile outside the timing
    t0 = time.perf_counter()
    agent.learn(steps)
    return steps / (time.perf_counter() - t0)


def train_rate_ppo(steps: int, seed: int) -> tuple[float, dict]:
    from facl_nav.agents.baselines import baseline_info, make_baseline

    model = make_baseline("ppo", FUSED, seed=seed)
    t0 = time.perf_counter()
    model.learn(steps)
    rate = model.num_timesteps / (time.perf_counter() - t0)
    return rate, baseline_info(model)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--blocks", type=int, default=30)
    parser.add_argument("--block-steps", type=int, default=2000)
    parser.add_argument("--numpy-blocks", type=int, default=5)
    parser.add_argument("--train-steps", type=int, default=20000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=Path("benchmarks/results/agent_speed.json"))
    args = parser.parse_args()

    obs, rewards, _ = record_observations(20000, seed=args.seed)
    fast = per_step_us(True, obs, rewards, args.blocks, args.block_steps)
    ref = per_step_us(False, obs, rewards, args.numpy_blocks, 500)
    print(f"act+learn, 216 rules x 5 actions: numba {fast['median_us']:.1f} us/step median"
          f" (IQR {fast['q1_us']:.1f}-{fast['q3_us']:.1f}); numpy reference"
          f" {ref['median_us']:.1f} us/step")  # fmt: skip

    facl_rate = train_rate_facl(args.train_steps, args.seed)
    ppo_rate, ppo_info = train_rate_ppo(args.train_steps, args.seed)
    ratio = facl_rate / ppo_rate
    print(f"training on {FUSED}: FACL {facl_rate:,.0f} steps/s, PPO {ppo_rate:,.0f} steps/s,"
          f" ratio {ratio:.1f}x")  # fmt: skip

    result = {
        "machine": {"python": platform.python_version(), "machine": platform.machine()},
        "per_step_numba": fast,
        "per_step_numpy": ref,
        "train_steps": args.train_steps,
        "facl_steps_per_s": facl_rate,
        "ppo_steps_per_s": ppo_rate,
        "facl_over_ppo": ratio,
        "ppo_info": json.loads(json.dumps(ppo_info, default=str)),
        "goals": {"per_step_us_max": 30.0, "ratio_min": 3.0},
        "met": {"per_step": bool(fast["median_us"] <= 30.0), "ratio": bool(ratio >= 3.0)},
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
