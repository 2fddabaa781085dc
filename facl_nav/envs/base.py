"""The one Gymnasium loop of a task on a body (DESIGN.md section 1).

:class:`TaskEnv` owns the task (built from a :class:`~facl_nav.envs.task_config.TaskConfig`),
``reset``, ``step``, the ``info`` dict and the episode bookkeeping; a body subclass says
only how an episode starts, how a command is executed and what happens on termination or
on an error:

- :meth:`TaskEnv._start_episode` ``(options) -> (Reading, goal)``: put the body at the start
  of an episode (``options`` are the checked ``reset`` options) and read it;
- :meth:`TaskEnv._execute` ``(command) -> (executed Command, Reading)``: run the command
  for one control period; the executed command (clamped, say) is the one the reward judges;
- :meth:`TaskEnv._on_terminated` ``()``: the episode ended on a collision or the goal;
- :meth:`TaskEnv._on_error` ``()``: an exception is leaving ``reset`` or ``step``.

Subclasses: :class:`facl_nav.envs.nav_env.NavEnv` (the simulated pymunk P2-DX) and
:class:`facl_nav.p2os.env.P2OSEnv` (a robot over P2OS).
"""

from __future__ import annotations

import abc
from collections.abc import Mapping
from typing import Any

import gymnasium as gym
import numpy as np

from facl_nav.envs.task_config import TaskConfig, resolve_task_config
from facl_nav.envs.tasks import Command, Reading, make_task, reset_options

_STILL = Command(0.0, 0.0)


class TaskEnv(gym.Env, abc.ABC):
    """A task on a body: the shared ``reset``/``step`` of every facl-nav env.

    Attributes:
        task: the :class:`~facl_nav.envs.tasks.Task` (observation, reward, termination).
        task_config: its :class:`~facl_nav.envs.task_config.TaskConfig`.
        goal: the episode's goal (x m, y m), or None for obstacle avoidance.
        path: the (x, y) positions of the episode, one per reset and step (m).
        episode_steps: steps since the last reset.
        episode_return: the undiscounted sum of the episode's rewards.
    """

    #: The keys ``reset(options=...)`` accepts.
    reset_option_keys: tuple[str, ...] = ()

    def __init__(
        self, task_config: TaskConfig | Mapping[str, Any] | None = None, **given: Any
    ) -> None:
        """The task of ``task_config`` and the task arguments ``given`` (``task``,
        ``version``, any option), merged and checked by
        :func:`~facl_nav.envs.task_config.resolve_task_config`."""
        self.task = make_task(resolve_task_config(task_config, **given))
        self.observation_space = self.task.observation_space
        self.action_space = self.task.action_space
        self.goal: np.ndarray | None = None
        self.path: list[tuple[float, float]] = []
        self.episode_steps = 0
        self.episode_return = 0.0
        self._reading: Reading | None = None
        self._command = _STILL

    @property
    def task_config(self) -> TaskConfig:
        """The settings of this env's task."""
        return self.task.config

    # --- body hooks ------------------------------------------------------------------------
    @abc.abstractmethod
    def _start_episode(self, options: dict[str, Any]) -> tuple[Reading, np.ndarray | None]:
        """Start an episode; returns the first reading and the goal (None: no goal)."""

    @abc.abstractmethod
    def _execute(self, command: Command) -> tuple[Command, Reading]:
        """Run ``command`` for one control period; returns the command as executed and
        the reading at the end of the period."""

    def _on_terminated(self) -> None:
        """Called when a step terminates the episode (collision or goal)."""

    def _on_error(self) -> None:
        """Called when an exception is about to leave ``reset`` or ``step``."""

    # --- gym API ---------------------------------------------------------------------------
    def reset(
        self, *, seed: int | None = None, options: Mapping[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        try:
            reading, goal = self._start_episode(reset_options(options, self.reset_option_keys))
            obs = self.task.reset(reading, goal)
            info = self.task.info(reading, _STILL, False, {})
        except BaseException:
            self._on_error()
            raise
        self.goal, self._reading, self._command = goal, reading, _STILL
        self.path = [(reading.pose[0], reading.pose[1])]
        self.episode_steps, self.episode_return = 0, 0.0
        if self.render_mode == "human":
            self.render()
        return obs, info

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        if self._reading is None:
            raise RuntimeError("call reset() before step()")
        try:
            command, reading = self._execute(self.task.decode_action(action))
            result = self.task.step(reading, command)
            if result.terminated:
                self._on_terminated()
        except BaseException:
            self._on_error()
            raise
        self._reading, self._command = reading, command
        self.path.append((reading.pose[0], reading.pose[1]))
        self.episode_steps += 1
        self.episode_return += result.reward
        info = self.task.info(reading, command, result.is_success, result.reward_terms)
        if self.render_mode == "human":
            self.render()
        return result.observation, result.reward, result.terminated, False, info
