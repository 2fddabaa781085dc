"""Stable-Baselines3's callback protocol for :meth:`FACL.learn`, without importing SB3.

``FACL.learn(callback=...)`` takes what SB3's ``learn`` takes, and calls it as SB3's
off-policy algorithms (DQN, SAC, TD3) do:

- an SB3 ``BaseCallback`` (``CheckpointCallback``, ``EvalCallback``,
  ``StopTrainingOnMaxEpisodes``, your own subclass, ...), or any object with its methods;
- a list of them, or SB3's ``CallbackList``: every callback's ``on_step`` is called, and
  training stops when any returned False;
- a function ``callback(locals_, globals_)``, the old form: returning ``False`` stops
  training, anything else (``None`` included) goes on. (SB3's ``ConvertCallback`` stops
  on ``None`` too; FACL keeps the rule it always had.)

The calls, in order:

1. ``init_callback(model)`` at the start of every ``learn``, after the env's reset;
2. ``on_training_start(locals_, globals_)``, ``locals_`` holding ``self``,
   ``total_timesteps`` (the value of ``model.num_timesteps`` at which ``learn`` ends, as
   SB3 passes it), ``callback``, ``log_interval``, ``tb_log_name``,
   ``reset_num_timesteps`` and ``progress_bar``;
3. ``on_rollout_start()`` at the start of every episode (FACL learns online: an episode is
   its rollout);
4. after every env step, ``update_locals(locals_)`` with the keys of :data:`STEP_LOCALS`,
   then ``on_step()``; ``model.num_timesteps`` already counts the step. ``on_step``
   returning False ends ``learn`` after this step, without ``on_rollout_end``, as in SB3;
5. ``on_rollout_end()`` at the end of every episode, and when ``learn`` ends mid-episode;
6. ``on_training_end()`` when ``learn`` ends (not when an exception leaves it).

The model that callbacks see is the :class:`~facl_nav.agents.facl.FACL` agent: it has
SB3's ``num_timesteps``, ``logger``, ``verbose``, ``get_env()`` (a one-env
``DummyVecEnv`` over the agent's env, so ``training_env.num_envs`` is 1),
``get_vec_normalize_env()`` (None), ``predict``, ``save``, ``dump_logs()``,
``ep_info_buffer`` and ``ep_success_buffer``.

What FACL writes where SB3 would:

- ``CheckpointCallback`` asks for ``<save_path>/<prefix>_<N>_steps.zip``; ``FACL.save``
  writes ``<prefix>_<N>_steps.zip.npz`` (a FACL model is always an ``.npz`` file), and
  ``FACL.load`` takes either name.
- ``EvalCallback(best_model_save_path=d)`` saves ``d/best_model.npz``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

#: The keys of the ``locals_`` dict at each step. SB3's, batched as over one env:
#: ``new_obs`` (1, obs_dim) the observation the step returned (at an episode's end, its
#: last one: FACL resets the env after the callback), ``rewards`` (1,), ``dones`` (1,)
#: bool (terminated or truncated), ``infos`` [info], ``actions`` (1, act_dim) the action
#: executed; and unbatched: ``obs``, ``reward``, ``terminated``, ``truncated``, ``info``,
#: ``action`` (the next action to execute, None when the episode ended), with ``self``
#: (the agent), ``env`` (the Gymnasium env), ``callback``, ``total_timesteps`` and
#: ``log_interval``.
STEP_LOCALS = (
    "self",
    "env",
    "callback",
    "total_timesteps",
    "log_interval",
    "new_obs",
    "rewards",
    "dones",
    "infos",
    "actions",
    "obs",
    "reward",
    "terminated",
    "truncated",
    "info",
    "action",
)

#: The methods SB3 calls on a callback object.
_PROTOCOL = (
    "init_callback",
    "on_training_start",
    "on_rollout_start",
    "update_locals",
    "on_step",
    "on_rollout_end",
    "on_training_end",
)


def is_callback_object(obj: Any) -> bool:
    """Does ``obj`` have the methods of SB3's ``BaseCallback`` (:data:`_PROTOCOL`)?"""
    return all(callable(getattr(obj, name, None)) for name in _PROTOCOL)


