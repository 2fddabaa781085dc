"""The markdown tables of benchmarks/RESULTS.md's v1 sections, from the recorded JSON.

Reads the records that ``benchmarks/learn_facl.py`` wrote (v0, v1 and the ablations under
``benchmarks/results/ablation/``) and prints the tables: v0 against v1 per behaviour, the
ablation of each v1 departure and of the paper's mechanisms. Each cell is the median over
seeds (IQR) [range]; nothing here is measured, only formatted.

Usage::

    python benchmarks/v1_tables.py [--results benchmarks/results]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np

BEHAVIOURS = {"goal": "goal seeking", "avoid": "obstacle avoidance", "fused": "fusion"}
ENV = {"goal": "GoalSeeking", "avoid": "ObstacleAvoidance", "fused": "FusedNavigation"}

#: Ablation record -> (behaviour, what is switched off).
ABLATIONS = {
    "fused_no_range": ("fused", "`avoidance_range=None` (the avoidance term at any distance)"),
    "fused_no_goal_first": ("fused", "`goal_first=False`"),
    "fused_paper_goal_term": ("fused", '`goal_reward_mode="paper"`'),
    "fused_no_success": ("fused", "`success_reward=0`"),
    "fused_no_collision": ("fused", "`collision_reward=0`"),
    "fused_no_min_turn": ("fused", "`min_turn_deg_s=0`"),
    "fused_no_min_turn_no_goal_first": (
        "fused",
        "`min_turn_deg_s=0` and `goal_first=False` together (the two that pay least alone)",
    ),
    "fused_paper_fronts": ("fused", "fused fronts at the v0 peaks 0.5 / 1.8 m (FACL preset)"),
    "fused_paper_bearing": ("fused", "fused bearing sets at the v0 peaks +-45 deg (FACL preset)"),
    "fused_paper_sides": (
        "fused",
        "fused side sets at the v0 peaks 0.35 / 0.8 / 1.6 m (FACL preset)",
    ),
    "fused_committed_readout": (
        "fused",
        'the escape off: the committed readout (`greedy_readout="committed"`, FACL preset)',
    ),
    "fused_weighted_readout": (
        "fused",
        'the paper\'s greedy readout, the weighted sum (4) (`greedy_readout="weighted"`, FACL '
        "preset)",
    ),
    "goal_no_idle": ("goal", "`idle_reward=0` (the paper's still case)"),
    "goal_no_speed_scale": ("goal", "`speed_scaled_alignment=False`"),
    "goal_paper_s_p": ("goal", "`s_p=0.1` (the paper's, FACL preset)"),
    "avoid_no_min_turn": ("avoid", "`min_turn_deg_s=0`"),
    "avoid_no_escape": ("avoid", "`escape_speed_mm_s=None`"),
    "avoid_no_collision": ("avoid", "`collision_reward=0`"),
    "avoid_paper_reward": (
        "avoid",
        "the paper's reward: the three departures above off together (FACL preset kept)",
    ),
    "avoid_weighted_readout": (
        "avoid",
        'the paper\'s greedy readout, the weighted sum (4) (`greedy_readout="weighted"`, FACL '
        "preset)",
    ),
    "avoid_commit_040": ("avoid", "the commitment under 0.4 m (`commit_front_m=0.4`, FACL preset)"),
}
MECHANISMS = {
    "mech_no_residual": "Baird's residual off (`residual=False`: plain TD(lambda))",
    "mech_no_dbd": "Delta-Bar-Delta off (`delta_bar_delta=False`: beta fixed at beta0)",
    "mech_no_directed": "directed exploration off (`directed=False`)",
}


def cell(rows: list[dict[str, Any]], key: str) -> str:
    values = [r[key] for r in rows if r.get(key) is not None]
    if not values:
        return "n/a"
    v = 100 * np.asarray(values, dtype=float)
    q1, med, q3 = np.percentile(v, [25, 50, 75])
    return f"{med:.1f} ({q1:.1f}-{q3:.1f}) [{v.min():.0f}-{v.max():.0f}]"


def rows_of(record: dict[str, Any], behaviour: str) -> list[dict[str, Any]]:
    return [r for r in record["results"] if ENV[behaviour] in r["env"]]


def columns(behaviour: str) -> list[tuple[str, str]]:
    if behaviour == "goal":
        return [("success %", "success_rate"), ("timeout %", "timeout_rate")]
    if behaviour == "avoid":
        return [("collision-free %", "success_rate")]
    return [
        ("success %", "success_rate"),
        ("collision %", "collision_rate"),
        ("noisy success %", "noisy_success_rate"),
        ("U trap success %", "u_success_rate"),
    ]


def extra(rows: list[dict[str, Any]], behaviour: str) -> list[str]:
    out = []
    if behaviour == "avoid":
        for trap in ("tight_corner", "u_dead_end"):
            out.append(f"{sum(bool(r[f'{trap}_escaped']) for r in rows)}/{len(rows)}")
    if behaviour == "goal":
        worst = min(r["success_rate"] for r in rows)
        out.append(
            f"{sum(r['success_rate'] >= 0.95 for r in rows)}/{len(rows)} (worst {worst:.0%})"
        )
    return out


def extra_heads(behaviour: str) -> list[str]:
    if behaviour == "avoid":
        return ["tight corner left", "U dead end left"]
    if behaviour == "goal":
        return ["seeds >= 95 %"]
    return []


def paired_change(rows: list[dict[str, Any]], reference: list[dict[str, Any]] | None) -> str:
    """Mean change (points) of the first metric against ``reference`` on the same seeds."""
    if not reference or rows == reference:
        return ""
    ref = {r["seed"]: r["success_rate"] for r in reference}
    pairs = [(r["success_rate"], ref[r["seed"]]) for r in rows if r["seed"] in ref]
    if not pairs:
        return "n/a"
    diff = 100 * float(np.mean([a - b for a, b in pairs]))
    return f"{diff:+.1f} ({len(pairs)} seeds)"


def table(
    title_rows: list[tuple[str, list[dict[str, Any]]]],
    behaviour: str,
    reference: list[dict[str, Any]] | None = None,
) -> str:
    """One markdown table; with ``reference`` (v1's rows) a last column gives each row's
    paired mean change of the first metric against v1."""
    heads = ["variant"] + [h for h, _ in columns(behaviour)] + extra_heads(behaviour)
    if reference:
        heads.append("change vs v1, paired mean (points)")
    lines = ["| " + " | ".join(heads) + " |", "|" + "---|" * len(heads)]
    for title, rows in title_rows:
        cells = [cell(rows, k) for _, k in columns(behaviour)] + extra(rows, behaviour)
        if reference:
            cells.append(paired_change(rows, reference))
        lines.append("| " + " | ".join([title, *cells]) + " |")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--results", type=Path, default=Path("benchmarks/results"))
    args = parser.parse_args()
    load = lambda path: json.loads(path.read_text()) if path.exists() else None  # noqa: E731
    v0, v1 = load(args.results / "learn_facl_v0.json"), load(args.results / "learn_facl_v1.json")
    for b, name in BEHAVIOURS.items():
        entries = []
        if v0:
            entries.append((f"v0 (`{ENV[b]}-v0`)", rows_of(v0, b)))
        if v1:
            entries.append((f"**v1** (`{ENV[b]}-v1`)", rows_of(v1, b)))
        for stem, (behaviour, what) in ABLATIONS.items():
            record = load(args.results / "ablation" / f"{stem}.json")
            if behaviour == b and record:
                entries.append((f"v1, {what}", rows_of(record, b)))
        for stem, what in MECHANISMS.items():
            record = load(args.results / "ablation" / f"{stem}.json")
            if record and rows_of(record, b):
                entries.append((f"v1, {what}", rows_of(record, b)))
        entries = [(title, rows) for title, rows in entries if rows]
        if not entries:
            continue
        print(f"\n#### {name}\n")
        print(table(entries, b, rows_of(v1, b) if v1 else None))
        if v1 and v1.get("rule", {}).get(b):
            rule = v1["rule"][b]
            parts = ", ".join(
                f"{k.removesuffix('_rate')} {100 * v:.0f} %"
                for k, v in rule.items()
                if k.endswith("_rate") and v is not None and k != "other_rate"
            )
            print(f"\nThe hand-written rule on the same episodes: {parts}.")


if __name__ == "__main__":
    main()
