"""Screen: the fusion's commitment turning away from the nearer side, as avoidance's does.

The fused v1 preset's commitment takes the rules' turn when the front closes (if it is at
least the smallest candidate turn, else the goal's side); avoidance's turns away from the
nearer side whatever the rules elect (:mod:`facl_nav.agents.commitment`). This screen reads
the fused v1 models of ``escape_screen.py`` (``--models``; learned there if missing) both
ways, with the escape readout of the preset, on the 100 held-out maps and the concave trap
(as in ``learn_facl.py``). One JSON line per seed and direction to stdout and ``--out``.

Usage::

    python benchmarks/screens/fused_direction_screen.py --seeds 0,1,2,3,4,7,9
"""

from __future__ import annotations

import argparse
import json
import sys
import warnings
from pathlib import Path

import facl_nav  # noqa: F401  (registers the ids)
from facl_nav.evaluation import batch_policy

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from common import (  # noqa: E402
    DEFAULT_STEPS,
    MODELS,
    direction_rule,
    evaluate,
    evaluate_u,
    trained,
)

ENV_ID = "facl_nav/FusedNavigation-v1"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", default="0,1,2,3", help="comma-separated training seeds")
    parser.add_argument("--episodes", type=int, default=100, help="maps and U starts per seed")
    parser.add_argument("--models", type=Path, default=MODELS)
    parser.add_argument(
        "--out", type=Path, default=Path("benchmarks/results/screens/fused_direction.jsonl")
    )
    args = parser.parse_args()
    warnings.filterwarnings("ignore", message=".*is out of date.*")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    for seed in (int(s) for s in args.seeds.split(",")):
        policy = batch_policy(trained(ENV_ID, seed, args.models, DEFAULT_STEPS["fused"]))
        for direction in ("rules", "nearer"):
            with direction_rule(direction):
                maps = evaluate(policy, ENV_ID, args.episodes)
                u = evaluate_u(policy, ENV_ID, args.episodes)
            line = {
                "seed": seed,
                "direction": direction,
                "success_rate": maps["success_rate"],
                "collision_rate": maps["collision_rate"],
                "u_success_rate": u["success_rate"],
            }
            print(json.dumps(line), flush=True)
            with args.out.open("a") as f:
                f.write(json.dumps(line) + "\n")


if __name__ == "__main__":
    main()
