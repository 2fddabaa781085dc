"""Stable-Baselines3 baselines (PPO, DQN, A2C, SAC, TD3) with one documented hyperparameter table.

Everything an SB3 baseline needs to be compared fairly with FACL lives here:

* :data:`HYPERPARAMS`, one table: algorithm -> behaviour -> constructor keyword arguments.
  The starting points are rl-baselines3-zoo's classic-control settings (``hyperparams/*.yml``
  of the zoo); what we changed and why is written next to each entry.
* :data:`ACTION_TYPES`: the env action variant each algorithm uses on each behaviour
  (``action_type=`` kwarg of the facl-nav envs). DQN needs ``"discrete"``; SAC and TD3
  need ``"continuous"``.
* :func:`task_of`: the behaviour of an env id (the ``task`` of its registration kwargs, or of
  the ``gym.make`` kwargs, or of an env). Both tables are keyed by behaviour (the task name:
  ``goal_seeking``, ``obstacle_avoidance``, ``fused``), so every reward version of a
  behaviour (``facl_nav/GoalSeeking-v0`` and ``-v1``, ``facl_nav/P2OS-v0`` with
  ``task="goal_seeking"``) gets the same entry. An env whose behaviour cannot be told gets
  :data:`DEFAULT_HYPERPARAMS` and :data:`DEFAULT_ACTION_TYPES`.
* :func:`configure_torch`: torch's thread count is fixed explicitly (and returned, so that
  callers record it); results are reproducible for a given seed and thread count.
* :func:`make_baseline`: builds the model on CPU (``device="cpu"``) over a ``DummyVecEnv``
  (never ``SubprocVecEnv``: the machines here have 2 cores and runs are parallelised
  across processes instead); :func:`baseline_info` says what it used for a model, and
  :func:`algorithm_class` gives the SB3 class of an algorithm's name (to ``load`` a model).
* :class:`StopAtBudget`: an SB3 callback that stops training at an exact env-step budget
  (PPO and DQN otherwise overshoot to the end of their rollout / train_freq chunk).
* :func:`save_baseline`, :func:`load_baseline`, :func:`read_baseline_meta`: an SB3 model
  file that carries its task. SB3 writes a zip archive; :func:`save_baseline` adds one
  member to it, ``facl_nav.json`` (:data:`META_MEMBER`), holding the algorithm, the env id
  and its version, the task settings (:meth:`facl_nav.envs.task_config.TaskConfig.to_dict`,
  action variant included), whether observations are rescaled (:func:`wrap_observation`)
  and the spaces. SB3's own ``load`` ignores the member; ``facl-nav run`` reads it to drive
  the model on the robot in the task it learned. A model saved without it (by
  ``model.save`` directly, or before facl-nav recorded it) can be given its task once with
  :func:`record_task`. :func:`model_kind` tells a FACL ``.npz`` from an SB3 ``.zip`` by
  content.

Observations are rescaled to [-1, 1] from the env's finite Box bounds with Gymnasium's
``RescaleObservation`` wrapper (:func:`wrap_observation`), a fixed affine map applied to the
training and the evaluation env alike. It replaces the zoo's ``normalize: true``
(``VecNormalize``), whose running statistics would have to be carried into evaluation.

PPO's action variant is chosen per task from a small measurement (2 seeds, 24 000 env
steps, 10 held-out evaluation episodes, the table's hyperparameters; final evaluation;
measured before goal seeking's time limit went from 600 to 1000 steps):

=============  =============================  ==============================
task           discrete (paper's action set)  continuous (Box, Gaussian)
=============  =============================  ==============================
goal seeking   success 0, 0; return 85, 287   success 0, 0; return 44, 56
avoidance      success 1, 1; return 809, 682  success 1, 1; return 638, 622
               (at 18 000 steps)              (at 18 000 steps)
fusion         success 0.0, 0.1              success 0.2, 0.2
=============  =============================  ==============================

so PPO uses ``discrete`` on goal seeking and avoidance and ``continuous`` on fusion
(:data:`ACTION_TYPES`). Two seeds are weak evidence; rerun ``facl-nav bench`` with both
variants before relying on the choice.
"""

