"""``facl-nav render``: draw a scenario, optionally after a scripted drive, to a PNG."""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from facl_nav.envs.scenarios import SCENARIOS


def scripted_rotation(obs: np.ndarray) -> float:
    """A hand-written reactive policy for the fused observation (action in [-1, 1]):
    turn away from the nearer side when something is within 1 m, else towards the goal."""
    right, left = min(obs[0], obs[1]), min(obs[2], obs[3])
    if min(right, left) < 1.0:
        return 1.0 if right < left else -1.0
    return float(np.clip(obs[4] / 0.5, -1.0, 1.0))


def render_scenario(scenario: str, out: Path, steps: int, seed: int) -> Path:
    """Run the scripted policy for ``steps`` steps in the fused env and save the frame."""
    import gymnasium as gym
    from PIL import Image

    import facl_nav  # noqa: F401  (registers the ids)

    env = gym.make("facl_nav/FusedNavigation-v0", scenario=scenario, render_mode="rgb_array")
    obs, _ = env.reset(seed=seed)
    for _ in range(steps):
        obs, _, terminated, truncated, _ = env.step(np.array([scripted_rotation(obs)]))
        if terminated or truncated:
            break
    out.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(env.render()).save(out)
    env.close()
    return out


def _run(args: argparse.Namespace) -> int:
    path = render_scenario(args.scenario, args.out, args.steps, args.seed)
    print(f"wrote {path}")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``render`` subcommand."""
    p = sub.add_parser("render", help="draw a scenario (after a scripted drive) to a PNG")
    p.add_argument("--scenario", default="u_dead_end", choices=SCENARIOS)
    p.add_argument("--out", type=Path, default=Path("frame.png"), help="PNG to write")
    p.add_argument("--steps", type=int, default=0, help="scripted steps before drawing (0.1 s)")
    p.add_argument("--seed", type=int, default=0)
    p.set_defaults(func=_run)
