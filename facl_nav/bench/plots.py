"""PNG plots of a benchmark summary (matplotlib, Agg backend).

* ``curves_steps.png``: IQM across seeds with its 95 % interval band against env steps,
  one column per env, one row per metric of :data:`~facl_nav.bench.report.CURVE_METRICS`.
* ``curves_walltime.png``: the same against training wall time (median over seeds), on a
  log axis (symmetric log: linear from 0 to the first tick, so the evaluation at time 0
  is drawn) with ticks in ms, s, min and h.
* ``final.png``: the final IQM and interval of each agent, per env and metric.
* ``poi.png``: the probability that the reference agent improves on each baseline.
* ``competence.png``: time to competence (env steps and wall time to a held-out success
  rate of 0.8 and 0.9, :data:`~facl_nav.bench.report.COMPETENCE_THRESHOLDS`), with the
  runs that never got there in a "never" column at the right.

An agent evaluated only once (one that does not learn, such as the rule: its only
evaluation is at step 0) is drawn on the curves as a dashed horizontal line across the
whole axis, its reference level. Each agent has the same colour in every figure (its
index in ``summary["agents"]``). Rates and SPL are drawn on [0, 1] with a small margin.
Every figure has a title, every panel a title, and a legend; figures are at least
:data:`MIN_WIDTH_IN` inches wide at :data:`DPI` (so at least 1,050 px) and laid out by
matplotlib's constrained layout (titles, labels and legends never overlap or leave the
figure). The ``*_figure`` functions return the figure, the ``plot_*`` functions save it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402
from matplotlib.ticker import FixedLocator, FuncFormatter, NullFormatter  # noqa: E402

from facl_nav.bench.report import (  # noqa: E402
    COMPETENCE_COSTS,
    CURVE_METRICS,
    LABELS,
    NEVER,
    POI_METRICS,
    threshold_key,
)

#: Resolution of the saved figures (dots per inch).
DPI = 150
#: Smallest figure width (inches): 1,050 px at :data:`DPI`.
MIN_WIDTH_IN = 7.0
#: Axis limits of a rate, SPL or probability: [0, 1] with a small margin.
UNIT_LIM = (-0.05, 1.05)
#: Font sizes (points) of panel titles, figure titles, axis labels, tick labels, legends.
TITLE_SIZE, SUPTITLE_SIZE, LABEL_SIZE, TICK_SIZE, LEGEND_SIZE = 10, 12, 9, 8, 9
#: Metrics in [0, 1], drawn on :data:`UNIT_LIM`.
_UNIT_METRICS = frozenset({"success_rate", "collision_rate", "timeout_rate", "spl"})
#: Wall-time tick sets (s), finest first, with the smallest gap (decades) between two
#: neighbours of each: 1-2-5 steps (2 s, 5 s, 10 s, 20 s, 1 min, 2 min, 5 min, ...); about
#: two per decade; about one per decade.
_TIME_TICK_SETS: tuple[tuple[tuple[float, ...], float], ...] = (
    ((0.001, 0.002, 0.005, 0.01, 0.02, 0.05, 0.1, 0.2, 0.5, 1, 2, 5, 10, 20, 60, 120,
      300, 600, 1200, 3600, 7200, 18000, 36000), 0.3),
    ((0.001, 0.003, 0.01, 0.03, 0.1, 0.3, 1, 3, 10, 30, 120, 300, 1200, 3600, 10800,
      36000), 0.4),
    ((0.001, 0.01, 0.1, 1, 10, 60, 600, 3600, 36000), 0.78),
)  # fmt: skip
#: Width (inches) a wall-time tick label needs, gap included.
_TIME_LABEL_IN = 0.5
#: Decades the linear part (0 to the first tick) of a wall-time axis takes.
_LINSCALE = 0.5
#: Where "never" is drawn on a cost axis, as a multiple of the largest finite value.
_NEVER_AT = 1.25


def _short(env_id: str) -> str:
    return env_id.split("/")[-1]


def _nan(v: Any) -> float:
    return float("nan") if v is None else float(v)


def _axis_label(metric: str) -> str:
    """``success rate``, ``collision rate``, ``SPL``, ``return``, ..."""
    label = LABELS[metric]
    return f"{label} rate" if metric.endswith("_rate") else label


def _colour(summary: dict[str, Any], agent: str) -> str:
    """The agent's colour, the same in every figure."""
    agents = list(summary["agents"])
    return f"C{agents.index(agent) % 10}" if agent in agents else "grey"