from __future__ import annotations

import json
import weakref
import zipfile
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from facl_nav.registration import env_id_version

#: The behaviours, the keys of the tables (the envs' task names).
GOAL_SEEKING = "goal_seeking"
OBSTACLE_AVOIDANCE = "obstacle_avoidance"
FUSION = "fused"
TASKS = (GOAL_SEEKING, OBSTACLE_AVOIDANCE, FUSION)

#: One env id of each behaviour (version 0, the paper's reward; the v1 twins get the same
#: table entries).
GOAL = "facl_nav/GoalSeeking-v0"
AVOID = "facl_nav/ObstacleAvoidance-v0"
FUSED = "facl_nav/FusedNavigation-v0"
TASK_IDS = (GOAL, AVOID, FUSED)

#: Default torch intra-op threads per run (one run per core on a 2-core machine).
DEFAULT_TORCH_THREADS = 1

#: Env action variant per algorithm and behaviour (see the module docstring for PPO's choice).
ACTION_TYPES: dict[str, dict[str, str]] = {
    "ppo": {GOAL_SEEKING: "discrete", OBSTACLE_AVOIDANCE: "discrete", FUSION: "continuous"},
    "dqn": {task: "discrete" for task in TASKS},
    "a2c": {task: "discrete" for task in TASKS},
    "sac": {task: "continuous" for task in TASKS},
    "td3": {task: "continuous" for task in TASKS},
}
#: Variant for an env whose behaviour is not in the table.
DEFAULT_ACTION_TYPES: dict[str, str] = {
    "ppo": "discrete",
    "dqn": "discrete",
    "a2c": "discrete",
    "sac": "continuous",
    "td3": "continuous",
}


def task_of(
    env_id: str | None = None,
    env_kwargs: Mapping[str, Any] | None = None,
    env: gym.Env | None = None,
) -> str | None:
    """The behaviour (task name) the tables use for an env, or None if it cannot be told.

    Args:
        env_id: a registered env id (its registration kwargs are read; any version), or a
            task name itself (``"fused"``).
        env_kwargs: the ``gym.make`` kwargs, which override the registration's (``task=``
            or ``task_config=``, e.g. for ``facl_nav/P2OS-v0``).
        env: an env; its ``env.unwrapped.task_config.name`` decides before anything else.

    A facl-nav env id given no task is the envs' default behaviour (fused); an id of
    another package, or an unknown one, gives None.
    """
    if env is not None:
        config = getattr(env.unwrapped, "task_config", None)
        name = getattr(config, "name", None) or getattr(
            getattr(env.unwrapped, "task", None), "name", None
        )
        if name in TASKS:
            return name
    if env_id in TASKS:
        return env_id
    spec = gym.registry.get(env_id) if env_id else None
    if spec is None and not env_kwargs:
        return None
    entry = spec.entry_point if spec is not None else None
    kwargs = {**(spec.kwargs if spec is not None else {}), **(env_kwargs or {})}
    if "task" not in kwargs and "task_config" not in kwargs:
        if not (isinstance(entry, str) and entry.startswith("facl_nav.")):
            return None
    from facl_nav.envs.task_config import VERSION_DEFAULT, TaskConfigError, resolve_task_config

    try:
        name = resolve_task_config(
            kwargs.get("task_config"), task=kwargs.get("task", VERSION_DEFAULT)
        ).name
    except (TaskConfigError, TypeError, ValueError):
        return None
    return name if name in TASKS else None


def action_type(algo: str, env_id: str | None, env_kwargs: Mapping[str, Any] | None = None) -> str:
    """The env ``action_type`` that ``algo`` uses on ``env_id``'s behaviour (:func:`task_of`;
    ``env_id`` may also be a task name)."""
    key = _check_algo(algo)
    return ACTION_TYPES[key].get(task_of(env_id, env_kwargs) or "", DEFAULT_ACTION_TYPES[key])


