"""Screen: the escape readout's constants on the fused v1 rules (readout only, no training).

For each seed, FACL learns FusedNavigation-v1 with its preset (300,000 steps on the random
maps, and 100,000 on the paper's ``cluttered`` map; the models are kept in ``--models`` and
reused); then its greedy policy is read with the committed readout (the escape off) and
with the escape readout at each variant of the escape's constants
(:mod:`facl_nav.agents.commitment`: ``ESCAPE_FRONT_M``, ``ESCAPE_GOAL_AHEAD_DEG``,
``ESCAPE_SIDE_DEG``, ``ESCAPE_LEAVE_M``, ``ESCAPE_GIVE_UP_M``; a variant is a JSON object of
some of them) and evaluated on the concave trap (the ``u_dead_end`` map from 100 starts in
front of the U, as in ``learn_facl.py``), the 100 held-out maps and the paper's protocol
(the ``cluttered`` map with sonar noise, as in ``paper_protocol.py``). The training does not
depend on the readout, so one model per seed serves every variant. One JSON line per seed
and variant goes to stdout and to ``--out``.

Usage::

    python benchmarks/screens/escape_screen.py --seeds 0,1,2,3 \
        --variants '[{}, {"ESCAPE_GIVE_UP_M": 1e9}, {"ESCAPE_LEAVE_M": 0.1}]'
    python benchmarks/screens/escape_screen.py --table   # the markdown table of --out
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import warnings
from pathlib import Path
from typing import Any

import gymnasium as gym

import facl_nav  # noqa: F401  (registers the ids)
from facl_nav.agents import commitment
from facl_nav.agents.facl import FACL
from facl_nav.evaluation import batch_policy, eval_seeds, run_episodes, summarize

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from common import MODELS, NOISE, evaluate_u, trained  # noqa: E402

ENV_ID = "facl_nav/FusedNavigation-v1"
PROTOCOL_STEPS = 100_000
#: A variant's value from which a constant is off (an escape that never ends or always starts).
OFF = 1e8
CONSTANTS = (
    "ESCAPE_FRONT_M",
    "ESCAPE_GOAL_AHEAD_DEG",
    "ESCAPE_SIDE_DEG",
    "ESCAPE_LEAVE_M",
    "ESCAPE_GIVE_UP_M",
)


def evaluate(agent: FACL, protocol: FACL, readout: str, episodes: int) -> dict[str, float]:
    """Success rates on the U trap, the held-out maps (``agent``) and the paper's protocol
    (``protocol``), both read with ``readout``."""
    for a in (agent, protocol):
        a.params = dataclasses.replace(a.params, greedy_readout=readout)
    u = evaluate_u(batch_policy(agent), ENV_ID, episodes)["success_rate"]
    envs = [gym.make(ENV_ID) for _ in range(episodes)]
    maps = summarize(run_episodes(envs, batch_policy(agent), eval_seeds(episodes), True), True)
    envs = [gym.make(ENV_ID, scenario="cluttered", **NOISE) for _ in range(episodes)]
    paper = summarize(run_episodes(envs, batch_policy(protocol), eval_seeds(episodes), True), True)
    return {"u": u, "maps": maps["success_rate"], "protocol": paper["success_rate"]}


def label(row: dict[str, Any]) -> str:
    """A row's variant as a table label."""
    if row["readout"] == "committed":
        return "the commitment alone (no escape)"
    if not row["variant"]:
        return "**the escape, as adopted**"
    return ", ".join(
        f"`{k}` off" if v >= OFF else f"`{k}={v:g}`" for k, v in row["variant"].items()
    )


def table(path: Path) -> str:
    """The markdown table of a screen's JSON lines: success per seed (%), one row per
    variant, seeds in the order first met (a variant and seed recorded twice: the last)."""
    rows = [json.loads(line) for line in path.read_text().splitlines() if line.strip()]
    cells: dict[str, dict[int, dict[str, Any]]] = {}
    for row in rows:
        cells.setdefault(label(row), {})[row["seed"]] = row
    seeds = list(dict.fromkeys(row["seed"] for row in rows))
    lines = [
        f"| variant | U trap, seeds {', '.join(map(str, seeds))} | held-out maps | "
        "the paper's protocol |",
        "|---|---|---|---|",
    ]
    for name, by_seed in cells.items():
        parts = [
            " / ".join(f"{100 * by_seed[s][key]:.0f}" if s in by_seed else "-" for s in seeds)
            for key in ("u", "maps", "protocol")
        ]
        lines.append(f"| {name} | " + " | ".join(parts) + " |")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", default="0,1,2,3", help="comma-separated training seeds")
    parser.add_argument("--variants", type=json.loads, default=[{}], help="JSON list")
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--steps", type=int, default=300_000)
    parser.add_argument("--models", type=Path, default=MODELS)
    parser.add_argument("--out", type=Path, default=Path("benchmarks/results/screens/escape.jsonl"))
    parser.add_argument("--table", action="store_true", help="print --out as a table")
    args = parser.parse_args()
    if args.table:
        print(table(args.out))
        return
    warnings.filterwarnings("ignore", message=".*is out of date.*")
    defaults = {name: getattr(commitment, name) for name in CONSTANTS}
    for variant in args.variants:
        unknown = sorted(set(variant) - set(CONSTANTS))
        if unknown:
            parser.error(f"unknown constant(s) {unknown}; allowed: {', '.join(CONSTANTS)}")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    with args.out.open("a") as out:
        for seed in (int(s) for s in args.seeds.split(",")):
            agent = trained(ENV_ID, seed, args.models, args.steps)
            protocol = trained(ENV_ID, seed, args.models, PROTOCOL_STEPS, "cluttered")
            cases: list[tuple[str, dict[str, Any]]] = [("committed", {})]
            cases += [("escape", variant) for variant in args.variants]
            for readout, variant in cases:
                for name in CONSTANTS:
                    setattr(commitment, name, variant.get(name, defaults[name]))
                row: dict[str, Any] = {"seed": seed, "readout": readout, "variant": variant}
                row.update(evaluate(agent, protocol, readout, args.episodes))
                print(json.dumps(row), flush=True)
                out.write(json.dumps(row) + "\n")
            for name, value in defaults.items():
                setattr(commitment, name, value)


if __name__ == "__main__":
    main()
