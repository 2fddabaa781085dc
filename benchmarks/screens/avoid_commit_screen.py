"""Screen: the avoidance commitment's front distance and direction (readout only, no training).

For each seed, FACL learns ObstacleAvoidance-v1 with its preset (50,000 steps; the models are
kept in ``--models`` and reused); then its greedy policy is read with the committed readout at
each variant and evaluated as ``learn_facl.py`` does: the two traps (``tight_corner``,
``u_dead_end``: escaped or not) and the 100 held-out random maps (the fraction of 1,000-step
episodes without a collision). A variant is a JSON object with ``commit_front_m`` (m) and
``direction``: ``"nearer"`` (the direction taken when the front closes is away from the nearer
side: the commitment of :mod:`facl_nav.agents.commitment`) or ``"rules"`` (the rules' turn if
it is at least the smallest candidate turn, else away from the nearer side: the commitment
before the tight-corner fix). Training does not depend on the readout, so one model per seed
serves every variant. One JSON line per seed and variant goes to stdout and to ``--out``.

Usage::

    python benchmarks/screens/avoid_commit_screen.py --seeds 0-9 \
        --variants '[{"commit_front_m": 0.45, "direction": "rules"}]'
    python benchmarks/screens/avoid_commit_screen.py --table   # the markdown table of --out
"""

from __future__ import annotations

import argparse
import json
import sys
import warnings
from dataclasses import replace
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import facl_nav  # noqa: F401  (registers the ids)
from facl_nav.agents.commands import evaluate_agent
from facl_nav.agents.facl import FACL
from facl_nav.evaluation import EVAL_SEED_BASE, batch_policy, evaluate_env_id

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from common import DEFAULT_STEPS, MODELS, direction_rule, escaped, trained  # noqa: E402

ENV_ID = "facl_nav/ObstacleAvoidance-v1"
TRAPS = ("tight_corner", "u_dead_end")


def screen(agent: FACL, variant: dict[str, Any], episodes: int) -> dict[str, Any]:
    """The traps and the held-out maps under one variant's readout."""
    agent.params = replace(agent.params, commit_front_m=float(variant["commit_front_m"]))
    out: dict[str, Any] = {}
    with direction_rule(variant.get("direction", "nearer")):
        for name in TRAPS:
            _, runs = evaluate_agent(agent, gym.make(ENV_ID, scenario=name), [EVAL_SEED_BASE])
            result, path = runs[0]
            out[f"{name}_escaped"] = escaped(name, path.xy, result.outcome == "collision")
        summary = evaluate_env_id(ENV_ID, batch_policy(agent), episodes)[0]
    out["collision_free"] = summary["success_rate"]
    return out


def table(lines: list[dict[str, Any]]) -> str:
    """Per variant: seeds whose trap was escaped, collision-free median [range]."""
    by: dict[str, list[dict[str, Any]]] = {}
    for line in lines:
        by.setdefault(json.dumps(line["variant"], sort_keys=True), []).append(line)
    rows = ["| variant | seeds | tight corner | U dead end | collision-free, median [range] |"]
    rows.append("|---|---|---|---|---|")
    for key, group in by.items():
        free = [g["collision_free"] for g in group]
        corner = sum(g["tight_corner_escaped"] for g in group)
        u = sum(g["u_dead_end_escaped"] for g in group)
        rows.append(
            f"| `{key}` | {len(group)} | {corner} | {u} | {100 * np.median(free):.1f} %"
            f" [{100 * min(free):.0f}-{100 * max(free):.0f}] |"
        )
    return "\n".join(rows)


def seed_list(text: str) -> list[int]:
    """``"0-9"`` or ``"0,3,5"``."""
    if "-" in text:
        lo, hi = text.split("-")
        return list(range(int(lo), int(hi) + 1))
    return [int(s) for s in text.split(",")]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", type=seed_list, default=seed_list("0-9"))
    parser.add_argument("--variants", type=json.loads, default=[{"commit_front_m": 0.45}])
    parser.add_argument("--episodes", type=int, default=100, help="held-out maps per seed")
    parser.add_argument("--steps", type=int, default=DEFAULT_STEPS["avoid"])
    parser.add_argument("--models", type=Path, default=MODELS)
    parser.add_argument(
        "--out", type=Path, default=Path("benchmarks/results/screens/avoid_commit.jsonl")
    )
    parser.add_argument("--table", action="store_true", help="print --out as a table")
    args = parser.parse_args()
    if args.table:
        print(table([json.loads(line) for line in args.out.read_text().splitlines()]))
        return
    warnings.filterwarnings("ignore", message=".*is out of date.*")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    for seed in args.seeds:
        agent = trained(ENV_ID, seed, args.models, args.steps)
        for variant in args.variants:
            line = {"seed": seed, "variant": variant, **screen(agent, variant, args.episodes)}
            print(json.dumps(line), flush=True)
            with args.out.open("a") as f:
                f.write(json.dumps(line) + "\n")


if __name__ == "__main__":
    main()