def _linear(start: float) -> Callable[[float], float]:
    """The zoo's ``lin_<start>`` schedule: ``start * progress_remaining`` (1 -> 0)."""

    def schedule(progress_remaining: float) -> float:
        return progress_remaining * start

    schedule.__name__ = f"lin_{start:g}"
    return schedule


# --- the table ------------------------------------------------------------------------
# Keys are SB3 constructor kwargs, plus "n_envs" (DummyVecEnv copies) and "rescale_obs".
#
# PPO: zoo CartPole-v1 ("Tuned"): n_envs 8, n_steps 32, batch 256, gae_lambda 0.8,
#   gamma 0.98, n_epochs 20, ent_coef 0, lr lin_1e-3, clip lin_0.2. We keep it, with
#   gamma 0.99 on goal seeking (episodes reach 600-1000 steps of 0.1 s and the goal is tens
#   of steps away), gamma 0.9 on the fusion (FACL's, the paper's; see FUSION_GAMMA), and
#   ent_coef 0.01 on avoidance (a 5-action task where an early deterministic "turn
#   forever" policy collects a positive reward).
# DQN: zoo MountainCar-v0 ("Tuned"): lr 4e-3, batch 128, buffer 10k, learning_starts 1000,
#   gamma 0.98, target_update_interval 600, train_freq 16, gradient_steps 8,
#   exploration_fraction 0.2, final eps 0.07, net [256, 256]. SB3's own DQN defaults
#   (learning_starts 100 in 2.x but buffer 1e6, train_freq 4, target every 10k steps,
#   exploration over 10 % of the run) barely move on budgets of a few 10k steps.
#   gamma 0.99 on goal seeking and 0.9 on the fusion, as for PPO.
# A2C: zoo CartPole-v1: n_envs 8, ent_coef 0 (the rest are SB3 defaults).
# SAC: zoo Pendulum-v1: lr 1e-3 (the rest are SB3 defaults), with learning_starts lowered
#   to 1000 to fit small budgets.
# TD3: zoo Pendulum-v1 (td3.yml): lr 1e-3, gamma 0.98, Gaussian action noise of std 0.1
#   ("noise_type: normal, noise_std: 0.1", here the key "noise_std", turned into SB3's
#   NormalActionNoise by make_baseline), net [400, 300]; learning_starts lowered from
#   10,000 to 1000 and buffer_size from 200k to 100k to fit small budgets, as for SAC.
#: The discount of PPO and DQN on the fusion: FACL's (the paper's, section 4.3). The fused
#: v1 reward pays up to 0.7 a step for turning towards the goal with the avoidance term
#: silent, and 10 once on arriving: circling the goal forever is worth 0.7 / (1 - gamma),
#: 70 at gamma 0.99, against about 10 for arriving, so at 0.99 the reward's optimum is not
#: to arrive. Measured on FusedNavigation-v1, seed 0 (benchmarks/screens/sb3_gamma_screen.py):
#: PPO 0.84 held-out success at 300k steps with 0.9 against 0.10 with 0.99; DQN 0.82 at
#: 100k against 0.25 (benchmarks/RESULTS.md, "The discount of the SB3 agents").
FUSION_GAMMA = 0.9
_PPO_BASE: dict[str, Any] = {
    "n_envs": 8,
    "n_steps": 32,
    "batch_size": 256,
    "gae_lambda": 0.8,
    "gamma": 0.98,
    "n_epochs": 20,
    "ent_coef": 0.0,
    "learning_rate": _linear(1e-3),
    "clip_range": _linear(0.2),
    "rescale_obs": True,
}
_DQN_BASE: dict[str, Any] = {
    "n_envs": 1,
    "learning_rate": 4e-3,
    "batch_size": 128,
    "buffer_size": 10_000,
    "learning_starts": 1000,
    "gamma": 0.98,
    "target_update_interval": 600,
    "train_freq": 16,
    "gradient_steps": 8,
    "exploration_fraction": 0.2,
    "exploration_final_eps": 0.07,
    "policy_kwargs": {"net_arch": [256, 256]},
    "rescale_obs": True,
}
_A2C_BASE: dict[str, Any] = {"n_envs": 8, "ent_coef": 0.0, "rescale_obs": True}
_SAC_BASE: dict[str, Any] = {
    "n_envs": 1,
    "learning_rate": 1e-3,
    "learning_starts": 1000,
    "rescale_obs": True,
}
_TD3_BASE: dict[str, Any] = {
    "n_envs": 1,
    "learning_rate": 1e-3,
    "gamma": 0.98,
    "buffer_size": 100_000,
    "learning_starts": 1000,
    "noise_std": 0.1,
    "policy_kwargs": {"net_arch": [400, 300]},
    "rescale_obs": True,
}

