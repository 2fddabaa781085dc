"""Time to competence in the benchmark summary and report, on hand-made run records with
known answers: the env steps and wall time at which the held-out success rate first
reaches each threshold, IQM across seeds with "never" as +infinity."""

from __future__ import annotations

import json
import math
from typing import Any

import pytest
from helpers import run_record

from facl_nav.bench import stats
from facl_nav.bench.report import (
    COMPETENCE_THRESHOLDS,
    NEVER,
    render_markdown,
    summarize,
    time_to_competence,
)
from facl_nav.bench.runner import RunSpec

GOAL = "facl_nav/GoalSeeking-v0"
AVOID = "facl_nav/ObstacleAvoidance-v0"


def _record(spec: RunSpec, success: list[float | None], dt: float = 1.5) -> dict[str, Any]:
    """A finished run evaluated at env steps 0, 10, 20, ... with these success rates;
    the evaluation at step i * 10 is at wall time i * dt s."""
    evals = [
        {"env_steps": i * 10, "wall_time_s": i * dt, "success_rate": s, "collision_rate": 0.1,
         "timeout_rate": 0.0, "mean_time_to_goal_s": None, "spl": None, "mean_return": 1.0}
        for i, s in enumerate(success)
    ]  # fmt: skip
    return run_record(spec, evals)


def _sweep(curves: dict[tuple[str, str], list[list[float | None]]]) -> dict[str, Any]:
    """The summary of runs whose success curves are ``curves[(env, agent)][seed]``."""
    specs, records = [], {}
    for (env_id, agent), per_seed in curves.items():
        for seed, success in enumerate(per_seed):
            spec = RunSpec(env_id, agent, seed, steps=30, eval_every=10, eval_episodes=5)
            specs.append(spec)
            records[spec.run_id] = _record(spec, success)
    return summarize(specs, records, reps=500)


def test_first_reach() -> None:
    steps = [0, 10, 20, 30]
    assert stats.first_reach(steps, [0.0, 0.5, 0.85, 0.95], 0.8) == 20
    assert stats.first_reach(steps, [0.0, 0.5, 0.85, 0.95], 0.9) == 30
    assert stats.first_reach(steps, [0.0, 0.8, 0.6, 1.0], 0.8) == 10  # >=, the first time
    assert stats.first_reach(steps, [0.0, 0.5, 0.7, 0.79], 0.8) == math.inf
    assert stats.first_reach(steps, [None, math.nan, 0.9, 0.9], 0.8) == 20
    assert stats.first_reach([0], [1.0], 0.9) == 0  # a fixed policy: at step 0
    assert stats.first_reach([], [], 0.8) == math.inf
    with pytest.raises(ValueError, match="length"):
        stats.first_reach([0, 1], [1.0], 0.5)


def test_time_to_competence_of_one_run() -> None:
    spec = RunSpec(GOAL, "facl", 0, steps=30, eval_every=10, eval_episodes=5)
    rec = _record(spec, [0.0, 0.5, 0.85, 0.95], dt=2.0)
    assert time_to_competence(rec, 0.8) == {"env_steps": 20, "train_wall_time_s": 4.0}
    assert time_to_competence(rec, 0.9) == {"env_steps": 30, "train_wall_time_s": 6.0}
    assert time_to_competence(rec, 0.99) == {"env_steps": math.inf, "train_wall_time_s": math.inf}


def test_the_thresholds_are_one_constant() -> None:
    s = _sweep({(GOAL, "facl"): [[0.0, 1.0]]})
    assert COMPETENCE_THRESHOLDS == (0.8, 0.9)
    comp = s["competence"]
    assert comp["thresholds"] == [0.8, 0.9] and comp["metric"] == "success_rate"
    assert comp["never"] == NEVER == "never"
    assert list(comp["by_env"][GOAL]["facl"]["thresholds"]) == ["0.8", "0.9"]


