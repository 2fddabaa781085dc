"""The README's indoor figure: FACL, FACL in the map supervisor, Bug2 and the oracle on the
same held-out floors.

Run:  python benchmarks/indoor_figure.py [--seed 0] [--steps 300000] [--floors 100000,100001,100002]
          [--out docs/indoor_floors.png]

FACL is trained with the preset of ``facl_nav/IndoorNavigation-v1`` (``FACL(env,
seed=SEED).learn(STEPS)``), then every agent drives each held-out floor greedily, its policy
state passed back at every step: FACL with its preset, the same rules inside the sonar map
and planner (``FACL+map``, :mod:`facl_nav.agents.mapper`), Bug2 and the oracle. Each panel
draws the floor, the start (with its heading), the goal and the four paths, each labelled
with how its episode ended.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import gymnasium as gym
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import facl_nav  # noqa: E402, F401
from facl_nav.agents.facl import FACL  # noqa: E402
from facl_nav.agents.handwritten import get_handwritten  # noqa: E402
from facl_nav.agents.mapper import MapSupervisor, wrap_env  # noqa: E402
from facl_nav.evaluation import batch_policy, run_episodes  # noqa: E402

ENV_ID = "facl_nav/IndoorNavigation-v1"
COLOURS = {
    "FACL": "tab:orange",
    "FACL+map": "tab:purple",
    "bug2": "tab:blue",
    "oracle": "tab:green",
}


def drive(agent, env: gym.Env, seed: int) -> tuple[np.ndarray, str]:
    """One greedy episode: its (x, y) path (m) and outcome."""
    result = run_episodes([env], batch_policy(agent), [seed], True)[0]
    return env.unwrapped.poses[:, :2], result.outcome


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--steps", type=int, default=300_000)
    parser.add_argument("--floors", default="100000,100001,100002")
    parser.add_argument("--out", type=Path, default=Path("docs/indoor_floors.png"))
    args = parser.parse_args()
    floors = [int(s) for s in args.floors.split(",")]
    facl = FACL(gym.make(ENV_ID), seed=args.seed).learn(args.steps)
    agents = {
        "FACL": (facl, lambda env: env),
        "FACL+map": (MapSupervisor(facl, wrap_env(gym.make(ENV_ID))), wrap_env),
    }
    for name in ("bug2", "oracle"):
        entry = get_handwritten(name)
        agents[name] = (entry.build(entry.wrap(gym.make(ENV_ID))), entry.wrap)
    fig, axes = plt.subplots(1, len(floors), figsize=(6 * len(floors), 6.2))
    for ax, seed in zip(np.atleast_1d(axes), floors):
        scenario = None
        for name, (agent, wrap) in agents.items():
            env = wrap(gym.make(ENV_ID))
            path, outcome = drive(agent, env, seed)
            scenario = env.unwrapped.scenario
            ax.plot(path[:, 0], path[:, 1], color=COLOURS[name], lw=1.6,
                    label=f"{name}: {outcome} ({len(path) - 1} steps)")  # fmt: skip
        for poly in scenario.obstacles:
            ax.fill(poly[:, 0], poly[:, 1], color="0.15")
        x0, y0, x1, y1 = scenario.bounds
        ax.plot([x0, x1, x1, x0, x0], [y0, y0, y1, y1, y0], color="0.15", lw=2)
        sx, sy, th = scenario.start
        ax.plot(sx, sy, "o", color="k", ms=7, label="start")
        ax.arrow(sx, sy, 0.6 * np.cos(th), 0.6 * np.sin(th), width=0.05, color="k")
        ax.add_patch(
            plt.Circle(scenario.goal, 0.3, color="tab:red", alpha=0.5, label="goal (0.3 m)")
        )
        ax.set_title(f"held-out floor {seed}")
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        ax.set_aspect("equal")
        ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.1), fontsize=8, ncol=2)
    fig.suptitle(
        f"{ENV_ID}: FACL (seed {args.seed}, {args.steps:,} steps) alone and in the map "
        "supervisor, Bug2, the oracle"
    )
    fig.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=80)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
