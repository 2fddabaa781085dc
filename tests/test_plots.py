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
    plt.close(fig)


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
                evals = [
                    {"env_steps": i * 10, "wall_time_s": float(i) + seed, "mean_return": i * 1.0,
                     "success_rate": 0.3 * i, "collision_rate": 0.1, "timeout_rate": 0.1,
                     "mean_time_to_goal_s": 5.0, "spl": 0.2 * i if "Goal" in env_id else None}
                    for i in range(3)
                ]  # fmt: skip
                records[spec.run_id] = {
                    "run_id": spec.run_id, "spec": spec.to_dict(), "status": "ok",
                    "evals": evals, "final": evals[-1], "env_steps": 20,
                    "train_wall_time_s": 2.0, "agent_info": {},
                    "hardware": {"processor": "test cpu", "cpu_count": 2},
                }  # fmt: skip
    return summarize(specs, records, reps=100)


@pytest.mark.parametrize("n_envs", [1, 2, 3])
def test_benchmark_figures_have_no_overlapping_or_clipped_text(n_envs: int) -> None:
    from facl_nav.bench import plots

    summary = _bench_summary(n_envs)
    figures = [
        plots.curves_figure(summary, "env_steps"),
        plots.curves_figure(summary, "wall_time_s"),
        plots.final_figure(summary),
        plots.poi_figure(summary),
    ]
    for fig in figures:
        if fig is None:
            continue
        problems = text_problems(fig)
        plt.close(fig)
        assert problems == [], problems