def test_all_seeds_reach_it() -> None:
    # Reached at steps 10, 20, 20, 30 (0.8) and 30, 30, 30, never (0.9).
    s = _sweep({(GOAL, "facl"): [[0.0, 0.9, 0.9, 1.0], [0.0, 0.5, 0.8, 0.9],
                                 [0.0, 0.0, 0.85, 0.95], [0.0, 0.2, 0.4, 0.8]]})  # fmt: skip
    row = s["competence"]["by_env"][GOAL]["facl"]
    assert row["n_seeds"] == 4 and row["seeds"] == [0, 1, 2, 3] and row["evaluations"] == 4
    at8 = row["thresholds"]["0.8"]
    assert at8["reached"] == 4 and at8["n_seeds"] == 4
    # IQM of 10, 20, 20, 30: one cut at each end, the mean of 20 and 20.
    assert at8["env_steps"]["point"] == pytest.approx(20.0) and at8["env_steps"]["n"] == 4
    assert 10.0 <= at8["env_steps"]["low"] <= 20.0 <= at8["env_steps"]["high"] <= 30.0
    assert at8["train_wall_time_s"]["point"] == pytest.approx(3.0)  # 1.5 s per 10 steps
    assert [p["env_steps"] for p in at8["per_seed"]] == [10, 20, 20, 30]
    assert [p["train_wall_time_s"] for p in at8["per_seed"]] == [1.5, 3.0, 3.0, 4.5]
    assert [p["seed"] for p in at8["per_seed"]] == [0, 1, 2, 3]
    # 0.9: 10, 30, 30, never; sorted 10, 30, 30, inf: the IQM is the mean of 30 and 30.
    at9 = row["thresholds"]["0.9"]
    assert at9["reached"] == 3
    assert at9["env_steps"]["point"] == pytest.approx(30.0)
    assert at9["env_steps"]["high"] == NEVER  # resamples with two nevers are infinite
    assert [p["env_steps"] for p in at9["per_seed"]] == [10, 30, 30, NEVER]


def test_some_seeds_never_reach_it() -> None:
    # Five seeds, 0.8 reached at 10, 10, 20, 20 and never: the IQM cuts one at each end.
    never = [0.0, 0.1, 0.2, 0.3]
    s = _sweep({(GOAL, "facl"): [[0.0, 0.8, 0.8, 0.8], [0.0, 1.0, 1.0, 1.0],
                                 [0.0, 0.5, 0.9, 0.9], [0.0, 0.0, 0.8, 1.0], never]})  # fmt: skip
    at8 = s["competence"]["by_env"][GOAL]["facl"]["thresholds"]["0.8"]
    assert at8["reached"] == 4 and at8["n_seeds"] == 5
    steps = at8["env_steps"]
    assert steps["point"] == pytest.approx((10 + 20 + 20) / 3) and steps["n"] == 5
    assert isinstance(steps["low"], float) and 10.0 <= steps["low"] <= steps["point"]
    assert steps["high"] == NEVER
    assert at8["per_seed"][4] == {"seed": 4, "env_steps": NEVER, "train_wall_time_s": NEVER}
    # Two of four never: the middle two are 20 and never, so the IQM is never; the lower end
    # of the interval (resamples with fewer nevers) is finite.
    s = _sweep({(GOAL, "facl"): [[0.0, 0.8], [0.0, 0.0, 0.9], never, never]})
    at8 = s["competence"]["by_env"][GOAL]["facl"]["thresholds"]["0.8"]
    assert at8["reached"] == 2
    assert at8["env_steps"]["point"] == NEVER and at8["env_steps"]["high"] == NEVER
    assert at8["env_steps"]["low"] == pytest.approx(10.0)
    md = render_markdown(s)
    assert "| 2/4 | never [10, never] | never [1.5 s, never] |" in md


def test_no_seed_reaches_it() -> None:
    s = _sweep({(GOAL, "facl"): [[0.0, 0.5, 0.7]] * 3})
    for key in ("0.8", "0.9"):
        t = s["competence"]["by_env"][GOAL]["facl"]["thresholds"][key]
        assert t["reached"] == 0
        for cost in ("env_steps", "train_wall_time_s"):
            assert t[cost] == {"point": NEVER, "low": NEVER, "high": NEVER, "n": 3}
    assert "| 0/3 | never | never | 0/3 | never | never |" in render_markdown(s)


