"""Screen: what the oracle achieves on the indoor floors when the v1 action limits are relaxed.

The question (issue: "if the oracle shows that the v1 action is what keeps every agent below
the targets (95 % on floors), a v2 whose action lets a good controller through doors is in
scope"): is it the action, 20 deg/s of rotation with the translation imposed by the frontal
law (a 1 m turning circle at full speed), that keeps a controller from the doors?

Each variant sets the fused task's action options (:class:`~facl_nav.envs.task_config.
TaskConfig` ``max_rotation_deg_s`` and ``turn_slowdown``, given to ``gym.make``; where this
checkout's TaskConfig lacks them, a throwaway subclass of the task does the same): the
continuous action's component 0 in [-1, 1] scales to ``top`` deg/s (20, 40, 60), and the
translation is the frontal law (``frontal``), or (``turn``) the frontal law times
``1 - |rotation| / top`` (a full-rate command turns on the spot, as the P2-DX can). The env,
its reward and its spaces are otherwise IndoorNavigation-v1's; (60, ``turn``) is
IndoorNavigation-v2. The oracle (:mod:`facl_nav.agents.oracle`) reads the limits from the
task (:class:`~facl_nav.agents.oracle.ActionLimits`), so its pure pursuit and its safety
layer's model follow the variant. Two followers per variant: the oracle as it is, and its
pure pursuit alone (no safety layer, no replanning: what a plain path follower gets).

One JSON line per (variant, follower) to stdout and ``--out``.

Usage::

    python benchmarks/screens/oracle_action_screen.py                # evaluation seeds
    python benchmarks/screens/oracle_action_screen.py --seed-base 200000 --episodes 50
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
import warnings
from pathlib import Path
from typing import Any

import gymnasium as gym

import facl_nav  # noqa: F401  (registers the ids)
from facl_nav.agents.oracle import Oracle, wrap_env
from facl_nav.envs.task_config import TaskConfig
from facl_nav.envs.tasks import AVOID_ROTATIONS_DEG_S, Command, FusedNavigation
from facl_nav.evaluation import (
    EVAL_SEED_BASE,
    batch_policy,
    default_shortest_path_fn,
    eval_seeds,
    run_episodes,
    summarize,
)

ENV_ID = "facl_nav/IndoorNavigation-v1"
#: Translation laws: the turn slowdown s of ``frontal law * (1 - s * |rotation| / top)``.
LAWS = {"frontal": 0.0, "turn": 1.0}
#: (top rotation deg/s, translation law) of each variant; (20, "frontal") is v1.
VARIANTS = tuple((top, law) for law in LAWS for top in (20.0, 40.0, 60.0))
#: follower name -> (wrap_env kwargs, Oracle kwargs).
FOLLOWERS = {
    "oracle": ({}, {}),
    "pure_pursuit": ({"replan": False, "safety": False}, {"safety": False}),
}
#: Does this checkout's TaskConfig take the action options?
ACTION_OPTIONS = {"max_rotation_deg_s", "turn_slowdown"} <= {
    f.name for f in dataclasses.fields(TaskConfig)
}


def variant_task(top_deg_s: float, slowdown: float) -> type[FusedNavigation]:
    """A throwaway fused task whose top rotation is ``top_deg_s`` and whose frontal law is
    slowed by ``slowdown`` times the commanded turn's share of the top (for a TaskConfig
    without the action options)."""
    scale = top_deg_s / max(AVOID_ROTATIONS_DEG_S)

    class Variant(FusedNavigation):
        turn_slowdown = slowdown  # read by facl_nav.agents.oracle.ActionLimits.of

        @property
        def rotations_deg_s(self) -> tuple[float, ...]:
            return tuple(r * scale for r in AVOID_ROTATIONS_DEG_S)

        def decode_action(self, action: Any) -> Command:
            command = super().decode_action(action)
            factor = 1.0 - slowdown * abs(command.rot_deg_s) / top_deg_s
            return Command(command.rot_deg_s, command.trans_mm_s * factor)

    return Variant


def make_env(top_deg_s: float, law: str, **wrap: Any) -> gym.Env:
    """An IndoorNavigation-v1 env with the variant's action, wrapped for the oracle."""
    if ACTION_OPTIONS:
        env = gym.make(ENV_ID, max_rotation_deg_s=top_deg_s, turn_slowdown=LAWS[law])
    else:
        env = gym.make(ENV_ID)
        env.unwrapped._task.__class__ = variant_task(top_deg_s, LAWS[law])
    return wrap_env(env, **wrap)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--seed-base", type=int, default=EVAL_SEED_BASE)
    parser.add_argument("--followers", default=",".join(FOLLOWERS))
    parser.add_argument(
        "--variants",
        default=",".join(f"{top:g}:{law}" for top, law in VARIANTS),
        help="comma-separated TOP:LAW, e.g. 20:frontal,60:turn",
    )
    parser.add_argument(
        "--out", type=Path, default=Path("benchmarks/results/screens/oracle_action.jsonl")
    )
    args = parser.parse_args()
    warnings.filterwarnings("ignore", message=".*is out of date.*")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    seeds = eval_seeds(args.episodes, args.seed_base)
    for follower in args.followers.split(","):
        wrap, agent_kwargs = FOLLOWERS[follower]
        for variant in args.variants.split(","):
            top, law = float(variant.split(":")[0]), variant.split(":")[1]
            envs = [make_env(top, law, **wrap) for _ in seeds]
            agent = Oracle(envs[0], **agent_kwargs)
            began = time.perf_counter()
            results = run_episodes(
                envs, batch_policy(agent), seeds, True, default_shortest_path_fn()
            )
            metrics = summarize(results, True)
            line = {
                "env_id": ENV_ID,
                "seeds": f"{seeds[0]}-{seeds[-1]}",
                "follower": follower,
                "top_rot_deg_s": top,
                "law": law,
                **{
                    k: metrics[k] for k in ("success_rate", "collision_rate", "timeout_rate", "spl")
                },
                "mean_time_to_goal_s": metrics["mean_time_to_goal_s"],
                "failures": [(r.seed, r.outcome) for r in results if r.outcome != "success"],
                "wall_s": round(time.perf_counter() - began, 1),
            }
            print(json.dumps(line), flush=True)
            with args.out.open("a") as f:
                f.write(json.dumps(line) + "\n")
            for env in envs:
                env.close()


if __name__ == "__main__":
    main()
