"""The Gymnasium env of the paper's behaviours on a physical Pioneer (or the emulator), over P2OS.

## Description
The same tasks as the simulated envs (:mod:`facl_nav.envs.tasks`: observations, rewards,
termination, line for line) and the same loop (:class:`facl_nav.envs.base.TaskEnv`); only
the body differs: readings come from the robot's SIPs and actions go out as VEL (mm/s) and
RVEL (deg/s) commands.

    env = gymnasium.make("facl_nav/P2OS-v0", task="goal_seeking",
                         port="socket://127.0.0.1:8101", goal=(2.0, 0.0))

``port`` is a pyserial URL: a device path (``/dev/ttyUSB0``) for a real robot,
``socket://host:port`` for the emulator (``facl-nav p2os-sim``) or MobileSim.

## Task settings
The same as the simulated env's (see :mod:`facl_nav.envs.nav_env`): ``task`` is one of
``goal_seeking``, ``obstacle_avoidance``, ``fused``; ``version`` 0 (the paper's rewards,
default), 1 (the project's reading) or, for ``fused``, 2 (v1 on the faster action); the
options ``action_type`` (``continuous`` or ``discrete``), ``include_raw_sonar``,
``goal_radius``, ``close_radius``, ``avoidance_horizon``, ``success_reward``,
``collision_reward``, ``goal_reward_mode``, ``avoidance_range``, ``goal_first``,
``idle_reward``, ``speed_scaled_alignment``, ``min_turn_deg_s``, ``escape_speed_mm_s``,
``max_rotation_deg_s`` and ``turn_slowdown`` take the version's defaults when not given.
Or ``task_config=`` a :class:`~facl_nav.envs.task_config.TaskConfig` (or its dict), such as
the one a saved model carries (``facl-nav run`` passes it); an option given beside it must
agree with it.
``env.unwrapped.task_config`` is the config in use. :func:`task_config_of` reads it from a
model file, FACL or Stable-Baselines3 alike:

    from facl_nav.p2os.env import task_config_of
    env = gymnasium.make("facl_nav/P2OS-v0", task_config=task_config_of("runs/ppo/model.zip"),
                         port="socket://127.0.0.1:8101", goal=(2.0, 0.0))

An SB3 model trained by ``facl-nav train`` saw its observations rescaled to [-1, 1]
(``facl_nav.json``'s ``rescale_obs``): wrap the env in
:func:`facl_nav.agents.baselines.wrap_observation` before ``model.predict``, as
``facl-nav run`` does.

## Spaces
Those of the task (see :class:`facl_nav.envs.nav_env.NavEnv`).

## Frames
The goal ``(x, y)`` (m) is in the odometry frame that :meth:`reset` zeroes with SETO: the
robot's pose at reset is the origin, x forward, y to its left. ``reset(options={"goal":
(x, y)})`` changes it for one episode.

## Steps
Each step sends the decoded command, clamped to the safe limits of
:mod:`facl_nav.envs.pioneer` (``max_trans_mm_s``, ``max_rot_deg_s``), then waits for the
next SIP at least half a cycle after the previous step's: steps follow the robot's 100 ms
SIP cycle. The reward and ``info["command"]`` judge the command as sent (after the clamp).
Sonar readings are the last of each sonar (a SIP carries only those fired since
the previous one), clipped to [0.1, 5] m. A pressed bumper or a stalled wheel is a collision.
When an episode terminates the robot is halted (STOP, VEL 0, RVEL 0).

## info
As the simulated env: ``pose``, ``sonar``, ``command`` (rotation deg/s, translation mm/s,
as sent), ``collision``, ``is_success``, ``distance_to_goal`` (m), ``reward_terms``.

## Safety
The robot is connected at the first reset. :meth:`close`, any exception in ``reset`` or
``step`` (an invalid action or reset option included: the env is then closed and a new
one must be made), and SIGINT, SIGTERM, SIGHUP or SIGQUIT stop it (STOP, VEL 0, RVEL 0),
disable its motors (ENABLE 0) and close the connection (CLOSE), once: closing twice, or a
second signal during the stop, is harmless. ``env.unwrapped.link.stop_report`` says
whether that stop was delivered (see :class:`~facl_nav.p2os.link.StopReport`). See
:mod:`facl_nav.p2os.link` and :mod:`facl_nav.p2os.interrupts`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from facl_nav.envs import pioneer
from facl_nav.envs.base import TaskEnv
from facl_nav.envs.task_config import VERSION_DEFAULT, TaskConfig
from facl_nav.envs.tasks import Command, Reading
from facl_nav.p2os.link import LinkState, P2OSLink
from facl_nav.p2os.params import ParamsOverride
from facl_nav.p2os.protocol import DEFAULT_BAUD

_RESET_OPTIONS = ("goal",)


def _goal_tuple(goal: Any) -> tuple[float, float]:
    try:
        x, y = (float(v) for v in goal)
    except (TypeError, ValueError):
        raise ValueError(f"goal must be two numbers (x m, y m), got {goal!r}") from None
    if not (np.isfinite(x) and np.isfinite(y)):
        raise ValueError(f"goal must be finite, got {goal!r}")
    return x, y


def task_config_of(path: str | Path) -> TaskConfig:
    """The task a model file learned, for ``task_config=``: a FACL ``.npz``'s header
    ``task_config`` (:meth:`facl_nav.agents.facl.FACL.load`), or an SB3 ``.zip``'s
    ``facl_nav.json`` (:func:`facl_nav.agents.baselines.read_baseline_meta`, which needs no
    SB3), told apart by content. A file that is neither, or an SB3 model saved without its
    task, is a ``ValueError`` (``FACLFileError``, ``BaselineFileError``) saying why."""
    from facl_nav.agents.baselines import model_kind, read_baseline_meta

    if model_kind(path) == "sb3":
        return read_baseline_meta(path)["task_config"]
    from facl_nav.agents.facl import FACL

    return FACL.load(path).task_config


class P2OSEnv(TaskEnv):
    """A paper behaviour on a P2OS robot; see the module docstring.

    Args:
        task: ``goal_seeking``, ``obstacle_avoidance`` or ``fused`` (default ``fused``).
        port: the robot's pyserial URL (device path or ``socket://host:port``).
        goal: (x m, y m) in the odometry frame of each episode; required by the goal tasks
            (here or in ``reset(options={"goal": ...})``).
        action_type: ``continuous`` or ``discrete``.
        baud: serial speed (bits/s) for a device path.
        robot_params: override of the conversion factors (see ``params.params_for``).
        max_trans_mm_s, max_rot_deg_s: velocity clamp (mm/s, deg/s).
        link_kwargs: further :class:`~facl_nav.p2os.link.P2OSLink` arguments.
        render_mode: must be None (watch the robot).
        version: the task's reward version, 0 (the paper's) or 1 (the project's reading).
        **task_options: any other field of :class:`~facl_nav.envs.task_config.TaskConfig`
            (``include_raw_sonar``, ``goal_radius``, the reward options), as in the
            simulated env.
        task_config: a :class:`~facl_nav.envs.task_config.TaskConfig` or its dict (a saved
            model's :attr:`~facl_nav.agents.facl.FACL.task_config`), instead of the task
            arguments; a task argument given beside it must agree with it (else
            :class:`~facl_nav.envs.task_config.TaskConfigError`).

    The task arguments not given take the defaults of ``version``
    (:data:`facl_nav.envs.task_config.VERSION_DEFAULTS`).
    """

    metadata = {"render_modes": [], "render_fps": int(round(1 / pioneer.CONTROL_PERIOD))}
    reset_option_keys = _RESET_OPTIONS

    def __init__(
        self,
        task: str = VERSION_DEFAULT,
        port: str | None = None,
        goal: Sequence[float] | None = None,
        action_type: str = VERSION_DEFAULT,
        baud: int = DEFAULT_BAUD,
        robot_params: ParamsOverride = None,
        max_trans_mm_s: float = pioneer.MAX_TRANS_VEL_MM_S,
        max_rot_deg_s: float = pioneer.MAX_ROT_VEL_DEG_S,
        link_kwargs: Mapping[str, Any] | None = None,
        render_mode: str | None = None,
        *,
        version: int = VERSION_DEFAULT,
        task_config: TaskConfig | Mapping[str, Any] | None = None,
        **task_options: Any,
    ) -> None:
        if render_mode is not None:
            raise ValueError("the P2OS env has no render modes: watch the robot")
        if not isinstance(port, str) or not port:
            raise ValueError(
                "port is required: a device path such as /dev/ttyUSB0 or a URL such as "
                "socket://127.0.0.1:8101"
            )
        super().__init__(
            task_config, task=task, version=version, action_type=action_type, **task_options
        )
        self.render_mode = None
        self.port = port
        self.default_goal = None if goal is None else _goal_tuple(goal)
        self.link = P2OSLink(
            port,
            baud=baud,
            params=robot_params,
            max_trans_mm_s=max_trans_mm_s,
            max_rot_deg_s=max_rot_deg_s,
            **dict(link_kwargs or {}),
        )
        self._state: LinkState | None = None
        self._closed = False

    # ------------------------------------------------------------------ body hooks

    @staticmethod
    def _reading_of(state: LinkState) -> Reading:
        return Reading(
            sonar=np.array(state.sonar, dtype=np.float64),
            pose=np.array(state.pose, dtype=np.float64),
            collision=bool(state.collision),
        )

    def _next_state(self) -> LinkState:
        """The first SIP after the command that is at least half a cycle newer than the last."""
        assert self._state is not None
        state = self.link.wait_sip(after=self._state.seq)
        while state.stamp < self._state.stamp + 0.5 * pioneer.CONTROL_PERIOD:
            state = self.link.wait_sip(after=state.seq)
        return state

    def _start_episode(self, options: dict[str, Any]) -> tuple[Reading, np.ndarray | None]:
        """Check the goal, connect (first reset), halt, zero the odometry, read."""
        goal = _goal_tuple(options["goal"]) if "goal" in options else self.default_goal
        if goal is None and self.task.uses_goal:
            raise ValueError(
                f"the {self.task.name} task needs a goal: pass goal=(x, y) to make() or "
                "reset(options={'goal': (x, y)})"
            )
        if self._closed:
            raise RuntimeError("this P2OS env was closed; make a new one")
        if not self.link.is_open:
            self.link.open()
        self.link.halt()
        self._state = self.link.reset_odometry()
        return self._reading_of(self._state), (
            None if goal is None else np.array(goal, dtype=np.float64)
        )

    def _execute(self, command: Command) -> tuple[Command, Reading]:
        """Send the command clamped to the safe limits, wait for the next SIP; the reward
        judges the command as sent."""
        trans, rot = self.link.set_velocity(command.trans_mm_s, command.rot_deg_s)
        self._state = self._next_state()
        return Command(float(rot), float(trans)), self._reading_of(self._state)

    def _on_terminated(self) -> None:
        """Halt the robot (STOP, VEL 0, RVEL 0)."""
        self.link.halt()

    def _on_error(self) -> None:
        """Stop, disable the motors and close the link before the exception leaves."""
        self.close()

    # ------------------------------------------------------------------ gym API

    def close(self) -> None:
        """Stop the robot, disable its motors and close the connection (idempotent)."""
        self._closed = True
        self.link.close(reason="env close")
