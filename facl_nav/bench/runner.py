"""One benchmark run: train one agent on one env with one seed, evaluating periodically.

A run is described by a :class:`RunSpec` and executed by :func:`execute_run`, which never
raises for an ordinary error: it returns a record with ``status="error"`` and the
traceback, so that a sweep reports the crash and goes on.

Fairness, per run:

* the training env is ``gym.make(env_id, action_type=<agent's>[, scenario=<spec>])``
  (without ``scenario`` the env's default: random start and goal, random maps where the
  task has obstacles), seeded by the agent with the run seed;
* the env-step budget counts every ``step`` of every training env copy (a wrapper counts
  them), and SB3 is stopped exactly at the budget;
* the evaluations run at env steps 0, ``eval_every``, ``2 * eval_every``, ... and at the
  end (with ``eval_spacing="log"``: at geometrically spaced steps, :func:`log_eval_steps`),
  on separate evaluation envs, one episode per evaluation seed ``eval_seed_base + i``
  (i < ``eval_episodes``; at the end i < ``final_episodes``, the first ``eval_episodes``
  of them the same as before), with the agent's deterministic ``predict`` (called on the
  batch of the episodes still running, one env each), through :mod:`facl_nav.evaluation`.
  Evaluation seeds are the same for every agent and disjoint from the training seeds
  (which must be below ``eval_seed_base``);
* wall time is training time only: the time spent evaluating is subtracted.
"""

from __future__ import annotations

import functools
import hashlib
import json
import os
import platform
import random
import subprocess
import time
import traceback
from collections.abc import Callable
from dataclasses import asdict, dataclass
from typing import Any

import gymnasium as gym
import numpy as np

import facl_nav
from facl_nav.agents.baselines import baseline_info
from facl_nav.bench.agents import get_agent
from facl_nav.evaluation import (
    EVAL_SEED_BASE,
    batch_policy,
    default_shortest_path_fn,
    eval_seeds,
    evaluate,
    is_goal_directed,
)

#: Bump when the meaning of a run record changes (part of the run id). 2: one evaluation
#: module (seeds from 100,000), ``final_episodes``.
RECORD_VERSION = 2

ProgressFn = Callable[[int], None]

#: How evaluations may be spaced along a run (:attr:`RunSpec.eval_spacing`).
EVAL_SPACINGS = ("linear", "log")
#: A log-spaced schedule starts at the budget divided by this.
LOG_SPAN = 100


def log_eval_steps(steps: int, points: int) -> list[int]:
    """``points`` env steps (or fewer, where rounding makes two the same) geometrically
    spaced from ``steps / LOG_SPAN`` (at least 1) to ``steps``, the last one ``steps``."""
    if points < 1 or steps < 1:
        raise ValueError(f"steps and points must be >= 1, got {steps} and {points}")
    first = max(1.0, steps / LOG_SPAN)
    if points == 1:
        return [steps]
    ratio = (steps / first) ** (1.0 / (points - 1))
    values = sorted({min(steps, round(first * ratio**k)) for k in range(points)} | {steps})
    return [v for v in values if v >= 1]