def _width(panels: int, per_panel: float) -> float:
    return max(per_panel * panels, MIN_WIDTH_IN)


def _metrics_present(summary: dict[str, Any]) -> list[str]:
    """Curve metrics defined for at least one env (SPL is not, on avoidance alone)."""
    out = []
    for m in CURVE_METRICS:
        for by_agent in summary["curves"].values():
            if any(c and any(v is not None for v in c[m]["iqm"]) for c in by_agent.values()):
                out.append(m)
                break
    return out


def format_time(x: float, _pos: Any = None) -> str:
    """A wall-time tick label: ``0``, ``10 ms``, ``2 s``, ``5 min``, ``1 h``."""
    if x <= 0:
        return "0"
    if x < 1:
        return f"{x * 1000:g} ms"
    if x < 60:
        return f"{x:g} s"
    if x < 3600:
        return f"{x / 60:g} min"
    return f"{x / 3600:g} h"


def time_ticks(low: float, high: float, inches_per_decade: float) -> list[float]:
    """Wall-time ticks (s) from ``low`` to ``high`` (both > 0) on a log axis drawn at
    ``inches_per_decade``: the finest of 1-2-5 steps, about two per decade and about one
    per decade (1 s, 10 s, 1 min, 10 min, 1 h, ...) whose labels do not collide."""
    sets = [ticks for ticks, gap in _TIME_TICK_SETS if gap * inches_per_decade >= _TIME_LABEL_IN]
    ticks = sets[0] if sets else _TIME_TICK_SETS[-1][0]
    return [t for t in ticks if low * (1 - 1e-9) <= t <= high * (1 + 1e-9)]


def format_steps(x: float, _pos: Any = None) -> str:
    """An env-step tick label: ``0``, ``500``, ``2.5k``, ``40k``, ``1.5M``."""
    if abs(x) < 1000:
        return f"{x:g}"
    if abs(x) < 1_000_000:
        return f"{x / 1000:g}k"
    return f"{x / 1_000_000:g}M"


def _time_axis(
    ax: Any, times: Sequence[float], right: float | None = None, ticks_to: float | None = None
) -> None:
    """Put a wall-time axis (s) on ``ax``'s x axis: symmetric log from 0 to ``right``
    (default: 1.3 times the largest of ``times``), linear from 0 to the largest tick not
    above the smallest positive time (nor above ``right / 10``), ticks of
    :func:`time_ticks` up to ``ticks_to`` (default ``right``) labelled by
    :func:`format_time`."""
    positive = [t for t in times if t > 0 and math.isfinite(t)]
    finest = _TIME_TICK_SETS[0][0]
    right = max(positive, default=1.0) * 1.3 if right is None else right
    # At least a decade of log axis: 0 to 2 s linear, then 2 s to 26 s, not 10 s to 26 s.
    smallest = min([*positive, right / 10])
    linthresh = max([t for t in finest if t <= smallest], default=finest[0])
    ax.set_xscale("symlog", linthresh=linthresh, linscale=_LINSCALE)
    ax.set_xlim(0.0, right)
    fig = ax.get_figure()
    if fig.get_layout_engine() is not None:
        fig.get_layout_engine().execute(fig)  # the axes' width as laid out
    width_in = ax.get_position().width * fig.get_figwidth()
    per_decade = width_in / (math.log10(right / linthresh) + _LINSCALE)
    ticks = time_ticks(linthresh, right if ticks_to is None else ticks_to, per_decade)
    ax.xaxis.set_major_locator(FixedLocator([0.0, *ticks]))
    ax.xaxis.set_major_formatter(FuncFormatter(format_time))
    minor = [m * 10.0**k for k in range(-3, 6) for m in range(2, 10)
             if linthresh < m * 10.0**k < right]  # fmt: skip
    ax.xaxis.set_minor_locator(FixedLocator(minor))
    ax.xaxis.set_minor_formatter(NullFormatter())


