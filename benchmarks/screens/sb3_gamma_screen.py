"""Screen: an SB3 agent on FusedNavigation-v1 with another discount than its table's.

The fused v1 reward pays up to 0.7 per step (the goal term, turning towards the goal, with
the avoidance term silent) and 10 once on arrival. An agent that discounts by gamma values
circling the goal forever at 0.7 / (1 - gamma) and arriving at about 10: arriving is the
better of the two only for gamma < 0.93. FACL's (the paper's) gamma is 0.9; the SB3 table
(``facl_nav/agents/baselines.py``) gives PPO and DQN 0.99 on the goal-directed tasks. This
trains one agent with the table's hyperparameters but ``gamma``, and evaluates its greedy
policy after each chunk on held-out maps (``reset(seed=100000 + k)``, the evaluation
module's seeds), one JSON line per evaluation on stdout.

Usage::

    python benchmarks/screens/sb3_gamma_screen.py --algo ppo --gamma 0.9 --seed 0 \\
        --steps 400000 --chunks 4 --episodes 50
"""

from __future__ import annotations

import argparse
import json
import time

import gymnasium as gym

import facl_nav  # noqa: F401  (registers the ids)
from facl_nav.agents.baselines import action_type, make_baseline
from facl_nav.bench.agents import get_agent
from facl_nav.evaluation import batch_policy, eval_seeds, run_episodes, summarize

ENV_ID = "facl_nav/FusedNavigation-v1"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--algo", choices=("ppo", "dqn"), default="ppo")
    parser.add_argument("--gamma", type=float, required=True)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--steps", type=int, default=400_000)
    parser.add_argument("--chunks", type=int, default=4, help="evaluations, evenly spaced")
    parser.add_argument("--episodes", type=int, default=50, help="held-out maps per evaluation")
    args = parser.parse_args()
    kind = action_type(args.algo, ENV_ID)
    model = make_baseline(args.algo, ENV_ID, seed=args.seed, torch_threads=1, gamma=args.gamma)
    start = time.perf_counter()
    for _ in range(args.chunks):
        model.learn(args.steps // args.chunks, reset_num_timesteps=False)
        wrap = get_agent(args.algo).wrap_eval_env  # the observations as it trained on them
        envs = [wrap(gym.make(ENV_ID, action_type=kind), ENV_ID) for _ in range(args.episodes)]
        episodes = run_episodes(envs, batch_policy(model), eval_seeds(args.episodes), True)
        metrics = summarize(episodes, True)
        print(json.dumps({
            "algo": args.algo, "gamma": args.gamma, "seed": args.seed,
            "env_steps": int(model.num_timesteps),
            "success_rate": metrics["success_rate"], "collision_rate": metrics["collision_rate"],
            "mean_return": round(metrics["mean_return"], 2),
            "wall_s": round(time.perf_counter() - start, 1),
        }), flush=True)  # fmt: skip


if __name__ == "__main__":
    main()