class FunctionCallback:
    """The old callable form ``fn(locals_, globals_)`` as a callback object: ``on_step``
    calls it, and stops training only when it returns ``False``."""

    def __init__(self, fn: Callable[[dict[str, Any], dict[str, Any]], Any]) -> None:
        self.fn = fn
        self.n_calls = 0
        self.num_timesteps = 0
        self.locals: dict[str, Any] = {}
        self.globals: dict[str, Any] = {}
        self.model: Any = None
        self.parent: Any = None

    def init_callback(self, model: Any) -> None:
        self.model = model

    def on_training_start(self, locals_: dict[str, Any], globals_: dict[str, Any]) -> None:
        self.locals, self.globals = locals_, globals_
        self.num_timesteps = self.model.num_timesteps

    def on_rollout_start(self) -> None:
        """Nothing to do at an episode's start."""

    def update_locals(self, locals_: dict[str, Any]) -> None:
        self.locals.update(locals_)

    def on_step(self) -> bool:
        self.n_calls += 1
        self.num_timesteps = self.model.num_timesteps
        return self.fn(self.locals, self.globals) is not False

    def on_rollout_end(self) -> None:
        """Nothing to do at an episode's end."""

    def on_training_end(self) -> None:
        """Nothing to do at the end of training."""


class CallbackGroup:
    """Callbacks called in order, with SB3's ``CallbackList`` semantics: every
    ``on_step`` runs, and the group returns False if any of them did."""

    def __init__(self, callbacks: Sequence[Any]) -> None:
        self.callbacks = list(callbacks)
        self.parent: Any = None

    def init_callback(self, model: Any) -> None:
        for cb in self.callbacks:
            cb.init_callback(model)

    def on_training_start(self, locals_: dict[str, Any], globals_: dict[str, Any]) -> None:
        for cb in self.callbacks:
            cb.on_training_start(locals_, globals_)

    def on_rollout_start(self) -> None:
        for cb in self.callbacks:
            cb.on_rollout_start()

    def update_locals(self, locals_: dict[str, Any]) -> None:
        for cb in self.callbacks:
            cb.update_locals(locals_)

    def on_step(self) -> bool:
        go_on = True
        for cb in self.callbacks:
            go_on = bool(cb.on_step()) and go_on
        return go_on

    def on_rollout_end(self) -> None:
        for cb in self.callbacks:
            cb.on_rollout_end()

    def on_training_end(self) -> None:
        for cb in self.callbacks:
            cb.on_training_end()


def as_callback(callback: Any) -> Any:
    """The callback object for ``learn(callback=...)``: None stays None; a callback object
    (SB3's ``BaseCallback`` or the like) is used as it is; a list or tuple becomes a
    :class:`CallbackGroup` of its converted items; a function becomes a
    :class:`FunctionCallback`. Anything else is a TypeError."""
    if callback is None:
        return None
    if is_callback_object(callback):
        return callback
    if isinstance(callback, (list, tuple)):
        return CallbackGroup([_item(cb) for cb in callback])
    if callable(callback):
        return FunctionCallback(callback)
    raise TypeError(
        "callback must be an SB3 BaseCallback, a list of them, or a function"
        f" callback(locals_, globals_); got {type(callback).__name__}"
    )


def _item(callback: Any) -> Any:
    converted = as_callback(callback)
    if converted is None:
        raise TypeError("a callback list cannot hold None")
    return converted


def single_vec_env(env: Any) -> Any:
    """A one-env SB3 ``DummyVecEnv`` over ``env`` itself (not a copy: stepping it steps the
    agent's env), for what SB3's callbacks read (``training_env.num_envs``, the env type
    ``EvalCallback`` compares); None if SB3 is not installed."""
    try:
        from stable_baselines3.common.vec_env import DummyVecEnv
    except ImportError:
        return None
    return DummyVecEnv([lambda: env])


def step_locals(
    agent: Any,
    env: Any,
    callback: Any,
    total_timesteps: int,
    log_interval: int | None,
    executed: np.ndarray,
    obs: Any,
    reward: float,
    terminated: bool,
    truncated: bool,
    info: dict[str, Any],
    action: np.ndarray | None,
) -> dict[str, Any]:
    """The ``locals_`` of one step (:data:`STEP_LOCALS`). At an episode's end ``infos[0]``
    is a copy of ``info`` with SB3's VecEnv keys ``terminal_observation`` (the last
    observation) and ``TimeLimit.truncated`` (truncated and not terminated)."""
    done = bool(terminated or truncated)
    item = info
    if done:
        item = {
            **info,
            "terminal_observation": obs,
            "TimeLimit.truncated": bool(truncated and not terminated),
        }
    return {
        "self": agent,
        "env": env,
        "callback": callback,
        "total_timesteps": total_timesteps,
        "log_interval": log_interval,
        "new_obs": np.asarray(obs)[None],
        "rewards": np.array([reward], dtype=np.float32),
        "dones": np.array([done]),
        "infos": [item],
        "actions": np.asarray(executed)[None],
        "obs": obs,
        "reward": reward,
        "terminated": terminated,
        "truncated": truncated,
        "info": info,
        "action": action,
    }
