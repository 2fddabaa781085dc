"""Figures explain themselves: legends for what each mark is, and no text that overlaps other
text or leaves the figure, at every number of panels (issue 9, deliverable 5)."""

from __future__ import annotations

from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from facl_nav.agents.plots import (  # noqa: E402
    Panel,
    Path2D,
    learning_curve_figure,
    trajectories_figure,
)
from facl_nav.envs.scenarios import get_scenario, random_cluttered  # noqa: E402


def _shown_texts(fig: Any) -> list[Any]:
    """Every text the figure draws: titles, axis and tick labels of the ticks in view,
    legend entries, annotations; none that is hidden or empty."""
    fig.canvas.draw()
    texts = [t for t in fig.texts if t.get_visible() and t.get_text().strip()]
    for legend in fig.legends:
        texts += [t for t in legend.get_texts() if t.get_visible()]
    for ax in fig.axes:
        if not ax.get_visible() or not ax.axison and not ax.get_legend():
            continue
        texts += [t for t in (ax.title, ax._left_title, ax._right_title) if t.get_text()]
        for axis in (ax.xaxis, ax.yaxis):
            if not ax.axison:
                break
            if axis.label.get_text():
                texts.append(axis.label)
            lo, hi = sorted(axis.get_view_interval())
            for tick in axis.get_major_ticks():
                if lo - 1e-9 <= tick.get_loc() <= hi + 1e-9:
                    texts += [t for t in (tick.label1, tick.label2)
                              if t.get_visible() and t.get_text()]  # fmt: skip
        if ax.get_legend():
            texts += [t for t in ax.get_legend().get_texts() if t.get_visible()]
        texts += [t for t in ax.texts if t.get_visible() and t.get_text().strip()]
    return texts


def text_problems(fig: Any) -> list[str]:
    """What is wrong with the figure's text: a text (partly) outside the figure, or two
    texts whose boxes overlap. Empty when every text is whole and alone."""
    texts = _shown_texts(fig)
    renderer = fig.canvas.get_renderer()
    width, height = fig.bbox.width, fig.bbox.height
    boxes = [(t.get_text(), t.get_window_extent(renderer)) for t in texts]
    problems = [
        f"{text!r} leaves the figure ({box.x0:.0f}..{box.x1:.0f} x {box.y0:.0f}..{box.y1:.0f}"
        f" of {width:.0f} x {height:.0f} px)"
        for text, box in boxes
        if box.x0 < -0.5 or box.y0 < -0.5 or box.x1 > width + 0.5 or box.y1 > height + 0.5
    ]
    for i, (a, box_a) in enumerate(boxes):
        for b, box_b in boxes[i + 1 :]:
            dx = min(box_a.x1, box_b.x1) - max(box_a.x0, box_b.x0)
            dy = min(box_a.y1, box_b.y1) - max(box_a.y0, box_b.y0)
            if dx > 1.0 and dy > 1.0:
                problems.append(f"{a!r} overlaps {b!r}")
    return problems


def _path(scenario: Any, outcome: str, seed: int, steps: int = 40) -> Path2D:
    rng = np.random.default_rng(seed)
    start = np.array(scenario.start[:2])
    xy = start + np.cumsum(rng.normal(0.0, 0.08, size=(steps, 2)), axis=0)
    theta = rng.uniform(-np.pi, np.pi, size=steps)
    return Path2D(xy, scenario, outcome, f"seed {seed}: {outcome}", theta, scenario.goal, 0.3)


def _panels(n: int, paths_per_panel: int = 1) -> list[Panel]:
    rng = np.random.default_rng(n)
    panels = []
    for k in range(n):
        scenario = random_cluttered(rng)
        outcomes = ["success", "collision", "timeout"]
        paths = [_path(scenario, outcomes[(k + j) % 3], 10 * k + j) for j in range(paths_per_panel)]
        panels.append(Panel(f"after training: {paths[0].label}", scenario, paths))
    return panels


def _legend_labels(fig: Any) -> list[str]:
    return [t.get_text() for legend in fig.legends for t in legend.get_texts()]