#: algorithm -> behaviour -> keyword arguments (see the comments above for the sources).
HYPERPARAMS: dict[str, dict[str, dict[str, Any]]] = {
    "ppo": {
        GOAL_SEEKING: {**_PPO_BASE, "gamma": 0.99},
        OBSTACLE_AVOIDANCE: {**_PPO_BASE, "ent_coef": 0.01},
        FUSION: {**_PPO_BASE, "gamma": FUSION_GAMMA},
    },
    "dqn": {
        GOAL_SEEKING: {**_DQN_BASE, "gamma": 0.99},
        OBSTACLE_AVOIDANCE: dict(_DQN_BASE),
        FUSION: {**_DQN_BASE, "gamma": FUSION_GAMMA},
    },
    "a2c": {task: dict(_A2C_BASE) for task in TASKS},
    "sac": {task: dict(_SAC_BASE) for task in TASKS},
    "td3": {task: dict(_TD3_BASE) for task in TASKS},
}

#: Settings for an env whose behaviour is not in the table (tests, user envs): the zoo's
#: bases.
DEFAULT_HYPERPARAMS: dict[str, dict[str, Any]] = {
    "ppo": _PPO_BASE,
    "dqn": _DQN_BASE,
    "a2c": _A2C_BASE,
    "sac": _SAC_BASE,
    "td3": _TD3_BASE,
}

ALGORITHMS = tuple(HYPERPARAMS)


#: The ``noise_type`` values :func:`make_baseline` takes (as rl-baselines3-zoo names them).
NOISE_TYPES = ("normal", "ornstein-uhlenbeck", None)


def algorithm_class(algo: str) -> type:
    """The SB3 class of ``algo`` (``"ppo"`` -> ``PPO``, any case); an unknown name is a
    ValueError listing :data:`ALGORITHMS`. Imports Stable-Baselines3."""
    key = _check_algo(algo)
    from stable_baselines3 import A2C, DQN, PPO, SAC, TD3

    return {"ppo": PPO, "dqn": DQN, "a2c": A2C, "sac": SAC, "td3": TD3}[key]


#: What :func:`make_baseline` recorded of each model it built, read by
#: :func:`baseline_info`; weak keys, so that an entry goes with its model.
_BUILT: weakref.WeakKeyDictionary[Any, dict[str, Any]] = weakref.WeakKeyDictionary()


def baseline_info(model: Any) -> dict[str, Any]:
    """What :func:`make_baseline` recorded of ``model`` (a copy): ``algo``, ``env_id``,
    ``task`` (the behaviour whose table entry was used, None for the zoo base),
    ``task_config`` (the dict of the env's :class:`~facl_nav.envs.task_config.TaskConfig`,
    None for an env without one), ``n_envs``, ``rescale_obs``, ``hyperparameters``
    (JSON-friendly) and ``torch_threads``. An empty dict for any other object (a loaded
    model, a FACL agent)."""
    try:
        return dict(_BUILT.get(model, {}))
    except TypeError:  # not weak-referenceable: not a model make_baseline built
        return {}


def _check_algo(algo: str) -> str:
    key = algo.lower()
    if key not in HYPERPARAMS:
        raise ValueError(f"unknown SB3 algorithm {algo!r}; allowed: {', '.join(ALGORITHMS)}")
    return key


