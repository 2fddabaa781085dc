"""Statistics over a sweep's runs: summary.json and report.md.

For each env and agent, across seeds (each seed one run):

* time to competence (``summary["competence"]``, the first table of report.md): the env
  steps and the training wall time (s) at which the held-out success rate first reaches
  each of :data:`COMPETENCE_THRESHOLDS` (per run, the first evaluation whose success rate
  is at least the threshold, :func:`time_to_competence`), as IQM with a 95 %
  stratified-bootstrap interval, and how many seeds reached it. A run that never reaches
  it counts as ``+inf`` in the statistics, so the IQM is infinite when more than a quarter
  of the seeds (with fewer than 4 seeds: any) never do, and so may be an interval's upper
  end. In summary.json an infinite value is the string :data:`NEVER` (``"never"``);
  ``null`` still means "no value" (no run, or the metric is undefined). An agent that does
  not learn (the rule) is evaluated once, at step 0: it reaches a threshold at step 0 or
  never;
* final table: the IQM and 95 % stratified-bootstrap interval of every metric at the final
  evaluation (success, collision and timeout rates, mean time to goal, SPL, mean return),
  plus the env steps and training wall time;
* learning curves: the same statistic at every evaluation, against env steps and against
  wall time (the median over seeds of the training time at that evaluation);
* aggregate over all envs: IQM with intervals stratified by env;
* probability of improvement of the first agent (FACL by default) over each other agent,
  per env and averaged over envs, with stratified-bootstrap intervals, on the metrics of
  :data:`POI_METRICS` (higher is better for each).

Metrics undefined for a run (time to goal when nothing reached the goal, SPL on the
avoidance task) are left out of its statistic; ``n`` says how many runs were used.

Only records that may stand for their run are used
(:func:`facl_nav.bench.records.record_problem`: its run id and spec, status ``"ok"``, the
fields read here well formed); any other record is listed among the failed runs, an error
record with its error and another with ``error_type`` ``"InvalidRecord"`` and the reason.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from facl_nav.bench import stats
from facl_nav.bench.records import record_problem
from facl_nav.bench.runner import RunSpec, hardware_info
from facl_nav.evaluation import METRICS

#: Metrics of the final table: the evaluation metrics plus cost.
FINAL_METRICS: dict[str, str] = {**METRICS, "env_steps": "steps", "train_wall_time_s": "s"}
#: Metrics on which the probability of improvement is computed (higher is better).
POI_METRICS = ("success_rate", "spl", "mean_return")
#: Metrics drawn as learning curves.
CURVE_METRICS = ("success_rate", "collision_rate", "spl", "mean_return")
#: Held-out success rates (fractions in [0, 1]) whose first reaching is timed.
COMPETENCE_THRESHOLDS: tuple[float, ...] = (0.8, 0.9)
#: The evaluation metric that time to competence is measured on.
COMPETENCE_METRIC = "success_rate"
#: Cost keys of time to competence -> the evaluation entry's key they are read from:
#: env steps, and training wall time in seconds (evaluation time excluded).
COMPETENCE_COSTS: dict[str, str] = {"env_steps": "env_steps", "train_wall_time_s": "wall_time_s"}
#: Final metrics shown next to time to competence.
COMPETENCE_FINAL = ("success_rate", "collision_rate", "spl")
#: How summary.json and report.md write a time never reached (``+inf`` in the statistics).
NEVER = "never"

LABELS = {
    "success_rate": "success",
    "collision_rate": "collision",
    "timeout_rate": "timeout",
    "mean_time_to_goal_s": "time to goal (s)",
    "spl": "SPL",
    "mean_return": "return",
    "env_steps": "env steps",
    "train_wall_time_s": "wall time (s)",
}


def _value(x: Any) -> float:
    return float("nan") if x is None else float(x)


def _final_value(record: dict[str, Any], metric: str) -> float:
    if metric in ("env_steps", "train_wall_time_s"):
        return _value(record.get(metric))
    return _value(record["final"].get(metric))


def threshold_key(threshold: float) -> str:
    """The summary.json key of a threshold: ``0.8`` -> ``"0.8"``."""
    return f"{threshold:g}"


def time_to_competence(record: dict[str, Any], threshold: float) -> dict[str, float]:
    """The cost of a run's first evaluation whose success rate is at least ``threshold``.

    Returns ``{"env_steps": steps, "train_wall_time_s": seconds}`` (the keys of
    :data:`COMPETENCE_COSTS`), each ``+inf`` if no evaluation of ``record["evals"]``
    reaches it (see :func:`facl_nav.bench.stats.first_reach`).
    """
    evals = record["evals"]
    values = [e.get(COMPETENCE_METRIC) for e in evals]
    return {
        cost: stats.first_reach([float(e[key]) for e in evals], values, threshold)
        for cost, key in COMPETENCE_COSTS.items()
    }


def _never(x: float, cost: str) -> float | int | str:
    """A run's cost as JSON: :data:`NEVER` for ``+inf``, else env steps as an integer and
    seconds as a float."""
    if x == float("inf"):
        return NEVER
    return int(x) if cost == "env_steps" else x


def competence_of(
    recs: Sequence[dict[str, Any]], reps: int = stats.DEFAULT_REPS, seed: int = 0
) -> dict[str, Any]:
    """Time to competence of one agent on one env, from its runs' records (one per seed).

    Per threshold key (:func:`threshold_key`): ``reached`` (seeds that reached it), and
    per cost of :data:`COMPETENCE_COSTS` the IQM interval dict (``point``, ``low``,
    ``high``: a number, :data:`NEVER`, or ``None`` when there is no run; ``n``: runs) and
    ``per_seed`` (one ``{"seed", "env_steps", "train_wall_time_s"}`` per run).
    """
    out: dict[str, Any] = {}
    for threshold in COMPETENCE_THRESHOLDS:
        times = [time_to_competence(r, threshold) for r in recs]
        entry: dict[str, Any] = {
            "reached": sum(t["env_steps"] != float("inf") for t in times),
            "n_seeds": len(recs),
        }
        for cost in COMPETENCE_COSTS:
            entry[cost] = stats.stratified_bootstrap_ci(
                [[t[cost] for t in times]], reps=reps, seed=seed, keep_inf=True
            ).to_dict(infinite=NEVER)
        entry["per_seed"] = [
            {"seed": r["spec"]["seed"], **{c: _never(t[c], c) for c in COMPETENCE_COSTS}}
            for r, t in zip(recs, times, strict=True)
        ]
        out[threshold_key(threshold)] = entry
    return out


def _group(
    specs: Sequence[RunSpec], usable: dict[str, dict[str, Any]]
) -> dict[str, dict[str, list[dict[str, Any]]]]:
    """env -> agent -> the usable records, in seed order."""
    out: dict[str, dict[str, list[dict[str, Any]]]] = {}
    for spec in sorted(specs, key=lambda s: s.seed):
        env_map = out.setdefault(spec.env_id, {})
        lst = env_map.setdefault(spec.agent, [])
        if spec.run_id in usable:
            lst.append(usable[spec.run_id])
    return out


def _failure(spec: RunSpec, record: Any, problem: str) -> dict[str, Any]:
    """The ``runs.failed`` entry of a run whose record is an error or cannot be used."""
    entry = {"run_id": spec.run_id, "env_id": spec.env_id, "agent": spec.agent, "seed": spec.seed}
    own = isinstance(record, dict) and record.get("run_id") == spec.run_id
    if own and record.get("status") == "error":
        err = record.get("error") if isinstance(record.get("error"), dict) else {}
        return {**entry, "error_type": err.get("type"), "error": err.get("message")}
    return {**entry, "error_type": "InvalidRecord", "error": f"record not used: {problem}"}


def _curves(recs: list[dict[str, Any]], reps: int, seed: int) -> dict[str, Any]:
    if not recs:
        return {}
    n_points = min(len(r["evals"]) for r in recs)
    steps = [int(recs[0]["evals"][i]["env_steps"]) for i in range(n_points)]
    wall = [float(np.median([r["evals"][i]["wall_time_s"] for r in recs])) for i in range(n_points)]
    curve: dict[str, Any] = {"env_steps": steps, "wall_time_s": wall}
    for metric in METRICS:
        ivs = [
            stats.stratified_bootstrap_ci(
                [[_value(r["evals"][i].get(metric)) for r in recs]], reps=reps, seed=seed
            )
            for i in range(n_points)
        ]
        curve[metric] = {
            "iqm": [iv.to_dict()["point"] for iv in ivs],
            "low": [iv.to_dict()["low"] for iv in ivs],
            "high": [iv.to_dict()["high"] for iv in ivs],
        }
    return curve


def summarize(
    specs: Sequence[RunSpec],
    records: dict[str, dict[str, Any]],
    reps: int = stats.DEFAULT_REPS,
    seed: int = 0,
    reference: str | None = None,
    extra: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """The statistics of a sweep as a JSON-friendly dict (see the module docstring)."""
    env_ids = list(dict.fromkeys(s.env_id for s in specs))
    agents = list(dict.fromkeys(s.agent for s in specs))
    if reference is None:
        reference = "facl" if "facl" in agents else (agents[0] if agents else None)
    usable: dict[str, dict[str, Any]] = {}
    failed = []
    missing = []
    for spec in specs:
        rec = records.get(spec.run_id)
        if rec is None:
            missing.append(spec.run_id)
            continue
        problem = record_problem(rec, spec, check_identity=False)
        if problem is None:
            usable[spec.run_id] = rec
        else:
            failed.append(_failure(spec, rec, problem))
    grouped = _group(specs, usable)

    final: dict[str, Any] = {}
    curves: dict[str, Any] = {}
    competence: dict[str, Any] = {
        "metric": COMPETENCE_METRIC,
        "thresholds": list(COMPETENCE_THRESHOLDS),
        "never": NEVER,
        "by_env": {},
    }
    for env_id in env_ids:
        final[env_id] = {}
        curves[env_id] = {}
        competence["by_env"][env_id] = {}
        for agent in agents:
            recs = grouped.get(env_id, {}).get(agent, [])
            competence["by_env"][env_id][agent] = {
                "n_seeds": len(recs),
                "seeds": [r["spec"]["seed"] for r in recs],
                "evaluations": max((len(r["evals"]) for r in recs), default=0),
                "thresholds": competence_of(recs, reps, seed),
            }
            final[env_id][agent] = {
                "n_seeds": len(recs),
                "seeds": [r["spec"]["seed"] for r in recs],
                **{
                    m: stats.stratified_bootstrap_ci(
                        [[_final_value(r, m) for r in recs]], reps=reps, seed=seed
                    ).to_dict()
                    for m in FINAL_METRICS
                },
            }
            curves[env_id][agent] = _curves(recs, reps, seed)

    aggregate: dict[str, Any] = {}
    for agent in agents:
        aggregate[agent] = {
            m: stats.stratified_bootstrap_ci(
                [
                    [_final_value(r, m) for r in grouped.get(env_id, {}).get(agent, [])]
                    for env_id in env_ids
                ],
                reps=reps,
                seed=seed,
            ).to_dict()
            for m in METRICS
        }

    poi: dict[str, Any] = {}
    if reference is not None:
        for metric in POI_METRICS:
            poi[metric] = {}
            for other in agents:
                if other == reference:
                    continue
                xs = [
                    [_final_value(r, metric) for r in grouped.get(e, {}).get(reference, [])]
                    for e in env_ids
                ]
                ys = [
                    [_final_value(r, metric) for r in grouped.get(e, {}).get(other, [])]
                    for e in env_ids
                ]
                poi[metric][other] = {
                    "per_env": {
                        e: stats.probability_of_improvement_ci(
                            [x], [y], reps=reps, seed=seed
                        ).to_dict()
                        for e, x, y in zip(env_ids, xs, ys, strict=True)
                    },
                    "all": stats.probability_of_improvement_ci(
                        xs, ys, reps=reps, seed=seed
                    ).to_dict(),
                }

    ok = list(usable.values())
    hardware = ok[0].get("hardware") if ok else hardware_info()
    torch_threads = sorted(
        {r["agent_info"]["torch_threads"] for r in ok if "torch_threads" in r.get("agent_info", {})}
    )
    return {
        "created_at": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "env_ids": env_ids,
        "agents": agents,
        "reference_agent": reference,
        "bootstrap": {"reps": reps, "confidence": stats.DEFAULT_CONFIDENCE, "seed": seed},
        "hardware": hardware,
        "torch_threads": torch_threads,
        "runs": {
            "total": len(specs),
            "ok": len(specs) - len(failed) - len(missing),
            "failed": failed,
            "missing": missing,
        },
        "competence": competence,
        "final": final,
        "aggregate": aggregate,
        "probability_of_improvement": poi,
        "curves": curves,
        **(extra or {}),
    }


def _fmt(iv: dict[str, Any], metric: str) -> str:
    if iv.get("point") is None:
        return "n/a"
    p, lo, hi = iv["point"], iv["low"], iv["high"]
    if metric == "env_steps":
        return f"{p:,.0f}"
    if metric in ("mean_return", "train_wall_time_s", "mean_time_to_goal_s"):
        return f"{p:.1f} [{lo:.1f}, {hi:.1f}]"
    return f"{p:.2f} [{lo:.2f}, {hi:.2f}]"


def _time_unit(x: float) -> tuple[str, float, int]:
    """The unit a duration of ``x`` seconds is written in: (name, seconds, decimals)."""
    if x < 1.0:
        return "s", 1.0, 2
    if x < 60.0:
        return "s", 1.0, 1
    if x < 3600.0:
        return "min", 60.0, 1
    return "h", 3600.0, 2


def format_seconds(x: float) -> str:
    """A duration in seconds as text: ``0.15 s``, ``42.0 s``, ``3.5 min``, ``1.20 h``."""
    name, scale, decimals = _time_unit(x)
    return f"{x / scale:.{decimals}f} {name}"


def _fmt_competence(iv: dict[str, Any], cost: str) -> str:
    """``IQM [low, high]`` of a cost (wall time in the unit of its largest finite value),
    :data:`NEVER` for an infinite value, ``n/a`` without runs."""
    if iv.get("point") is None:
        return "n/a"
    values = [iv["point"], iv["low"], iv["high"]]
    finite = [float(v) for v in values if v != NEVER]
    if not finite:
        return NEVER
    if cost == "env_steps":
        texts = [NEVER if v == NEVER else f"{v:,.0f}" for v in values]
        unit = ""
    else:
        name, scale, decimals = _time_unit(max(finite))
        texts = [NEVER if v == NEVER else f"{v / scale:.{decimals}f}" for v in values]
        unit = f" {name}"
    if NEVER in values:  # the unit on each number: "12.5 s [3.2 s, never]"
        texts = [t if t == NEVER else t + unit for t in texts]
        unit = ""
    point, low, high = texts
    return f"{point} [{low}, {high}]{unit}"


def competence_markdown(summary: dict[str, Any], heading: str = "##") -> list[str]:
    """The time-to-competence section of report.md (its lines; none for a summary written
    before it existed): one row per env and agent."""
    comp = summary.get("competence")
    if not comp:
        return []
    keys = [threshold_key(t) for t in comp["thresholds"]]
    label = LABELS.get(comp["metric"], comp["metric"])
    lines = [
        f"{heading} Time to competence",
        "",
        f"The first evaluation at which the held-out {label} rate (deterministic policy) "
        f"reaches {' and '.join(keys)}: its env steps and training wall time, IQM across "
        "seeds [95 % stratified-bootstrap interval]; *reached*: the seeds that got there. A "
        "seed that never gets there counts as never (infinitely late): the IQM is never when "
        "more than a quarter of the seeds (with fewer than 4 seeds: any) never get there. "
        "The resolution is the evaluation interval. An agent that does not learn (the rule) "
        "is evaluated once, at step 0: it is competent from the start or never. The last "
        "columns are at the final evaluation.",
        "",
    ]
    head = ["env", "agent", "seeds"]
    for k in keys:
        head += [f"≥ {k}: reached", f"≥ {k}: env steps", f"≥ {k}: wall time"]
    head += [f"final {LABELS[m]}" for m in COMPETENCE_FINAL]
    lines += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for env_id, by_agent in comp["by_env"].items():
        for agent, row in by_agent.items():
            cells = [env_id, agent, str(row["n_seeds"])]
            for k in keys:
                t = row["thresholds"][k]
                cells += [f"{t['reached']}/{t['n_seeds']}"]
                cells += [_fmt_competence(t[c], c) for c in COMPETENCE_COSTS]
            fin = summary["final"][env_id][agent]
            cells += [_fmt(fin[m], m) for m in COMPETENCE_FINAL]
            lines.append("| " + " | ".join(cells) + " |")
    lines.append("")
    return lines


def render_markdown(
    summary: dict[str, Any],
    plots: Sequence[str | Path] = (),
    title: str = "facl-nav benchmark",
    level: int = 1,
    image_dir: str = "",
) -> str:
    """report.md: time to competence, configuration, final tables, aggregate, probability
    of improvement, plots.

    ``level`` is the heading level of the title (sections are one deeper); plots are linked
    as ``image_dir + file name``.
    """
    h1 = "#" * level
    h2 = "#" * (level + 1)
    lines = [f"{h1} {title}", "", *competence_markdown(summary, h2)]
    if summary.get("command"):
        lines += ["Command:", "", "```", summary["command"], "```", ""]
    cfg = summary.get("config", {})
    if cfg:
        lines += ["| setting | value |", "|---|---|"]
        shown = {k: ("env default" if k == "scenario" and v is None else v) for k, v in cfg.items()}
        lines += [f"| {k} | {v} |" for k, v in shown.items()]
        lines.append("")
    hw = summary.get("hardware") or {}
    lines.append(
        f"Hardware: {hw.get('processor', '?')}, {hw.get('cpu_count', '?')} cores; "
        f"Python {hw.get('python', '?')}, torch {hw.get('torch', 'n/a')}, "
        f"SB3 {hw.get('stable_baselines3', 'n/a')}; torch threads per run: "
        f"{summary.get('torch_threads') or 'n/a'}."
    )
    if hw.get("facl_nav_commit"):
        lines[-1] += f" facl-nav commit {hw['facl_nav_commit']}."
    if summary.get("sweep_wall_time_s") is not None:
        lines[-1] += (
            f" Sweep wall time {summary['sweep_wall_time_s']:.0f} s for "
            f"{summary.get('executed_runs', '?')} executed run(s)"
            f" ({summary.get('skipped_runs', 0)} reused)."
        )
    runs = summary["runs"]
    lines += [
        "",
        f"Runs: {runs['ok']} finished of {runs['total']}"
        + (f", {len(runs['failed'])} failed" if runs["failed"] else "")
        + (f", {len(runs['missing'])} missing" if runs["missing"] else "")
        + ".",
        "",
        "Each cell: IQM across seeds [95 % stratified-bootstrap interval], at the final "
        "evaluation (deterministic policy, held-out evaluation seeds).",
        "",
    ]
    cols = list(FINAL_METRICS)
    for env_id, by_agent in summary["final"].items():
        lines += [f"{h2} {env_id}", ""]
        lines.append("| agent | seeds | " + " | ".join(LABELS[c] for c in cols) + " |")
        lines.append("|---|---|" + "---|" * len(cols))
        for agent, row in by_agent.items():
            cells = " | ".join(_fmt(row[c], c) for c in cols)
            lines.append(f"| {agent} | {row['n_seeds']} | {cells} |")
        lines.append("")
    if len(summary["env_ids"]) > 1:
        lines += [f"{h2} All envs (IQM stratified by env)", ""]
        mcols = list(METRICS)
        lines.append("| agent | " + " | ".join(LABELS[c] for c in mcols) + " |")
        lines.append("|---|" + "---|" * len(mcols))
        for agent, row in summary["aggregate"].items():
            lines.append(f"| {agent} | " + " | ".join(_fmt(row[c], c) for c in mcols) + " |")
        lines.append("")
    poi = summary.get("probability_of_improvement") or {}
    ref = summary.get("reference_agent")
    if poi and any(poi.values()):
        lines += [
            f"{h2} Probability that {ref} improves on each baseline",
            "",
            f"P({ref} run > baseline run), ties counted 1/2, at the final evaluation; "
            "0.5 means no difference. [95 % stratified-bootstrap interval]",
            "",
        ]
        envs = summary["env_ids"]
        lines.append("| metric | baseline | " + " | ".join(envs) + " | all envs |")
        lines.append("|---|---|" + "---|" * (len(envs) + 1))
        for metric, by_base in poi.items():
            for base, d in by_base.items():
                cells = [_fmt(d["per_env"][e], "p") for e in envs] + [_fmt(d["all"], "p")]
                lines.append(f"| {LABELS[metric]} | {base} | " + " | ".join(cells) + " |")
        lines.append("")
    rejected = summary.get("rejected_records") or {}
    if rejected:
        lines += [
            f"{h2} Stored records not reused",
            "",
            "These runs had a record in the output directory that could not stand for them; "
            "they were executed again.",
            "",
        ]
        lines += [f"- `{run_id}`: {why}" for run_id, why in rejected.items()]
        lines.append("")
    if runs["failed"]:
        lines += [f"{h2} Failed runs", ""]
        for f in runs["failed"]:
            lines.append(f"- `{f['run_id']}`: {f['error_type']}: {f['error']}")
        lines.append("")
    if plots:
        lines += [f"{h2} Plots", ""]
        for p in plots:
            lines += [f"![{Path(p).stem}]({image_dir}{Path(p).name})", ""]
    return "\n".join(lines)
