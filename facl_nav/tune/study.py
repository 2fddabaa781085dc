"""The study of ``facl-nav tune``: Optuna's TPE sampler and median pruner, trials in
parallel, a study that resumes from its storage (``DIR/study.db``).

One trial: the agent's hyperparameters are drawn (:mod:`facl_nav.tune.spaces`), then the
agent is trained once per training seed (0, 1, ... ``seeds - 1``) for ``steps`` env steps.
During each training it is evaluated ``eval_points`` times (every ``steps // eval_points``
env steps, the last at the end) on the validation episodes (:func:`validation_seeds`,
``reset(seed=300000 + k)``: neither a training seed, below 100,000, nor an evaluation
seed, 100,000 + k), with its deterministic policy. Each evaluation's score is reported to
Optuna as intermediate value number ``seed_index * eval_points + point`` (so that the
median pruner compares a trial with the others at the same seed and the same point), and
the median pruner may stop the trial there (PRUNED; its last score is its value).

Score of an evaluation (:func:`score`): the validation success rate plus 0.01 times the
SPL, on a task with a goal; on a task without one (obstacle avoidance), plus 0.01 times
``r / (1 + |r|)`` of the mean return r. The tie-breaker is below 0.01, less than the step
of one episode's success for fewer than 100 validation episodes. The objective of a
finished trial is the mean over its seeds of the score at the end of training.

Trials run one after another in this process (``workers == 1``) or in a ``spawn`` process
pool, or as Ray tasks, each in its own process: it opens the study from its storage, asks
for a trial, runs it and tells the result (:func:`run_one_trial`). The sampler of the k-th
trial is ``TPESampler(seed=sampler_seed + k)`` (the sampler is stateless apart from its
random generator: the history comes from the storage), so that workers draw different
points. A trial that raises is told FAIL, with the error in its user attrs ``error``; the
study goes on. A trial left RUNNING by a killed run is marked FAIL (user attr
``interrupted``), is not counted, and its parameters are queued to be run again.
"""

from __future__ import annotations

import json
import math
import os
import random
import time
import traceback
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from facl_nav.evaluation import (
    EVAL_SEED_BASE,
    VALIDATION_SEED_BASE,
    batch_policy,
    default_shortest_path_fn,
    evaluate,
    is_goal_directed,
    validation_seeds,
)
from facl_nav.tune.spaces import TUNABLE_AGENTS, sample, to_kwargs

#: The name of the study inside ``DIR/study.db``.
STUDY_NAME = "facl-nav-tune"
#: The median pruner's settings: no pruning before this many trials have finished, nor at
#: a trial's first intermediate value.
PRUNER_STARTUP_TRIALS = 5
PRUNER_WARMUP_STEPS = 1
#: The weight of SPL (or of the squashed return) in the score (module docstring).
TIE_BREAK_WEIGHT = 0.01
#: The study's settings that must be the same to resume it.
STUDY_KEYS = ("env_id", "agent", "steps", "seeds", "eval_points", "val_episodes", "sampler_seed")