def hyperparameters(
    algo: str, env_id: str | None, env_kwargs: Mapping[str, Any] | None = None
) -> dict[str, Any]:
    """A copy of the table entry for ``algo`` on ``env_id``'s behaviour (:func:`task_of`;
    ``env_id`` may also be a task name), the zoo base if the behaviour is not listed."""
    key = _check_algo(algo)
    table = HYPERPARAMS[key].get(task_of(env_id, env_kwargs) or "")
    return dict(table if table is not None else DEFAULT_HYPERPARAMS[key])


def describe_hyperparameters(params: dict[str, Any]) -> dict[str, Any]:
    """The table entry in JSON-friendly form (schedules become their ``lin_x`` names)."""
    out: dict[str, Any] = {}
    for key, value in params.items():
        out[key] = value.__name__ if callable(value) else value
    return out


def configure_torch(threads: int = DEFAULT_TORCH_THREADS) -> int:
    """Fix torch's intra-op thread count; returns the count now in force."""
    import torch

    if threads < 1:
        raise ValueError(f"torch threads must be a positive integer, got {threads}")
    torch.set_num_threads(int(threads))
    return int(torch.get_num_threads())


def wrap_observation(env: gym.Env) -> gym.Env:
    """Rescale a finite Box observation to [-1, 1] (other spaces are returned unchanged)."""
    space = env.observation_space
    if (
        isinstance(space, gym.spaces.Box)
        and np.all(np.isfinite(space.low))
        and np.all(np.isfinite(space.high))
    ):
        low = np.full(space.shape, -1.0, dtype=np.float32)
        high = np.full(space.shape, 1.0, dtype=np.float32)
        return gym.wrappers.RescaleObservation(env, low, high)
    return env


def _stop_at_budget_class() -> type:
    from stable_baselines3.common.callbacks import BaseCallback

    class StopAtBudget(BaseCallback):
        """Stop SB3 training once ``budget`` env steps (over all env copies) were taken."""

        def __init__(self, budget: int) -> None:
            super().__init__(verbose=0)
            self.budget = int(budget)

        def _on_step(self) -> bool:
            return self.num_timesteps < self.budget

    return StopAtBudget


def stop_at_budget(budget: int) -> Any:
    """An SB3 callback that ends ``learn`` after exactly ``budget`` env steps (see module)."""
    return _stop_at_budget_class()(budget)