def test_the_checker_sees_overlapping_and_clipped_text() -> None:
    """The check itself: two titles on one spot, and a label pushed off the figure."""
    fig, ax = plt.subplots(figsize=(4, 3))
    ax.set_title("a title")
    fig.text(0.5, 0.95, "a title on the title", ha="center", va="top")
    fig.canvas.draw()
    title_box = ax.title.get_window_extent(fig.canvas.get_renderer())
    fig.texts[0].set_position((0.5, (title_box.y1 + 2) / fig.bbox.height))
    ax.set_ylabel("y (m)", labelpad=400)
    problems = text_problems(fig)
    plt.close(fig)
    assert any("overlaps" in p for p in problems)
    assert any("'y (m)' leaves the figure" in p for p in problems)


@pytest.mark.parametrize("n_panels", [1, 2, 3, 4, 5, 6])
def test_trajectory_figures_have_no_overlapping_or_clipped_text(n_panels: int) -> None:
    for rows in ([_panels(n_panels)], [_panels(n_panels, 3), _panels(max(1, n_panels - 1))]):
        title = "PPO on facl_nav/ObstacleAvoidance-v1: paths during and after training"
        fig = trajectories_figure(rows, title)
        problems = text_problems(fig)
        labels = _legend_labels(fig)
        plt.close(fig)
        assert problems == [], problems
        assert [(ax.get_xlabel(), ax.get_ylabel()) for ax in fig.axes if ax.axison] == [
            ("x (m)", "y (m)")
        ] * sum(len(row) for row in rows)
        assert any(label.startswith("start") for label in labels)
        assert any(label.startswith("goal") for label in labels)
        assert any(label.startswith("heading") for label in labels)
        assert any(label.startswith("end:") for label in labels)


def test_trajectory_legend_names_each_ending_drawn_and_no_other() -> None:
    scenario = get_scenario("u_dead_end")
    panel = Panel("two endings", scenario, [_path(scenario, "success", 1)])
    panel.paths.append(_path(scenario, "collision", 2))
    fig = trajectories_figure([[panel]])
    labels = _legend_labels(fig)
    plt.close(fig)
    assert "end: goal reached" in labels and "end: collision" in labels
    assert "end: time limit" not in labels
    assert any("first to last" in label for label in labels)  # several paths share a panel


def test_a_task_without_goal_draws_no_goal_and_says_how_it_ended() -> None:
    scenario = random_cluttered(np.random.default_rng(1))
    path = _path(scenario, "no collision", 3)
    path.goal = None
    fig = trajectories_figure([[Panel("avoidance", scenario, [path])]])
    labels = _legend_labels(fig)
    plt.close(fig)
    assert not any(label.startswith("goal") for label in labels)
    assert "end: time limit, no collision" in labels


@pytest.mark.parametrize("episodes", [0, 3, 200])
def test_learning_curve_has_no_overlapping_or_clipped_text(episodes: int) -> None:
    rng = np.random.default_rng(0)
    rows = [
        {"r": float(rng.normal()), "l": 100, "is_success": float(rng.random() < 0.5),
         "collision": 0.0}
        for _ in range(episodes)
    ]  # fmt: skip
    fig = learning_curve_figure(rows, "FACL on FusedNavigation-v1, seed 0")
    assert text_problems(fig) == []
    labels = [(ax.get_xlabel(), ax.get_ylabel()) for ax in fig.axes]
    plt.close(fig)
    assert labels == [("", "return"), ("environment steps", "rate (last 10 episodes)")]


@pytest.mark.parametrize("scenario", ["u_dead_end", "corridor", "office", "random"])
def test_render_figure_has_metres_a_legend_and_no_clipped_text(scenario: str, tmp_path) -> None:
    pytest.importorskip("pygame")
    import gymnasium as gym

    import facl_nav  # noqa: F401
    from facl_nav.envs import render

    env = gym.make("facl_nav/FusedNavigation-v0", scenario=scenario, render_mode="rgb_array")
    env.reset(seed=0)
    for _ in range(20):
        env.step(np.array([0.3], dtype=np.float32))
    fig = render.frame_figure(env, f"{scenario}, seed 0: after 20 scripted steps (2 s)")
    env.close()
    ax = fig.axes[0]
    labels = _legend_labels(fig)
    problems = text_problems(fig)
    plt.close(fig)
    assert problems == [], problems
    assert ax.get_xlabel() == "x (m)" and ax.get_ylabel() == "y (m)"
    for wanted in ("walls and obstacles", "robot", "sonar", "path", "start", "goal"):
        assert any(label.startswith(wanted) for label in labels), wanted