def test_a_fixed_policy_is_competent_at_step_0_or_never() -> None:
    s = _sweep({(GOAL, "rule"): [[1.0]] * 3, (AVOID, "rule"): [[0.85]] * 3})
    good = s["competence"]["by_env"][GOAL]["rule"]
    assert good["evaluations"] == 1
    for key in ("0.8", "0.9"):
        t = good["thresholds"][key]
        assert t["reached"] == 3
        assert t["env_steps"] == {"point": 0.0, "low": 0.0, "high": 0.0, "n": 3}
        assert t["train_wall_time_s"]["point"] == 0.0
    fair = s["competence"]["by_env"][AVOID]["rule"]["thresholds"]
    assert fair["0.8"]["reached"] == 3 and fair["0.8"]["env_steps"]["point"] == 0.0
    assert fair["0.9"]["reached"] == 0 and fair["0.9"]["env_steps"]["point"] == NEVER


def test_an_agent_without_runs() -> None:
    specs = [RunSpec(GOAL, a, 0, steps=30, eval_every=10, eval_episodes=5) for a in ("facl", "ppo")]
    records = {specs[0].run_id: _record(specs[0], [0.0, 1.0])}
    s = summarize(specs, records, reps=100)
    row = s["competence"]["by_env"][GOAL]["ppo"]
    assert row["n_seeds"] == 0 and row["evaluations"] == 0
    t = row["thresholds"]["0.8"]
    assert t["reached"] == 0 and t["per_seed"] == []
    assert t["env_steps"] == {"point": None, "low": None, "high": None, "n": 0}
    assert "| ppo | 0 | 0/0 | n/a | n/a |" in render_markdown(s)


def test_summary_is_strict_json() -> None:
    s = _sweep({(GOAL, "facl"): [[0.0, 0.9], [0.0, 0.1], [0.0, 0.2]],
                (GOAL, "rule"): [[0.5]] * 2, (AVOID, "facl"): [[0.0, None, 0.3]] * 2})  # fmt: skip
    text = json.dumps(s, allow_nan=False)  # no NaN, no Infinity
    assert json.loads(text) == s


def test_the_competence_table_comes_first() -> None:
    s = _sweep({(GOAL, "facl"): [[0.0, 0.9, 1.0]] * 3, (GOAL, "rule"): [[0.5]] * 3,
                (AVOID, "facl"): [[0.0, 0.5, 1.0]] * 3, (AVOID, "rule"): [[1.0]] * 3})  # fmt: skip
    s["config"] = {"steps": 30}
    s["command"] = "facl-nav bench ..."
    md = render_markdown(s)
    lines = md.splitlines()
    first_table = next(i for i, line in enumerate(lines) if line.startswith("|"))
    assert lines[first_table - 2].startswith("The first evaluation at which")
    assert lines[first_table - 4] == "## Time to competence"
    header = lines[first_table]
    wanted = ["env", "agent", "seeds", "≥ 0.8: reached", "≥ 0.8: env steps",
              "≥ 0.9: wall time", "final success", "final collision", "final SPL"]  # fmt: skip
    assert all(w in header for w in wanted), header
    assert md.index("## Time to competence") < md.index("Command:") < md.index("| setting |")
    assert f"| {GOAL} | facl | 3 | 3/3 | 10 [10, 10] | 1.5 [1.5, 1.5] s |" in md
    assert f"| {GOAL} | rule | 3 | 0/3 | never | never | 0/3 | never | never |" in md
    assert f"| {AVOID} | rule | 3 | 3/3 | 0 [0, 0] | 0.00 [0.00, 0.00] s |" in md
    # A summary written before time to competence existed still renders.
    del s["competence"]
    assert "Time to competence" not in render_markdown(s)