def make_baseline(
    algo: str,
    env: gym.Env | Callable[[], gym.Env] | str,
    seed: int,
    env_id: str | None = None,
    torch_threads: int = DEFAULT_TORCH_THREADS,
    env_kwargs: dict[str, Any] | None = None,
    **overrides: Any,
) -> Any:
    """Build an SB3 model with the table's hyperparameters, on CPU.

    Args:
        algo: ``"ppo"``, ``"dqn"``, ``"a2c"``, ``"sac"`` or ``"td3"``.
        env: an env id, an env factory (called once per ``n_envs`` copy), or an env
            (then ``n_envs`` is forced to 1). An id gets ``action_type`` from
            :data:`ACTION_TYPES` unless ``env_kwargs`` sets it.
        seed: seed of the model and of the env copies (copy ``i`` is seeded ``seed + i``).
        env_id: the id whose behaviour's table entry to use (defaults to ``env`` when it is
            an id; with an env and no id, the env's own task decides).
        torch_threads: torch intra-op threads, set with :func:`configure_torch`.
        env_kwargs: kwargs for ``gym.make`` when ``env`` is an id; with a factory they only
            tell the behaviour (:func:`task_of`, e.g. ``task=`` of ``facl_nav/P2OS-v0``).
        **overrides: replace table entries (``n_envs``, ``rescale_obs``, ``noise_std`` and
            ``noise_type`` included: ``noise_std`` is the std of an action noise for the
            off-policy algorithms that take one, of :data:`NOISE_TYPES` ``noise_type``,
            ``"normal"`` by default, SB3's ``NormalActionNoise``; ``None`` for none).

    Returns:
        The SB3 model; :func:`baseline_info` ``(model)`` gives the behaviour whose table
        entry was used (``task``, None for the zoo base), the hyperparameters and the
        torch thread count.
    """
    from stable_baselines3.common.vec_env import DummyVecEnv

    key = _check_algo(algo)
    task = task_of(env_id, env_kwargs)
    if isinstance(env, str):
        env_id = env_id or env
        task = task_of(env_id, env_kwargs)
        kwargs = {"action_type": action_type(key, env, env_kwargs), **(env_kwargs or {})}
        ident = env

        def factory() -> gym.Env:
            return gym.make(ident, **kwargs)

    elif isinstance(env, gym.Env):
        single = env
        overrides.setdefault("n_envs", 1)
        if env_id is None:
            task = task_of(env=env)

        def factory() -> gym.Env:
            return single

    else:
        factory = env

    params = hyperparameters(key, task)
    params.update(overrides)
    n_envs = int(params.pop("n_envs", 1))
    rescale = bool(params.pop("rescale_obs", False))
    noise_std = params.pop("noise_std", None)
    noise_type = params.pop("noise_type", "normal")
    if noise_type not in NOISE_TYPES:
        raise ValueError(f"noise_type must be one of {NOISE_TYPES}, got {noise_type!r}")
    if isinstance(env, gym.Env) and n_envs != 1:
        raise ValueError("pass an env factory or an id (not an env instance) to use n_envs > 1")
    threads = configure_torch(torch_threads)

    def make_one() -> gym.Env:
        e = factory()
        return wrap_observation(e) if rescale else e

    vec = DummyVecEnv([make_one for _ in range(n_envs)])
    if noise_std is not None and noise_type is not None:
        from stable_baselines3.common.noise import NormalActionNoise, OrnsteinUhlenbeckActionNoise

        dim = int(np.prod(vec.action_space.shape))
        noise = NormalActionNoise if noise_type == "normal" else OrnsteinUhlenbeckActionNoise
        params["action_noise"] = noise(np.zeros(dim), np.full(dim, float(noise_std)))
    model = algorithm_class(key)("MlpPolicy", vec, seed=seed, device="cpu", verbose=0, **params)
    recorded = {k: v for k, v in params.items() if k != "action_noise"}
    if noise_std is not None:
        recorded["noise_std"] = float(noise_std)
        recorded["noise_type"] = noise_type
    config = getattr(vec.envs[0].unwrapped, "task_config", None)
    _BUILT[model] = {
        "algo": key,
        "env_id": env_id,
        "task": task,
        "task_config": None if config is None else config.to_dict(),
        "n_envs": n_envs,
        "rescale_obs": rescale,
        "hyperparameters": describe_hyperparameters(recorded),
        "torch_threads": threads,
    }
    return model


# --- model files that carry their task ---------------------------------------------------

#: The member :func:`save_baseline` adds to SB3's zip archive.
META_MEMBER = "facl_nav.json"
#: Its ``format`` field, and the format versions this code reads.
META_FORMAT = "facl-nav SB3 model"
META_FORMAT_VERSION = 1
#: The fields of the member (all written by :func:`save_baseline`).
META_KEYS = (
    "format",
    "format_version",
    "algo",
    "env_id",
    "env_version",
    "task_config",
    "rescale_obs",
    "observation_shape",
    "action_space",
)


class BaselineFileError(ValueError):
    """An SB3 model file that cannot be used: not one, damaged, or without its task."""


class MissingTaskError(BaselineFileError):
    """An SB3 model file without the :data:`META_MEMBER` that says its task."""


def fits_spaces(model: Any, observation_space: gym.Space, action_space: gym.Space) -> bool:
    """Does an SB3 model act on these spaces (same observation shape, same action space)?"""
    return (
        model.observation_space.shape == observation_space.shape
        and model.action_space == action_space
    )