@dataclass(frozen=True)
class RunSpec:
    """Everything that defines one run (and so its id)."""

    env_id: str
    agent: str
    seed: int
    steps: int
    eval_every: int
    eval_episodes: int
    #: A scenario name, or a scenario's JSON object as text (``facl-nav bench --scenario
    #: FILE.json``); None: the env's own.
    scenario: str | None = None
    eval_seed_base: int = EVAL_SEED_BASE
    torch_threads: int = 1
    #: Episodes of the last evaluation (None: ``eval_episodes``); at least ``eval_episodes``.
    final_episodes: int | None = None
    #: ``linear``: every ``eval_every`` steps; ``log``: ``steps // eval_every`` evaluations
    #: after step 0, geometrically spaced from ``steps / 100`` to ``steps``
    #: (:func:`log_eval_steps`).
    eval_spacing: str = "linear"

    def __post_init__(self) -> None:
        for name in ("steps", "eval_every", "eval_episodes", "torch_threads"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"{name} must be a positive integer, got {value!r}")
        if self.eval_spacing not in EVAL_SPACINGS:
            raise ValueError(
                f"eval_spacing must be one of {', '.join(EVAL_SPACINGS)}, got {self.eval_spacing!r}"
            )
        final = self.final_episodes
        if final is not None and (
            isinstance(final, bool) or not isinstance(final, int) or final < self.eval_episodes
        ):
            raise ValueError(
                f"final_episodes must be an integer >= eval_episodes ({self.eval_episodes}) "
                f"or None, got {final!r}"
            )
        if not 0 <= self.seed < self.eval_seed_base:
            raise ValueError(
                f"training seed must be in [0, {self.eval_seed_base}) so that it never equals "
                f"an evaluation seed, got {self.seed}"
            )

    def eval_steps(self) -> list[int]:
        """The env steps of the evaluations between step 0 and the end (both excluded)."""
        if self.eval_spacing == "log":
            return log_eval_steps(self.steps, max(1, self.steps // self.eval_every))[:-1]
        return list(range(self.eval_every, self.steps, self.eval_every))

    @property
    def last_episodes(self) -> int:
        """Episodes of the last evaluation."""
        return self.eval_episodes if self.final_episodes is None else self.final_episodes

    def to_dict(self) -> dict[str, Any]:
        """The spec as plain data (what a worker process receives)."""
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> RunSpec:
        """Inverse of :meth:`to_dict`."""
        return cls(**data)

    def identity(self) -> dict[str, Any]:
        """What makes two runs the same: the spec, the agent's parameters, the record format."""
        return {
            **self.to_dict(),
            "agent_params": get_agent(self.agent).describe(self.env_id),
            "record_version": RECORD_VERSION,
        }

    @property
    def run_id(self) -> str:
        """A file-name-safe id: env, agent, seed and a hash of :meth:`identity`."""
        digest = hashlib.sha1(
            json.dumps(self.identity(), sort_keys=True, default=str).encode()
        ).hexdigest()[:10]
        env = self.env_id.replace("/", "_")
        return f"{env}__{self.agent}__seed{self.seed}__{digest}"


def hardware_info() -> dict[str, Any]:
    """The machine and library versions a run executed on."""
    info: dict[str, Any] = {
        "platform": platform.platform(),
        "machine": platform.machine(),
        "processor": _cpu_model(),
        "cpu_count": os.cpu_count(),
        "python": platform.python_version(),
        "numpy": np.__version__,
        "gymnasium": gym.__version__,
        "facl_nav": facl_nav.__version__,
        "facl_nav_commit": _cached_commit(),
    }
    try:
        import stable_baselines3
        import torch

        info["torch"] = torch.__version__
        info["stable_baselines3"] = stable_baselines3.__version__
    except ImportError:  # pragma: no cover - the baselines extra is not installed
        pass
    return info


def _git_commit() -> str | None:
    """The commit of the facl_nav checkout (``+dirty`` if it has local changes), or None."""
    root = os.path.dirname(os.path.dirname(os.path.abspath(facl_nav.__file__)))
    try:
        head = subprocess.run(
            ["git", "-C", root, "rev-parse", "HEAD"], capture_output=True, text=True, timeout=5
        )
        if head.returncode != 0:
            return None
        dirty = subprocess.run(
            ["git", "-C", root, "status", "--porcelain", "--untracked-files=no", "facl_nav"],
            capture_output=True,
            text=True,
            timeout=5,
        )
        return head.stdout.strip() + ("+dirty" if dirty.stdout.strip() else "")
    except (OSError, subprocess.SubprocessError):
        return None


@functools.lru_cache(maxsize=1)
def _cached_commit() -> str | None:
    return _git_commit()


def _cpu_model() -> str:
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as fh:
            for line in fh:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


class _Clock:
    """Counts training env steps, fires the periodic evaluations, reports progress."""

    def __init__(self, steps: int, eval_at: list[int], progress: ProgressFn | None) -> None:
        self.steps = steps
        self.eval_at = frozenset(eval_at)
        self.progress = progress
        self.chunk = max(1, steps // 100)
        self.count = 0
        self.reported = 0
        self.eval_time = 0.0
        self.t0 = time.perf_counter()
        self.on_eval: Callable[[int], None] | None = None

    def start(self) -> None:
        self.t0 = time.perf_counter()
        self.eval_time = 0.0

    def train_time(self) -> float:
        """Seconds since :meth:`start`, less the time spent in evaluations."""
        return time.perf_counter() - self.t0 - self.eval_time

    def tick(self) -> None:
        self.count += 1
        if self.progress is not None and self.count - self.reported >= self.chunk:
            self.progress(self.count - self.reported)
            self.reported = self.count
        if self.count in self.eval_at and self.on_eval:
            self.on_eval(self.count)

    def flush(self) -> None:
        if self.progress is not None and self.count > self.reported:
            self.progress(self.count - self.reported)
            self.reported = self.count


class _CountSteps(gym.Wrapper):
    """Ticks the run's clock on every env step (the budget and evaluation schedule)."""

    def __init__(self, env: gym.Env, clock: _Clock) -> None:
        super().__init__(env)
        self._clock = clock

    def step(self, action: Any) -> Any:
        out = self.env.step(action)
        self._clock.tick()
        return out


def env_kwargs_for(spec: RunSpec) -> dict[str, Any]:
    """The ``gym.make`` kwargs of a run's training and evaluation envs."""
    kwargs: dict[str, Any] = {"action_type": get_agent(spec.agent).action_type(spec.env_id)}
    if spec.scenario is not None:  # a name, or a scenario file's JSON text
        scenario = spec.scenario
        kwargs["scenario"] = json.loads(scenario) if scenario.startswith("{") else scenario
    return kwargs


def _train_and_evaluate(spec: RunSpec, progress: ProgressFn | None) -> dict[str, Any]:
    entry = get_agent(spec.agent)
    kwargs = env_kwargs_for(spec)
    random.seed(spec.seed)
    np.random.seed(spec.seed % 2**32)
    clock = _Clock(spec.steps, spec.eval_steps(), progress)

    def make_train_env() -> gym.Env:
        return _CountSteps(gym.make(spec.env_id, **kwargs), clock)

    eval_envs = [
        entry.wrap_eval_env(gym.make(spec.env_id, **kwargs), spec.env_id)
        for _ in range(spec.last_episodes)
    ]
    goal_directed = is_goal_directed(spec.env_id, eval_envs[0])
    shortest = default_shortest_path_fn() if goal_directed else None
    seeds = eval_seeds(spec.eval_episodes, spec.eval_seed_base)
    last_seeds = eval_seeds(spec.last_episodes, spec.eval_seed_base)
    agent = entry.build(make_train_env, spec.seed, spec.env_id, spec.torch_threads)

    policy = batch_policy(agent)
    evals: list[dict[str, Any]] = []
    last_episodes: list[dict[str, Any]] = []

    def do_eval(step: int, wall: float | None = None, last: bool = False) -> None:
        nonlocal last_episodes
        t = time.perf_counter()
        wall = clock.train_time() if wall is None else wall
        run = last_seeds if last else seeds
        metrics, last_episodes = evaluate(eval_envs, policy, run, goal_directed, shortest)
        evals.append({"env_steps": int(step), "wall_time_s": wall, **metrics})
        clock.eval_time += time.perf_counter() - t

    clock.on_eval = do_eval
    clock.start()
    do_eval(0, last=not entry.learns)
    entry.learn(agent, spec.steps)
    train_time = clock.train_time()
    clock.flush()
    if entry.learns and (evals[-1]["env_steps"] != clock.count or clock.count == 0):
        do_eval(clock.count, train_time, last=True)
    for env in eval_envs:
        env.close()
    # SB3 models: their hyperparameters and torch thread count (baselines.baseline_info).
    info = baseline_info(agent)
    return {
        "env_steps": clock.count,
        "budget_exact": clock.count == spec.steps or not entry.learns,
        "train_wall_time_s": train_time,
        "eval_wall_time_s": clock.eval_time,
        "goal_directed": goal_directed,
        "env_kwargs": kwargs,
        "eval_seeds": seeds,
        "final_eval_seeds": last_seeds,
        "evals": evals,
        "final": evals[-1],
        "final_episodes": last_episodes,
        "agent_info": info,
    }


def execute_run(spec: RunSpec | dict[str, Any], progress: ProgressFn | None = None) -> dict:
    """Run one spec; returns its record. Exceptions become ``status="error"`` records.

    ``progress(n)`` is called with the number of env steps taken since its last call.
    KeyboardInterrupt and SystemExit are not caught: an interrupted run has no record.
    """
    if isinstance(spec, dict):
        spec = RunSpec.from_dict(spec)
    started = time.time()
    record: dict[str, Any] = {
        "run_id": spec.run_id,
        "spec": spec.to_dict(),
        "identity": spec.identity(),
        "status": "error",
        "started_at": started,
        "hardware": hardware_info(),
        "pid": os.getpid(),
    }
    try:
        record.update(_train_and_evaluate(spec, progress))
        record["status"] = "ok"
        record["error"] = None
    except Exception as exc:
        record["error"] = {
            "type": type(exc).__name__,
            "message": str(exc),
            "traceback": traceback.format_exc(),
        }
    record["finished_at"] = time.time()
    record["duration_s"] = record["finished_at"] - started
    return record