@dataclass(frozen=True)
class TuneConfig:
    """Everything that defines a study (and what a worker needs to run one trial)."""

    env_id: str
    agent: str
    steps: int
    out: str
    seeds: int = 2
    eval_points: int = 3
    val_episodes: int = 20
    sampler_seed: int = 0
    torch_threads: int = 1

    def __post_init__(self) -> None:
        if self.agent not in TUNABLE_AGENTS:
            raise ValueError(f"unknown agent {self.agent!r}; allowed: {', '.join(TUNABLE_AGENTS)}")
        if self.seeds < 2:
            raise ValueError(f"seeds must be at least 2, got {self.seeds}")
        if self.eval_points < 1 or self.val_episodes < 1:
            raise ValueError("eval_points and val_episodes must be >= 1")
        multiple = step_multiple(self.agent, self.env_id)
        if self.steps < self.eval_points * multiple:
            raise ValueError(
                f"--steps {self.steps} is below one evaluation: {self.agent} needs at least "
                f"--eval-points x {multiple} = {self.eval_points * multiple} env steps"
            )
        if self.steps % multiple:
            raise ValueError(
                f"--steps {self.steps} is not a multiple of {multiple}, the env copies "
                f"{self.agent} steps at once: the budget could not be met exactly"
            )

    @property
    def train_seeds(self) -> list[int]:
        return list(range(self.seeds))

    @property
    def storage_url(self) -> str:
        return f"sqlite:///{Path(self.out).resolve() / 'study.db'}"

    def eval_at(self) -> list[int]:
        """The env steps of the evaluations during training (the last one is at the end)."""
        every = self.steps // self.eval_points
        return [every * j for j in range(1, self.eval_points)]

    def settings(self) -> dict[str, Any]:
        return {k: getattr(self, k) for k in STUDY_KEYS}

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def step_multiple(agent: str, env_id: str) -> int:
    """The env steps the agent takes at once (its env copies, from the project's table)."""
    from facl_nav.bench.agents import get_agent

    return get_agent(agent).step_multiple(env_id)


def score(metrics: dict[str, Any], goal_directed: bool) -> float:
    """The score of one evaluation (module docstring)."""
    success = float(metrics["success_rate"])
    if goal_directed:
        spl = metrics.get("spl")
        tie = 0.0 if spl is None else float(spl)
    else:
        r = float(metrics.get("mean_return") or 0.0)
        tie = r / (1.0 + abs(r))
    return success + TIE_BREAK_WEIGHT * tie


def train_and_validate(
    config: TuneConfig,
    hp: dict[str, Any],
    seed: int,
    on_eval: Any = None,
) -> dict[str, Any]:
    """Train ``config.agent`` with hyperparameters ``hp`` for ``config.steps`` env steps
    from ``seed``, evaluating at :meth:`TuneConfig.eval_at` and at the end on the
    validation episodes; ``on_eval(point, metrics, env_steps)`` after each evaluation (it
    may raise to stop the training). Returns the last evaluation's metrics with
    ``env_steps``."""
    from facl_nav.bench.agents import get_agent
    from facl_nav.bench.runner import _Clock, _CountSteps

    if not 0 <= seed < EVAL_SEED_BASE:
        raise ValueError(f"a training seed must be in [0, {EVAL_SEED_BASE}), got {seed}")
    entry = get_agent(config.agent)
    kwargs = {"action_type": entry.action_type(config.env_id)}
    random.seed(seed)
    np.random.seed(seed % 2**32)
    clock = _Clock(config.steps, config.eval_at(), None)

    def make_train_env() -> gym.Env:
        return _CountSteps(gym.make(config.env_id, **kwargs), clock)

    seeds = validation_seeds(config.val_episodes)
    envs = [entry.wrap_eval_env(gym.make(config.env_id, **kwargs), config.env_id) for _ in seeds]
    goal_directed = is_goal_directed(config.env_id, envs[0])
    shortest = default_shortest_path_fn() if goal_directed else None
    agent = build_agent(config, hp, make_train_env, seed)
    policy = batch_policy(agent)
    point = 0
    last: dict[str, Any] = {}

    def do_eval(step: int) -> None:
        nonlocal point, last
        metrics, _ = evaluate(envs, policy, seeds, goal_directed, shortest)
        last = {**metrics, "env_steps": int(step), "score": score(metrics, goal_directed)}
        point += 1
        if on_eval is not None:
            on_eval(point - 1, last, int(step))

    clock.on_eval = do_eval
    try:
        entry.learn(agent, config.steps)
        do_eval(clock.count)
    finally:
        for env in envs:
            env.close()
    return last


def build_agent(config: TuneConfig, hp: dict[str, Any], make_env: Any, seed: int) -> Any:
    """The agent of a trial: FACL with ``hp`` over its preset, or an SB3 model with ``hp``
    over the project's table (``n_envs`` and the rescaling stay the table's)."""
    kwargs = to_kwargs(config.agent, hp)
    if config.agent == "facl":
        from facl_nav.agents.facl import FACL

        return FACL(make_env(), seed=seed, **kwargs)
    from facl_nav.agents.baselines import make_baseline

    return make_baseline(
        config.agent, make_env, seed=seed, env_id=config.env_id,
        torch_threads=config.torch_threads, **kwargs,
    )  # fmt: skip