def _bench_summary(n_envs: int) -> dict[str, Any]:
    """A sweep of facl, ppo and rule (evaluated once, at step 0, as in a real sweep) with
    3 seeds on ``n_envs`` envs; wall times from 0 to 20 s."""
    from facl_nav.bench.report import summarize
    from facl_nav.bench.runner import RunSpec

    envs = ["facl_nav/GoalSeeking-v1", "facl_nav/ObstacleAvoidance-v1",
            "facl_nav/FusedNavigation-v1"][:n_envs]  # fmt: skip
    specs, records = [], {}
    for env_id in envs:
        for agent in ("facl", "ppo", "rule"):
            for seed in range(3):
                spec = RunSpec(env_id, agent, seed, steps=20, eval_every=10, eval_episodes=2)
                specs.append(spec)
                n_evals = 1 if agent == "rule" else 3
                evals = [
                    {"env_steps": i * 10, "wall_time_s": float(i) * (seed + 1) * 5,
                     "mean_return": i * 1.0, "success_rate": 0.45 * i, "collision_rate": 0.1,
                     "timeout_rate": 0.1, "mean_time_to_goal_s": 5.0,
                     "spl": 0.2 * i if "Goal" in env_id else None}
                    for i in range(n_evals)
                ]  # fmt: skip
                if agent == "rule":
                    evals[0].update(success_rate=0.6, mean_return=0.5)
                    evals[0]["spl"] = 0.5 if "Goal" in env_id else None
                records[spec.run_id] = {
                    "run_id": spec.run_id, "spec": spec.to_dict(), "status": "ok",
                    "evals": evals, "final": evals[-1], "env_steps": evals[-1]["env_steps"],
                    "train_wall_time_s": evals[-1]["wall_time_s"], "agent_info": {},
                    "hardware": {"processor": "test cpu", "cpu_count": 2},
                }  # fmt: skip
    return summarize(specs, records, reps=100)


def _bench_figures(summary: dict[str, Any]) -> list[Any]:
    from facl_nav.bench import plots

    figures = [
        plots.curves_figure(summary, "env_steps"),
        plots.curves_figure(summary, "wall_time_s"),
        plots.final_figure(summary),
        plots.poi_figure(summary),
        plots.competence_figure(summary),
    ]
    assert all(fig is not None for fig in figures)
    return figures


@pytest.mark.parametrize("n_envs", [1, 2, 3])
def test_benchmark_figures_have_no_overlapping_or_clipped_text(n_envs: int) -> None:
    for fig in _bench_figures(_bench_summary(n_envs)):
        problems = text_problems(fig)
        plt.close(fig)
        assert problems == [], problems


@pytest.mark.parametrize("n_envs", [1, 3])
def test_benchmark_pngs_are_sharp_and_wide(n_envs: int, tmp_path) -> None:
    image = pytest.importorskip("PIL.Image")
    from facl_nav.bench.plots import write_plots

    paths = write_plots(_bench_summary(n_envs), tmp_path)
    names = {p.name for p in paths}
    assert names == {"curves_steps.png", "curves_walltime.png", "final.png", "poi.png",
                     "competence.png"}  # fmt: skip
    for path in paths:
        with image.open(path) as img:
            width, _height = img.size
            dpi = img.info["dpi"]
        assert width >= 1000, (path.name, width)
        assert min(dpi) >= 149.5, (path.name, dpi)  # PNG stores dots per metre


_METRICS = ["success rate", "collision rate", "SPL", "return"]
_WALL = "training wall time (log scale)"
#: Each benchmark figure's (x label, y label) per axes, in order (:func:`_bench_figures`,
#: two envs): the curves have a metric up each panel's side (a row per metric, the envs
#: side by side) and the cost along the bottom row only; the other figures have the
#: measured quantity along each panel (the agents are tick labels).
BENCH_AXIS_LABELS = [
    [("", m) for m in _METRICS[:-1] for _ in "ab"] + [("env steps", "return")] * 2,
    [("", m) for m in _METRICS[:-1] for _ in "ab"] + [(_WALL, "return")] * 2,
    [(m, "") for m in _METRICS for _ in "ab"],
    [("P(facl run > baseline run)", "")] * 3,  # success rate, SPL, return
    [("env steps", ""), (_WALL, "")] * 2,  # per env: steps, then wall time
]