def model_kind(path: str | Path) -> str | None:
    """``"facl"`` for a FACL model (an ``.npz`` archive with a ``meta`` header), ``"sb3"``
    for an SB3 model (a zip with ``data`` and ``policy.pth``), None for anything else (no
    file, not a zip, another zip). Read from the content, whatever the file's suffix."""
    try:
        with zipfile.ZipFile(path) as archive:
            names = set(archive.namelist())
    except (OSError, zipfile.BadZipFile, ValueError):
        return None
    if "meta.npy" in names:
        return "facl"
    if "data" in names and "policy.pth" in names:
        return "sb3"
    return None


def _space_record(space: gym.Space) -> dict[str, Any]:
    if isinstance(space, gym.spaces.Discrete):
        return {"type": "Discrete", "n": int(space.n)}
    if isinstance(space, gym.spaces.Box):
        return {"type": "Box", "shape": list(space.shape)}
    return {"type": type(space).__name__}


def _meta_record(
    model: Any,
    algo: str,
    env_id: str | None,
    task_config: Any,
    rescale_obs: bool,
) -> dict[str, Any]:
    from facl_nav.envs.task_config import TaskConfig

    config = TaskConfig.coerce(task_config)
    action = model.action_space
    wanted = "discrete" if isinstance(action, gym.spaces.Discrete) else "continuous"
    if config.action_type != wanted:
        raise BaselineFileError(
            f"the model acts in {action} but its task config says action_type"
            f" {config.action_type!r}"
        )
    return {
        "format": META_FORMAT,
        "format_version": META_FORMAT_VERSION,
        "algo": _check_algo(algo),
        "env_id": env_id,
        "env_version": env_id_version(env_id),
        "task_config": config.to_dict(),
        "rescale_obs": bool(rescale_obs),
        "observation_shape": list(model.observation_space.shape),
        "action_space": _space_record(action),
    }


def _write_meta(path: Path, record: dict[str, Any]) -> None:
    """Add (or replace) :data:`META_MEMBER` in the zip at ``path``."""
    text = json.dumps(record, indent=2) + "\n"
    with zipfile.ZipFile(path) as archive:
        present = META_MEMBER in archive.namelist()
    if not present:
        with zipfile.ZipFile(path, "a", compression=zipfile.ZIP_DEFLATED) as archive:
            archive.writestr(META_MEMBER, text)
        return
    tmp = path.with_name(path.name + ".tmp")  # zipfile cannot replace a member: copy
    with zipfile.ZipFile(path) as src, zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as dst:
        for item in src.infolist():
            if item.filename != META_MEMBER:
                dst.writestr(item, src.read(item.filename))
        dst.writestr(META_MEMBER, text)
    tmp.replace(path)


def save_baseline(
    model: Any,
    path: str | Path,
    *,
    env_id: str | None = None,
    task_config: Any = None,
    rescale_obs: bool | None = None,
) -> Path:
    """Save an SB3 model with its task: ``model.save(path)`` (``.zip`` appended if
    missing), then the :data:`META_MEMBER` added to the archive. Returns the path written.

    What :func:`baseline_info` recorded of a :func:`make_baseline` model fills each
    argument not given; for another model the task config is read from its env
    (``model.get_env()``, whose first copy's ``unwrapped.task_config``). A model whose task
    cannot be told is a :class:`BaselineFileError` (nothing written)."""
    info = baseline_info(model)
    algo = info.get("algo") or type(model).__name__.lower()
    env_id = env_id if env_id is not None else info.get("env_id")
    if task_config is None:
        task_config = info.get("task_config")
    if task_config is None and model.get_env() is not None:
        task_config = getattr(model.get_env().get_attr("unwrapped")[0], "task_config", None)
    if task_config is None:
        raise BaselineFileError(
            "cannot tell the task of this SB3 model: pass task_config= (a TaskConfig or its dict)"
        )
    if rescale_obs is None:
        rescale_obs = bool(info.get("rescale_obs", False))
    record = _meta_record(model, algo, env_id, task_config, rescale_obs)
    path = Path(path)
    if path.suffix != ".zip":
        path = path.with_name(path.name + ".zip")
    path.parent.mkdir(parents=True, exist_ok=True)
    model.save(path)
    _write_meta(path, record)
    return path