def objective(trial: Any, config: TuneConfig) -> float:
    """One trial (module docstring): the mean final score over the training seeds."""
    import optuna

    hp = sample(trial, config.agent, step_multiple(config.agent, config.env_id))
    trial.set_user_attr("hyperparameters", json.loads(json.dumps(hp)))
    used = 0
    finals: list[dict[str, Any]] = []
    for index, seed in enumerate(config.train_seeds):

        def on_eval(
            point: int, metrics: dict[str, Any], steps: int, index: int = index, before: int = used
        ) -> None:
            trial.set_user_attr("env_steps", before + steps)
            trial.report(metrics["score"], index * config.eval_points + point)
            if trial.should_prune():
                raise optuna.TrialPruned(
                    f"pruned at seed {index}, evaluation {point}: score {metrics['score']:.3f}"
                )

        final = train_and_validate(config, hp, seed, on_eval)
        used += final["env_steps"]
        finals.append(final)
    trial.set_user_attr("env_steps", used)

    def mean(key: str) -> float | None:
        values = [f[key] for f in finals if f.get(key) is not None]
        return float(np.mean(values)) if values else None

    for key in ("success_rate", "spl", "mean_return", "collision_rate"):
        trial.set_user_attr(key, mean(key))
    return float(np.mean([f["score"] for f in finals]))


def open_study(config: TuneConfig, ordinal: int = 0) -> Any:
    """The study in ``config.out`` (created if absent), with the k-th trial's sampler."""
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    storage = optuna.storages.RDBStorage(
        config.storage_url, engine_kwargs={"connect_args": {"timeout": 120}}
    )
    return optuna.create_study(
        study_name=STUDY_NAME,
        storage=storage,
        direction="maximize",
        load_if_exists=True,
        sampler=optuna.samplers.TPESampler(seed=config.sampler_seed + ordinal),
        pruner=optuna.pruners.MedianPruner(
            n_startup_trials=PRUNER_STARTUP_TRIALS, n_warmup_steps=PRUNER_WARMUP_STEPS
        ),
    )


def run_one_trial(config: TuneConfig | dict[str, Any], ordinal: int) -> dict[str, Any]:
    """Open the study, ask for a trial, run it, tell its end; returns what happened. Never
    raises for an error of the trial (FAIL, with the error in its user attrs)."""
    import optuna

    if isinstance(config, dict):
        config = TuneConfig(**config)
    study = open_study(config, ordinal)
    trial = study.ask()
    t0 = time.perf_counter()
    outcome: dict[str, Any] = {"number": trial.number}
    try:
        value = objective(trial, config)
    except optuna.TrialPruned as exc:
        trial.set_user_attr("wall_time_s", time.perf_counter() - t0)
        trial.set_user_attr("pruned", str(exc))
        study.tell(trial, state=optuna.trial.TrialState.PRUNED)
        outcome.update(state="PRUNED", value=None)
    except Exception as exc:
        trial.set_user_attr("wall_time_s", time.perf_counter() - t0)
        trial.set_user_attr(
            "error",
            {"type": type(exc).__name__, "message": str(exc), "traceback": traceback.format_exc()},
        )
        study.tell(trial, state=optuna.trial.TrialState.FAIL)
        outcome.update(state="FAIL", value=None, error=f"{type(exc).__name__}: {exc}")
    else:
        trial.set_user_attr("wall_time_s", time.perf_counter() - t0)
        study.tell(trial, value)
        outcome.update(state="COMPLETE", value=value)
    return outcome


def counted(trial: Any) -> bool:
    """Does a trial count as done (finished, pruned, or failed by its own error)?"""
    from optuna.trial import TrialState

    if trial.state in (TrialState.COMPLETE, TrialState.PRUNED):
        return True
    return trial.state == TrialState.FAIL and not trial.user_attrs.get("interrupted")


