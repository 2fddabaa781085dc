"""PNG plots of a benchmark summary (matplotlib, Agg backend, small files).

* ``curves_steps.png``: IQM across seeds with its 95 % interval band against env steps,
  one column per env, one row per metric of :data:`~facl_nav.bench.report.CURVE_METRICS`.
* ``curves_walltime.png``: the same against training wall time (s, median over seeds), on
  a symmetric log axis (linear below 1 s).
* ``final.png``: the final IQM and interval of each agent, per env and metric.
* ``poi.png``: the probability that the reference agent improves on each baseline.

Each figure is laid out by matplotlib's constrained layout (titles, labels and legends
never overlap or leave the figure, at any number of envs and metrics); the ``*_figure``
functions return the figure, the ``plot_*`` functions save it.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from facl_nav.bench.report import CURVE_METRICS, LABELS, POI_METRICS  # noqa: E402

#: Resolution of the saved figures (dots per inch); keeps each PNG small.
DPI = 72
#: Metrics in [0, 1], drawn on a fixed axis.
_RATE_METRICS = frozenset({"success_rate", "collision_rate", "timeout_rate", "spl"})


def _short(env_id: str) -> str:
    return env_id.split("/")[-1]


def _nan(v: Any) -> float:
    return float("nan") if v is None else float(v)


def _metrics_present(summary: dict[str, Any]) -> list[str]:
    """Curve metrics defined for at least one env (SPL is not, on avoidance alone)."""
    out = []
    for m in CURVE_METRICS:
        for by_agent in summary["curves"].values():
            if any(c and any(v is not None for v in c[m]["iqm"]) for c in by_agent.values()):
                out.append(m)
                break
    return out


def curves_figure(summary: dict[str, Any], x_key: str) -> Any:
    """Learning curves against ``x_key`` (``"env_steps"`` or ``"wall_time_s"``): IQM and
    95 % band per agent, one column per env, one row per metric, one legend on top."""
    envs = summary["env_ids"]
    metrics = _metrics_present(summary) or list(CURVE_METRICS[:1])
    fig, axes = plt.subplots(
        len(metrics),
        len(envs),
        figsize=(max(3.6 * len(envs), 4.5), 2.4 * len(metrics) + 0.6),
        squeeze=False,
        sharex="col",
        layout="constrained",
    )
    for j, env_id in enumerate(envs):
        for i, metric in enumerate(metrics):
            ax = axes[i][j]
            drawn = 0
            for agent, curve in summary["curves"][env_id].items():
                if not curve or all(v is None for v in curve[metric]["iqm"]):
                    continue
                drawn += 1
                x = curve[x_key]
                y = [_nan(v) for v in curve[metric]["iqm"]]
                lo = [_nan(v) for v in curve[metric]["low"]]
                hi = [_nan(v) for v in curve[metric]["high"]]
                (line,) = ax.plot(x, y, label=agent, lw=1.5)
                ax.fill_between(x, lo, hi, color=line.get_color(), alpha=0.2, lw=0)
            if not drawn:
                ax.text(0.5, 0.5, "not defined", ha="center", va="center",
                        transform=ax.transAxes, fontsize=8, color="grey")  # fmt: skip
            if x_key == "wall_time_s":
                ax.set_xscale("symlog", linthresh=1.0)  # FACL and SB3 differ 10-100x
            if metric in _RATE_METRICS:
                ax.set_ylim(-0.05, 1.05)
            if i == 0:
                ax.set_title(_short(env_id), fontsize=9)
            if j == 0:
                ax.set_ylabel(LABELS[metric], fontsize=8)
            if i == len(metrics) - 1:
                label = "env steps" if x_key == "env_steps" else "training wall time (s)"
                ax.set_xlabel(label, fontsize=8)
            ax.tick_params(labelsize=7)
            ax.grid(alpha=0.3)
    seen: dict[str, Any] = {}
    for ax in axes.flat:
        for handle, label in zip(*ax.get_legend_handles_labels()):
            seen.setdefault(label, handle)
    if seen:
        ncol = min(len(seen), max(1, int(fig.get_figwidth() // 1.1)))
        fig.legend(list(seen.values()), list(seen), loc="outside upper center", ncol=ncol,
                   fontsize=8, frameon=False)  # fmt: skip
    return fig


def plot_curves(summary: dict[str, Any], x_key: str, path: Path) -> Path:
    """Save :func:`curves_figure` to ``path``."""
    return _save(curves_figure(summary, x_key), path)


def _save(fig: Any, path: Path) -> Path:
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return path


def final_figure(summary: dict[str, Any]) -> Any:
    """Final IQM with 95 % intervals: one panel per env and curve metric, a row per agent."""
    envs = summary["env_ids"]
    metrics = _metrics_present(summary) or list(CURVE_METRICS[:1])
    agents = summary["agents"]
    fig, axes = plt.subplots(
        len(metrics),
        len(envs),
        figsize=(
            max(3.2 * len(envs), 4.0),
            0.35 * len(agents) * len(metrics) + 1.0 * len(metrics) + 0.3,
        ),
        squeeze=False,
        layout="constrained",
    )
    for j, env_id in enumerate(envs):
        for i, metric in enumerate(metrics):
            ax = axes[i][j]
            intervals = [summary["final"][env_id][agent][metric] for agent in agents]
            _interval_rows(ax, intervals, agents, labelled=j == 0)
            ax.set_xlabel(LABELS[metric], fontsize=8)
            if i == 0:
                ax.set_title(_short(env_id), fontsize=9)
            ax.tick_params(labelsize=7)
            ax.grid(alpha=0.3, axis="x")
    return fig


def _interval_rows(
    ax: Any, intervals: list[dict[str, Any]], names: list[str], labelled: bool
) -> None:
    """Row k of ``ax``: the point of ``intervals[k]`` with its low-high bar in colour Ck
    (nothing where the point is None), named ``names[k]`` on the y axis if ``labelled``."""
    for k, iv in enumerate(intervals):
        if iv.get("point") is None:
            continue
        ax.errorbar(
            iv["point"],
            k,
            xerr=[[iv["point"] - iv["low"]], [iv["high"] - iv["point"]]],
            fmt="o",
            ms=4,
            capsize=3,
            color=f"C{k}",
        )
    ax.set_yticks(range(len(names)))
    ax.set_yticklabels(names if labelled else [""] * len(names), fontsize=8)
    ax.set_ylim(-0.6, len(names) - 0.4)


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
    baselines = list(poi[metrics[0]])
    fig, axes = plt.subplots(
        1,
        len(metrics),
        figsize=(max(3.4 * len(metrics), 4.0), 0.4 * len(baselines) + 1.4),
        squeeze=False,
        layout="constrained",
    )
    for i, metric in enumerate(metrics):
        ax = axes[0][i]
        intervals = [poi[metric][base]["all"] for base in baselines]
        _interval_rows(ax, intervals, baselines, labelled=i == 0)
        ax.axvline(0.5, color="grey", ls="--", lw=1)
        ax.set_xlim(0, 1)
        ax.set_xlabel(f"P({summary['reference_agent']} > baseline), {LABELS[metric]}", fontsize=8)
        ax.tick_params(labelsize=7)
    return fig


def plot_poi(summary: dict[str, Any], path: Path) -> Path | None:
    """Save :func:`poi_figure` to ``path``; None (nothing written) when there is none."""
    fig = poi_figure(summary)
    return None if fig is None else _save(fig, path)


def write_plots(summary: dict[str, Any], out: Path) -> list[Path]:
    """Write every plot into ``out``; returns their paths."""
    out = Path(out)
    paths = [
        plot_curves(summary, "env_steps", out / "curves_steps.png"),
        plot_curves(summary, "wall_time_s", out / "curves_walltime.png"),
        plot_final(summary, out / "final.png"),
    ]
    poi = plot_poi(summary, out / "poi.png")
    if poi is not None:
        paths.append(poi)
    return paths