def test_benchmark_figures_have_titles_legends_and_unit_axes() -> None:
    summary = _bench_summary(2)
    for fig, labels in zip(_bench_figures(summary), BENCH_AXIS_LABELS, strict=True):
        fig.canvas.draw()
        assert fig.get_suptitle().strip()
        assert fig.legends and fig.legends[0].get_texts()
        got = [(ax.get_xlabel(), ax.get_ylabel()) for ax in fig.axes]
        assert got == labels, fig.get_suptitle()
        for ax in fig.axes:
            assert ax.get_title().strip()
            for label, lim in ((ax.get_ylabel(), ax.get_ylim()), (ax.get_xlabel(), ax.get_xlim())):
                if label in ("success rate", "collision rate", "SPL") or label.startswith("P("):
                    low, high = sorted(lim)
                    assert -0.05 <= low <= 0.0 and 1.0 <= high <= 1.05, (ax.get_title(), lim)
        plt.close(fig)


def _rule_lines(ax: Any) -> list[Any]:
    return [line for line in ax.get_lines() if line.get_label().startswith("rule")]


@pytest.mark.parametrize("x_key", ["env_steps", "wall_time_s"])
def test_an_agent_evaluated_once_is_a_line_across_the_axis(x_key: str) -> None:
    from facl_nav.bench import plots

    fig = plots.curves_figure(_bench_summary(2), x_key)
    fig.canvas.draw()
    checked = 0
    for ax in fig.axes:
        (rule,) = _rule_lines(ax) or [None]
        if rule is None:
            continue
        checked += 1
        xy = rule.get_transform().transform(rule.get_xydata())
        box = ax.get_window_extent()
        assert min(xy[:, 0]) <= box.x0 + 0.5 and max(xy[:, 0]) >= box.x1 - 0.5
        assert len(set(xy[:, 1].round(6))) == 1  # flat
        learner = next(line for line in ax.get_lines() if line.get_label() == "facl")
        assert len(learner.get_xdata()) == 3  # the learners are curves
    plt.close(fig)
    assert checked == 2 * 4 - 1  # every panel but SPL on avoidance


def test_wall_time_axis_is_log_with_readable_ticks() -> None:
    from facl_nav.bench import plots

    assert [plots.format_time(x) for x in (0, 0.05, 2, 90, 600, 3600, 5400)] == [
        "0", "50 ms", "2 s", "1.5 min", "10 min", "1 h", "1.5 h"
    ]  # fmt: skip
    # One tick per decade on a narrow axis, 1-2-5 steps on a wide one.
    assert plots.time_ticks(1, 3600, inches_per_decade=0.8) == [1, 10, 60, 600, 3600]
    assert plots.time_ticks(1, 30, inches_per_decade=3.0) == [1, 2, 5, 10, 20]
    assert plots.time_ticks(0.01, 1, inches_per_decade=1.3) == [0.01, 0.03, 0.1, 0.3, 1]
    fig = plots.curves_figure(_bench_summary(1), "wall_time_s")
    fig.canvas.draw()
    ax = fig.axes[0]
    assert ax.get_xscale() == "symlog"
    low, high = ax.get_xlim()
    shown = [t for t in ax.get_xticks() if low <= t <= high]
    labels = [plots.format_time(t) for t in shown]
    assert len(shown) >= 4 and labels[0] == "0" and "10 s" in labels, labels
    plt.close(fig)


def test_competence_figure_marks_never() -> None:
    from facl_nav.bench import plots

    summary = _bench_summary(1)
    fig = plots.competence_figure(summary)
    fig.canvas.draw()
    steps_ax = fig.axes[0]
    names = [t.get_text() for t in steps_ax.get_yticklabels()]
    # facl reaches 0.8 and 0.9 at step 20 on every seed, ppo too; the rule (0.6) never.
    assert names == ["facl ≥ 0.8 (3/3)", "facl ≥ 0.9 (3/3)", "ppo ≥ 0.8 (3/3)",
                     "ppo ≥ 0.9 (3/3)", "rule ≥ 0.8 (0/3)", "rule ≥ 0.9 (0/3)"]  # fmt: skip
    for ax in fig.axes:
        ticks = {t.get_text(): t.get_position()[0] for t in ax.get_xticklabels()}
        assert "never" in ticks
        rule_points = [
            line.get_xdata()[0]
            for line in ax.get_lines()
            if len(line.get_xdata()) == 1 and line.get_ydata()[0] >= 4  # rows 4, 5: rule
        ]
        assert rule_points and all(x == pytest.approx(ticks["never"]) for x in rule_points)
    plt.close(fig)