def recover_interrupted(study: Any) -> int:
    """Mark the trials a killed run left RUNNING as FAIL (``interrupted``), queue their
    parameters again; returns how many. One ``facl-nav tune`` per DIR at a time."""
    from optuna.trial import TrialState

    stale = study.get_trials(deepcopy=False, states=(TrialState.RUNNING, TrialState.WAITING))
    n = 0
    for trial in stale:
        if trial.state == TrialState.WAITING:  # queued and not started: it will be asked
            continue
        study._storage.set_trial_user_attr(trial._trial_id, "interrupted", True)
        study.tell(trial.number, state=TrialState.FAIL)
        if trial.params:
            study.enqueue_trial(trial.params, skip_if_exists=False)
        n += 1
    return n


class StudyMismatch(ValueError):
    """DIR holds a study of other settings (agent, env, budget ...)."""


def prepare(config: TuneConfig) -> tuple[Any, int]:
    """Create or open the study, check that its settings are ``config``'s, recover the
    interrupted trials; returns (study, trials done)."""
    Path(config.out).mkdir(parents=True, exist_ok=True)
    study = open_study(config)
    stored = study.user_attrs.get("settings")
    if stored is None:
        study.set_user_attr("settings", config.settings())
        study.set_user_attr("wall_time_s", 0.0)
    elif stored != config.settings():
        diff = ", ".join(
            f"{k} {stored.get(k)!r} (asked {v!r})"
            for k, v in config.settings().items()
            if stored.get(k) != v
        )
        raise StudyMismatch(
            f"{config.out} holds a study with other settings: {diff}; use another --out"
        )
    recover_interrupted(study)
    return study, sum(counted(t) for t in study.get_trials(deepcopy=False))


def summarize(study: Any, config: TuneConfig, command: str, wall_time_s: float) -> dict:
    """What ``best.json`` holds."""
    from optuna.trial import TrialState

    from facl_nav.bench.runner import _cached_commit

    trials = study.get_trials(deepcopy=False)
    states: dict[str, int] = {}
    for t in trials:
        key = "INTERRUPTED" if t.user_attrs.get("interrupted") else t.state.name
        states[key] = states.get(key, 0) + 1
    complete = [t for t in trials if t.state == TrialState.COMPLETE]
    best = max(complete, key=lambda t: t.value) if complete else None
    hp = None if best is None else best.user_attrs.get("hyperparameters")
    return {
        "agent": config.agent,
        "env_id": config.env_id,
        "objective": (
            "mean over training seeds of validation success + 0.01 * SPL (goal tasks) or "
            "+ 0.01 * r / (1 + |r|) of the mean return (no goal), at the end of training"
        ),
        "best_value": None if best is None else best.value,
        "best_trial": None if best is None else best.number,
        "best_params": None if best is None else best.params,
        "best_hyperparameters": hp,
        "best_metrics": None
        if best is None
        else {k: best.user_attrs.get(k) for k in ("success_rate", "spl", "mean_return")},
        "trials_done": sum(counted(t) for t in trials),
        "trial_states": states,
        "failed": [
            {"number": t.number, "error": t.user_attrs.get("error", {}).get("message")}
            for t in trials
            if t.state == TrialState.FAIL and not t.user_attrs.get("interrupted")
        ],
        "budget": {
            "steps_per_run": config.steps,
            "seeds_per_trial": config.seeds,
            "env_steps_per_trial": config.steps * config.seeds,
        },
        "env_steps_used": int(sum(t.user_attrs.get("env_steps", 0) for t in trials)),
        "training_seeds": config.train_seeds,
        "validation_seeds": {"base": VALIDATION_SEED_BASE, "episodes": config.val_episodes},
        "eval_points": config.eval_points,
        "sampler": {"name": "TPESampler", "seed": config.sampler_seed},
        "pruner": {
            "name": "MedianPruner",
            "n_startup_trials": PRUNER_STARTUP_TRIALS,
            "n_warmup_steps": PRUNER_WARMUP_STEPS,
        },
        "command": command,
        "commit": _cached_commit(),
        "wall_time_s": wall_time_s,
        "storage": config.storage_url,
    }