def read_baseline_meta(path: str | Path) -> dict[str, Any]:
    """The :data:`META_MEMBER` of an SB3 model file, checked (every key, a known algorithm,
    a valid task config); :class:`MissingTaskError` if the file has none,
    :class:`BaselineFileError` for anything else wrong. Does not import SB3."""
    from facl_nav.envs.task_config import TaskConfig

    path = Path(path)
    if model_kind(path) != "sb3":
        raise BaselineFileError(f"{path} is not a Stable-Baselines3 model file")
    with zipfile.ZipFile(path) as archive:
        if META_MEMBER not in archive.namelist():
            raise MissingTaskError(f"{path} does not record the task it was trained on")
        try:
            record = json.loads(archive.read(META_MEMBER).decode())
        except (UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise BaselineFileError(f"{path}: its {META_MEMBER} is not valid JSON: {exc}") from None
    if not isinstance(record, dict) or record.get("format") != META_FORMAT:
        raise BaselineFileError(f"{path}: its {META_MEMBER} is not a {META_FORMAT} record")
    if record.get("format_version") != META_FORMAT_VERSION:
        raise BaselineFileError(
            f"{path} has {META_MEMBER} format {record.get('format_version')!r}; this version"
            f" reads {META_FORMAT_VERSION}"
        )
    missing = [k for k in META_KEYS if k not in record]
    if missing:
        raise BaselineFileError(f"{path}: its {META_MEMBER} lacks {missing}")
    try:
        _check_algo(str(record["algo"]))
        record["task_config"] = TaskConfig.from_dict(record["task_config"])
    except (ValueError, TypeError) as exc:
        raise BaselineFileError(f"{path}: its {META_MEMBER} is invalid: {exc}") from None
    return record


def load_baseline(path: str | Path) -> tuple[Any, dict[str, Any]]:
    """(the SB3 model, on CPU; its :func:`read_baseline_meta` record, whose
    ``task_config`` is a :class:`~facl_nav.envs.task_config.TaskConfig`). Imports SB3."""
    record = read_baseline_meta(path)
    try:
        model = algorithm_class(record["algo"]).load(path, device="cpu")
    except (zipfile.BadZipFile, ValueError, KeyError, RuntimeError) as exc:
        raise BaselineFileError(f"{path} is not a readable {record['algo']} model: {exc}") from None
    return model, record


def record_task(
    path: str | Path,
    algo: str,
    env_id: str,
    env_kwargs: Mapping[str, Any] | None = None,
    rescale_obs: bool | None = None,
) -> dict[str, Any]:
    """Give an SB3 model file saved without its task (``model.save`` directly, or before
    facl-nav recorded it) the task it was trained on, once: ``env_id`` and ``env_kwargs``
    as given to ``gym.make`` in training (``action_type`` defaults to
    :func:`action_type`'s, ``rescale_obs`` to the table's). The model is loaded, its
    spaces checked against that env's, and :data:`META_MEMBER` written into the file.
    Returns the record written."""
    import facl_nav  # noqa: F401  (registers the ids)

    key = _check_algo(algo)
    kwargs = {"action_type": action_type(key, env_id, env_kwargs), **(env_kwargs or {})}
    env = gym.make(env_id, **kwargs)
    try:
        config = env.unwrapped.task_config
        if rescale_obs is None:
            rescale_obs = bool(hyperparameters(key, env_id, kwargs).get("rescale_obs", False))
        wrapped = wrap_observation(env) if rescale_obs else env
        model = algorithm_class(key).load(path, device="cpu")
        if not fits_spaces(model, wrapped.observation_space, wrapped.action_space):
            raise BaselineFileError(
                f"{path} acts on observations {model.observation_space.shape} and actions"
                f" {model.action_space}; {env_id} with {kwargs} has"
                f" {wrapped.observation_space.shape} and {wrapped.action_space}"
            )
    finally:
        env.close()
    record = _meta_record(model, key, env_id, config, rescale_obs)
    _write_meta(Path(path), record)
    return record
