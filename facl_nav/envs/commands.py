"""``facl-nav render``: draw a scenario, optionally after a scripted drive, to a PNG."""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from facl_nav.cli_types import scenario_arg, scenario_text
from facl_nav.envs.scenarios import SCENARIOS

#: Exit codes of ``facl-nav render`` (its ``--help`` epilog).
EXIT_CODES: dict[str, dict[int, str]] = {
    "render": {
        0: "the PNG is written",
        2: "bad arguments, or the 'render' extra (pygame) is missing",
    }
}


def scripted_rotation(obs: np.ndarray) -> float:
    """A hand-written reactive policy for the fused observation (action in [-1, 1]):
    turn away from the nearer side when something is within 1 m, else towards the goal."""
    right, left = min(obs[0], obs[1]), min(obs[2], obs[3])
    if min(right, left) < 1.0:
        return 1.0 if right < left else -1.0
    return float(np.clip(obs[4] / 0.5, -1.0, 1.0))


def render_scenario(
    scenario: str | dict, out: Path, steps: int, seed: int, frame_only: bool = False
) -> Path:
    """Run the scripted policy for ``steps`` steps (0.1 s each) in the fused env on
    ``scenario`` and save the frame to ``out``: on axes in metres with a legend
    (:func:`facl_nav.envs.render.save_frame_figure`), or the bare ``rgb_array`` frame."""
    import gymnasium as gym

    import facl_nav  # noqa: F401  (registers the ids)
    from facl_nav.envs.render import save_frame_figure

    env = gym.make("facl_nav/FusedNavigation-v0", scenario=scenario, render_mode="rgb_array")
    obs, _ = env.reset(seed=seed)
    for _ in range(steps):
        obs, _, terminated, truncated, _ = env.step(np.array([scripted_rotation(obs)]))
        if terminated or truncated:
            break
    out.parent.mkdir(parents=True, exist_ok=True)
    if frame_only:
        from PIL import Image

        Image.fromarray(env.render()).save(out)
    else:
        taken = env.unwrapped.episode_steps
        name = scenario_text(scenario) or scenario.get("name", "scenario")
        title = f"{name}, seed {seed}: after {taken} scripted steps ({taken / 10:g} s)"
        save_frame_figure(env, out, title)
    env.close()
    return out


def _run(args: argparse.Namespace) -> int:
    from facl_nav.cli import require_extra

    require_extra("pygame", "render", "drawing a frame")
    if args.steps < 0:
        args._parser.error(f"--steps must be >= 0, got {args.steps}")
    path = render_scenario(args.scenario, args.out, args.steps, args.seed, args.frame_only)
    print(f"wrote {path}")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``render`` subcommand."""
    p = sub.add_parser(
        "render",
        help="draw a scenario (after a scripted drive) to a PNG",
        description="Drive the fused task's robot on a scenario with a hand-written rule"
        " (turn away from the nearer side within 1 m, else towards the goal) for --steps"
        " steps of 0.1 s, then draw the map, the robot, its sonar cones, its path, the start"
        " and the goal to a PNG on axes in metres, with a legend. Needs the 'render' extra"
        " (pip install 'facl-nav[render]').",
    )
    p.add_argument(
        "--scenario",
        default="u_dead_end",
        type=scenario_arg,
        help=f"the map to draw: {', '.join(SCENARIOS)} ('random': a seeded random cluttered"
        " map; 'indoor': a seeded indoor floor), or a scenario file NAME.json",
    )
    p.add_argument("--out", type=Path, default=Path("frame.png"), help="PNG to write")
    p.add_argument(
        "--steps", type=int, default=0, help="scripted steps (0.1 s each) before drawing"
    )
    p.add_argument(
        "--seed",
        type=int,
        default=0,
        help="seed of the reset (the map of 'random' or 'indoor', and any drawn start or goal)",
    )
    p.add_argument(
        "--frame-only",
        action="store_true",
        help="write the bare rgb_array frame (pixels, no axes or legend)",
    )
    p.set_defaults(func=_run, _parser=p)