# --- the rl-zoo YAML ------------------------------------------------------------------------
def zoo_entry(config: TuneConfig, hp: dict[str, Any]) -> dict[str, Any]:
    """One env's entry of the rl-zoo hyperparameter file: ``n_timesteps``, ``policy`` (SB3),
    the project's ``n_envs``, then the tuned hyperparameters; ``policy_kwargs`` as the zoo
    writes it, a ``dict(...)`` expression."""
    entry: dict[str, Any] = {"n_timesteps": config.steps}
    if config.agent != "facl":
        from facl_nav.agents.baselines import hyperparameters

        table = hyperparameters(config.agent, config.env_id)
        entry["policy"] = "MlpPolicy"
        entry["n_envs"] = int(table.get("n_envs", 1))
    for key, value in hp.items():
        if key == "policy_kwargs" and isinstance(value, dict):
            value = "dict(" + ", ".join(f"{k}={_py(v)}" for k, v in value.items()) + ")"
        entry[key] = value
    return entry


def _py(value: Any) -> str:
    if isinstance(value, str):
        return {"tanh": "nn.Tanh", "relu": "nn.ReLU"}.get(value, repr(value))
    if isinstance(value, dict):
        return "dict(" + ", ".join(f"{k}={_py(v)}" for k, v in value.items()) + ")"
    return repr(value)


def dump_yaml(data: dict[str, Any]) -> str:
    """``data`` as YAML: PyYAML if it is installed, else a small writer (mappings, lists of
    scalars, scalars), which is all an rl-zoo file holds."""
    try:
        import yaml
    except ImportError:
        return _tiny_yaml(data)
    return yaml.safe_dump(data, sort_keys=False, default_flow_style=False)


def _scalar(value: Any) -> str:
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):
        return repr(value) if math.isfinite(value) else (".nan" if value != value else ".inf")
    return json.dumps(str(value))  # a double-quoted YAML string


def _tiny_yaml(data: dict[str, Any], indent: int = 0) -> str:
    lines = []
    pad = " " * indent
    for key, value in data.items():
        if isinstance(value, dict):
            lines.append(f"{pad}{_scalar(key) if '/' in str(key) else key}:")
            lines.append(_tiny_yaml(value, indent + 2).rstrip("\n"))
        elif isinstance(value, list):
            lines.append(f"{pad}{key}: [{', '.join(_scalar(v) for v in value)}]")
        else:
            lines.append(f"{pad}{key}: {_scalar(value)}")
    return "\n".join(lines) + "\n"


def write_outputs(study: Any, config: TuneConfig, command: str, wall_time_s: float) -> dict:
    """Write ``DIR/best.json`` and ``DIR/<agent>.yml``; returns the summary."""
    summary = summarize(study, config, command, wall_time_s)
    out = Path(config.out)
    (out / "best.json").write_text(json.dumps(summary, indent=2) + "\n")
    hp = summary["best_hyperparameters"]
    if hp is not None:
        header = (
            f"# facl-nav tune: best of {summary['trials_done']} trials (objective "
            f"{summary['best_value']:.4f}, trial {summary['best_trial']}); {command}\n"
        )
        body = dump_yaml({config.env_id: zoo_entry(config, hp)})
        (out / f"{config.agent}.yml").write_text(header + body)
    return summary


# --- running the trials -----------------------------------------------------------------
def _pool_trial(config: dict[str, Any], ordinal: int) -> dict[str, Any]:
    return run_one_trial(config, ordinal)