def _learning_times(summary: dict[str, Any], env_id: str) -> list[float]:
    """The wall times of the env's curves after their first evaluation (agents that are
    evaluated more than once)."""
    return [
        t
        for curve in summary["curves"][env_id].values()
        if curve and len(curve["wall_time_s"]) > 1
        for t in curve["wall_time_s"][1:]
    ]


def _style(ax: Any, title: str) -> None:
    ax.set_title(title, fontsize=TITLE_SIZE)
    ax.tick_params(labelsize=TICK_SIZE)
    ax.grid(alpha=0.3)


def _legend(fig: Any, handles: dict[str, Any]) -> None:
    """One legend for the figure, below the panels."""
    if handles:
        ncol = min(len(handles), max(1, int(fig.get_figwidth() // 1.4)))
        fig.legend(list(handles.values()), list(handles), loc="outside lower center",
                   ncol=ncol, fontsize=LEGEND_SIZE, frameon=False)  # fmt: skip


def curves_figure(summary: dict[str, Any], x_key: str) -> Any:
    """Learning curves against ``x_key`` (``"env_steps"`` or ``"wall_time_s"``): IQM and
    95 % band per agent, one column per env, one row per metric, one legend below. An
    agent with one evaluation is a dashed line across the axis (its band shaded)."""
    envs = summary["env_ids"]
    metrics = _metrics_present(summary) or list(CURVE_METRICS[:1])
    fig, axes = plt.subplots(
        len(metrics),
        len(envs),
        figsize=(_width(len(envs), 4.2), 2.6 * len(metrics) + 1.0),
        squeeze=False,
        sharex="col",
        layout="constrained",
    )
    what = "env steps" if x_key == "env_steps" else "training wall time"
    fig.suptitle(
        f"Learning curves against {what} (IQM across seeds, 95 % interval band)",
        fontsize=SUPTITLE_SIZE,
    )
    handles: dict[str, Any] = {}
    for j, env_id in enumerate(envs):
        for i, metric in enumerate(metrics):
            ax = axes[i][j]
            drawn = 0
            for agent, curve in summary["curves"][env_id].items():
                if not curve or all(v is None for v in curve[metric]["iqm"]):
                    continue
                drawn += 1
                colour = _colour(summary, agent)
                y = [_nan(v) for v in curve[metric]["iqm"]]
                lo = [_nan(v) for v in curve[metric]["low"]]
                hi = [_nan(v) for v in curve[metric]["high"]]
                if len(y) == 1:  # a fixed policy: its level across the whole axis
                    label = f"{agent} (evaluated once: fixed policy)"
                    line = ax.axhline(y[0], color=colour, ls="--", lw=1.8, label=label)
                    if lo[0] < hi[0]:
                        ax.axhspan(lo[0], hi[0], color=colour, alpha=0.12, lw=0)
                else:
                    label = agent
                    (line,) = ax.plot(curve[x_key], y, color=colour, lw=1.8, label=label)
                    ax.fill_between(curve[x_key], lo, hi, color=colour, alpha=0.2, lw=0)
                handles.setdefault(label, line)
            if not drawn:
                ax.text(0.5, 0.5, "not defined on this env", ha="center", va="center",
                        transform=ax.transAxes, fontsize=LABEL_SIZE, color="grey")  # fmt: skip
            if metric in _UNIT_METRICS:
                ax.set_ylim(*UNIT_LIM)
            ax.set_ylabel(_axis_label(metric), fontsize=LABEL_SIZE)
            if i == len(metrics) - 1:
                log_steps = summary.get("config", {}).get("eval_spacing") == "log"
                label = (
                    f"env steps{' (log scale)' if log_steps else ''}"
                    if x_key == "env_steps"
                    else "training wall time (log scale)"
                )
                ax.set_xlabel(label, fontsize=LABEL_SIZE)
            _style(ax, f"{_short(env_id)}: {_axis_label(metric)}")
        if x_key == "wall_time_s":
            _time_axis(axes[0][j], _learning_times(summary, env_id))
        else:
            _steps_axis(axes[0][j], summary, env_id)
    _legend(fig, handles)
    return fig


def _steps_axis(ax: Any, summary: dict[str, Any], env_id: str) -> None:
    """An env-step x axis from 0: linear, or (a sweep whose evaluations are log-spaced)
    symmetric log, linear from 0 to the first evaluation after step 0 (the first decade
    holds half the points)."""
    ax.set_xlim(left=0)
    if summary.get("config", {}).get("eval_spacing") == "log":
        firsts = [c["env_steps"][1] for c in summary["curves"][env_id].values()
                  if c and len(c["env_steps"]) > 1 and c["env_steps"][1] > 0]  # fmt: skip
        if firsts:
            ax.set_xscale("symlog", linthresh=min(firsts), linscale=_LINSCALE)
            ax.set_xlim(0, max(max(c["env_steps"]) for c in summary["curves"][env_id].values()
                               if c) * 1.3)  # fmt: skip
            ax.xaxis.set_minor_formatter(NullFormatter())
    ax.xaxis.set_major_formatter(FuncFormatter(format_steps))


def plot_curves(summary: dict[str, Any], x_key: str, path: Path) -> Path:
    """Save :func:`curves_figure` to ``path``."""
    return _save(curves_figure(summary, x_key), path)


def _save(fig: Any, path: Path) -> Path:
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return path


def _agent_handles(summary: dict[str, Any], agents: Sequence[str]) -> dict[str, Any]:
    return {
        a: Line2D([], [], color=_colour(summary, a), marker="o", ls="-", lw=1.5) for a in agents
    }


def final_figure(summary: dict[str, Any]) -> Any:
    """Final IQM with 95 % intervals: one panel per env and curve metric, a row per agent."""
    envs = summary["env_ids"]
    metrics = _metrics_present(summary) or list(CURVE_METRICS[:1])
    agents = summary["agents"]
    fig, axes = plt.subplots(
        len(metrics),
        len(envs),
        figsize=(
            _width(len(envs), 3.8),
            (0.35 * len(agents) + 1.3) * len(metrics) + 1.0,
        ),
        squeeze=False,
        layout="constrained",
    )
    fig.suptitle("Final evaluation: IQM across seeds and 95 % interval", fontsize=SUPTITLE_SIZE)
    for j, env_id in enumerate(envs):
        for i, metric in enumerate(metrics):
            ax = axes[i][j]
            intervals = [summary["final"][env_id][agent][metric] for agent in agents]
            colours = [_colour(summary, a) for a in agents]
            _interval_rows(ax, intervals, agents, colours, labelled=j == 0)
            if not any(iv.get("point") is not None for iv in intervals):
                ax.text(0.5, 0.5, "not defined on this env", ha="center", va="center",
                        transform=ax.transAxes, fontsize=LABEL_SIZE, color="grey")  # fmt: skip
            if metric in _UNIT_METRICS:
                ax.set_xlim(*UNIT_LIM)
            ax.set_xlabel(_axis_label(metric), fontsize=LABEL_SIZE)
            _style(ax, f"{_short(env_id)}: {_axis_label(metric)}")
            ax.grid(False, axis="y")
    _legend(fig, _agent_handles(summary, agents))
    return fig


def _interval_rows(
    ax: Any,
    intervals: list[dict[str, Any]],
    names: list[str],
    colours: list[str],
    labelled: bool,
) -> None:
    """Row k of ``ax``, top to bottom: the point of ``intervals[k]`` with its low-high bar
    in ``colours[k]`` (nothing where the point is None), named ``names[k]`` on the y axis
    if ``labelled``."""
    for k, iv in enumerate(intervals):
        if iv.get("point") is None:
            continue
        ax.errorbar(
            iv["point"],
            k,
            xerr=[[iv["point"] - iv["low"]], [iv["high"] - iv["point"]]],
            fmt="o",
            ms=5,
            capsize=4,
            lw=1.5,
            color=colours[k],
        )
    ax.set_yticks(range(len(names)))
    ax.set_yticklabels(names if labelled else [""] * len(names), fontsize=LABEL_SIZE)
    ax.set_ylim(len(names) - 0.4, -0.6)  # the first name on top


def plot_final(summary: dict[str, Any], path: Path) -> Path:
    """Save :func:`final_figure` to ``path``."""
    return _save(final_figure(summary), path)


def poi_figure(summary: dict[str, Any]) -> Any | None:
    """Probability of improvement of the reference agent over each baseline, all envs
    (None when the summary has none)."""
    poi = summary.get("probability_of_improvement") or {}
    metrics = [m for m in POI_METRICS if poi.get(m)]
    if not metrics:
        return None
    ref = summary["reference_agent"]
    baselines = list(poi[metrics[0]])
    fig, axes = plt.subplots(
        1,
        len(metrics),
        figsize=(_width(len(metrics), 3.4), 0.45 * len(baselines) + 2.4),
        squeeze=False,
        layout="constrained",
    )
    fig.suptitle(
        f"Probability that {ref} improves on each baseline (all envs, 95 % interval)",
        fontsize=SUPTITLE_SIZE,
    )
    for i, metric in enumerate(metrics):
        ax = axes[0][i]
        intervals = [poi[metric][base]["all"] for base in baselines]
        colours = [_colour(summary, b) for b in baselines]
        _interval_rows(ax, intervals, baselines, colours, labelled=i == 0)
        ax.axvline(0.5, color="grey", ls="--", lw=1)
        ax.set_xlim(*UNIT_LIM)
        ax.set_xlabel(f"P({ref} run > baseline run)", fontsize=LABEL_SIZE)
        _style(ax, f"on {_axis_label(metric)}")
        ax.grid(False, axis="y")
    handles = _agent_handles(summary, baselines)
    handles["0.5: no difference"] = Line2D([], [], color="grey", ls="--", lw=1)
    _legend(fig, handles)
    return fig


def plot_poi(summary: dict[str, Any], path: Path) -> Path | None:
    """Save :func:`poi_figure` to ``path``; None (nothing written) when there is none."""
    fig = poi_figure(summary)
    return None if fig is None else _save(fig, path)


def _cost_value(v: Any, never_at: float) -> float:
    """A competence cost as a number on the axis: NEVER at ``never_at``, None as NaN."""
    if v == NEVER:
        return never_at
    return _nan(v)


def _cost_axis(ax: Any, cost: str, end: float, times: Sequence[float]) -> float:
    """Set up the x axis of a competence panel running to ``end`` (the env-step budget, or
    the longest training wall time in s), with a shaded "never" column beyond it; returns
    the position of "never". Wall time uses the axis of the wall-time curves (``times``:
    the evaluation times of :func:`_learning_times`)."""
    if cost == "env_steps":
        never_at, band, right = end * 1.25, end * 1.12, end * 1.35
        ax.set_xlim(0, right)
        ticks = [t for t in ax.get_xticks() if 0 <= t <= end * 1.001]
        fmt = format_steps
    else:
        never_at, band, right = end * 3.0, end * 1.7, end * 5.0
        _time_axis(ax, times or [end], right=right, ticks_to=end * 1.3)
        ticks = list(ax.get_xticks())
        fmt = format_time
    ax.axvspan(band, right, color="grey", alpha=0.15, lw=0)
    ax.xaxis.set_major_locator(FixedLocator([*ticks, never_at]))
    ax.xaxis.set_major_formatter(FuncFormatter(lambda x, _pos: NEVER if x == never_at else fmt(x)))
    return never_at


def _cost_end(summary: dict[str, Any], env_id: str, cost: str, finite: list[float]) -> float:
    """Where a competence panel's axis ends: the env-step budget or the longest training
    wall time (s) of the env's runs, at least every finite value drawn."""
    highs = [
        _nan(row[cost]["high"])
        for row in summary["final"][env_id].values()
        if row.get(cost, {}).get("high") is not None
    ]
    end = max([*finite, *highs], default=0.0)
    return end if end > 0 else (1.0 if cost == "env_steps" else 1e-3)


def competence_figure(summary: dict[str, Any]) -> Any | None:
    """Time to competence: one row per env, a column for env steps and one for wall time;
    in each panel a row per agent and threshold with the IQM and 95 % interval (marker
    per threshold), the seeds that got there in the row's name, and "never" in a shaded
    column right of the budget (None for a summary without time to competence)."""
    comp = summary.get("competence")
    if not comp:
        return None
    envs = summary["env_ids"]
    agents = summary["agents"]
    keys = [threshold_key(t) for t in comp["thresholds"]]
    rows = [(a, k) for a in agents for k in keys]
    markers = ["o", "s", "D", "^", "v"]
    costs = list(COMPETENCE_COSTS)
    fig, axes = plt.subplots(
        len(envs),
        len(costs),
        figsize=(MIN_WIDTH_IN + 1.5, (0.3 * len(rows) + 1.3) * len(envs) + 1.0),
        squeeze=False,
        layout="constrained",
    )
    fig.suptitle(
        f"Time to competence: held-out {LABELS[comp['metric']]} rate first ≥ "
        f"{' / '.join(keys)}\n(IQM across seeds, 95 % interval; seeds that got there)",
        fontsize=SUPTITLE_SIZE,
    )
    for i, env_id in enumerate(envs):
        by_agent = comp["by_env"][env_id]
        for j, cost in enumerate(costs):
            ax = axes[i][j]
            ivs = [by_agent[a]["thresholds"][k][cost] for a, k in rows]
            finite = [
                float(iv[e])
                for iv in ivs
                for e in ("point", "low", "high")
                if iv[e] not in (None, NEVER)
            ]
            end = _cost_end(summary, env_id, cost, finite)
            never_at = _cost_axis(ax, cost, end, _learning_times(summary, env_id))
            labels = []
            for r, ((agent, key), iv) in enumerate(zip(rows, ivs, strict=True)):
                t = by_agent[agent]["thresholds"][key]
                labels.append(f"{agent} ≥ {key} ({t['reached']}/{t['n_seeds']})")
                if iv["point"] is None:
                    continue
                p, lo, hi = (_cost_value(iv[e], never_at) for e in ("point", "low", "high"))
                ax.errorbar(p, r, xerr=[[p - lo], [hi - p]], fmt=markers[keys.index(key) % 5],
                            ms=5, capsize=4, lw=1.5, color=_colour(summary, agent))  # fmt: skip
            ax.set_yticks(range(len(rows)))
            ax.set_yticklabels(labels if j == 0 else [""] * len(rows), fontsize=LABEL_SIZE)
            ax.set_ylim(len(rows) - 0.4, -0.6)
            what = "env steps" if cost == "env_steps" else "training wall time"
            ax.set_xlabel(what + (" (log scale)" if cost != "env_steps" else ""),
                          fontsize=LABEL_SIZE)  # fmt: skip
            _style(ax, f"{_short(env_id)}: {what}")
            ax.grid(False, axis="y")
    handles = _agent_handles(summary, agents)
    for k in keys:
        handles[f"success ≥ {k}"] = Line2D(
            [], [], color="black", marker=markers[keys.index(k) % 5], ls=""
        )
    _legend(fig, handles)
    return fig


def plot_competence(summary: dict[str, Any], path: Path) -> Path | None:
    """Save :func:`competence_figure` to ``path``; None (nothing written) without it."""
    fig = competence_figure(summary)
    return None if fig is None else _save(fig, path)


def write_plots(summary: dict[str, Any], out: Path) -> list[Path]:
    """Write every plot into ``out``; returns their paths."""
    out = Path(out)
    paths = [
        plot_curves(summary, "env_steps", out / "curves_steps.png"),
        plot_curves(summary, "wall_time_s", out / "curves_walltime.png"),
        plot_final(summary, out / "final.png"),
    ]
    for extra in (plot_competence(summary, out / "competence.png"),
                  plot_poi(summary, out / "poi.png")):  # fmt: skip
        if extra is not None:
            paths.append(extra)
    return paths