def _run_local(config: TuneConfig, ordinals: list[int], workers: int, on_done: Any) -> None:
    if workers == 1 or len(ordinals) <= 1:
        for k in ordinals:
            on_done(run_one_trial(config, k))
        return
    import multiprocessing as mp
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

    from facl_nav.bench.backends import _init_worker

    ctx = mp.get_context("spawn")
    pool = ProcessPoolExecutor(
        max_workers=min(workers, len(ordinals)), mp_context=ctx,
        initializer=_init_worker, initargs=(None, os.getpid()),
    )  # fmt: skip
    try:
        pending = {pool.submit(_pool_trial, config.to_dict(), k): k for k in ordinals}
        todo = set(pending)
        while todo:
            done, todo = wait(todo, timeout=0.5, return_when=FIRST_COMPLETED)
            for fut in done:
                try:
                    on_done(fut.result())
                except Exception as exc:  # the worker died (its trial stays RUNNING)
                    on_done({"number": None, "state": "FAIL", "error": f"worker died: {exc}"})
    except BaseException:
        procs = list((getattr(pool, "_processes", None) or {}).values())
        pool.shutdown(wait=False, cancel_futures=True)
        for proc in procs:
            if proc.is_alive():
                proc.terminate()
        raise
    else:
        pool.shutdown(wait=True)


def _run_ray(
    config: TuneConfig, ordinals: list[int], workers: int, on_done: Any, address: str | None
) -> None:
    import ray

    from facl_nav.bench.backends import init_ray

    started = init_ray(address, workers)
    try:
        remote = ray.remote(num_cpus=1, max_retries=0)(_pool_trial)
        refs = [remote.remote(config.to_dict(), k) for k in ordinals]
        pending = list(refs)
        try:
            while pending:
                done, pending = ray.wait(pending, num_returns=1, timeout=0.5)
                for ref in done:
                    try:
                        on_done(ray.get(ref))
                    except Exception as exc:  # the task's worker died
                        on_done({"number": None, "state": "FAIL", "error": f"ray task: {exc}"})
        except BaseException:
            for ref in pending:
                ray.cancel(ref, force=True)
            raise
    finally:
        if started:
            ray.shutdown()


def run_study(
    config: TuneConfig,
    trials: int,
    workers: int = 1,
    backend: str = "local",
    ray_address: str | None = None,
    progress: bool = True,
    command: str = "",
) -> dict[str, Any]:
    """Run the study up to ``trials`` trials done (those of an earlier run count), write
    ``best.json`` and the YAML, and return the summary (``interrupted`` True after Ctrl-C:
    the files are written and the same command resumes)."""
    from tqdm import tqdm

    study, done = prepare(config)
    todo = list(range(done, max(done, trials)))
    t0 = time.perf_counter()
    previous = float(study.user_attrs.get("wall_time_s", 0.0))
    best: list[float | None] = [_best_value(study)]
    bar = tqdm(
        total=trials, initial=min(done, trials), desc=f"tune {config.agent} {config.env_id}",
        unit="trial", disable=not progress,
    )  # fmt: skip
    if best[0] is not None:
        bar.set_postfix(best=f"{best[0]:.3f}")

    def on_done(outcome: dict[str, Any]) -> None:
        value = outcome.get("value")
        if value is not None and (best[0] is None or value > best[0]):
            best[0] = value
        bar.update(1)
        bar.set_postfix(best="n/a" if best[0] is None else f"{best[0]:.3f}")
        if outcome["state"] == "FAIL":
            bar.write(f"trial {outcome['number']} failed: {outcome.get('error')}")

    interrupted = False
    try:
        if backend == "ray":
            _run_ray(config, todo, workers, on_done, ray_address)
        else:
            _run_local(config, todo, workers, on_done)
    except KeyboardInterrupt:
        interrupted = True
    finally:
        bar.close()
    wall = previous + time.perf_counter() - t0
    study = open_study(config)
    study.set_user_attr("wall_time_s", wall)
    if interrupted:
        recover_interrupted(study)
    summary = write_outputs(study, config, command, wall)
    summary["interrupted"] = interrupted
    return summary


def _best_value(study: Any) -> float | None:
    try:
        return float(study.best_value)
    except ValueError:  # no finished trial yet
        return None
