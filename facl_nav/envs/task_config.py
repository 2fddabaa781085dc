"""A task's settings as one validated, frozen, JSON-safe object.

Everything that defines a task (docs/design.md section 4b) lives in a :class:`TaskConfig`: the
behaviour, the version of its reward, the action and observation layout, and the reward
options. The simulated env and the P2OS env both build their task from one, and a saved
FACL model carries one, so that the robot runs the task its policy learned.

    cfg = TaskConfig.make("fused", version=1)             # the version's defaults
    cfg = TaskConfig.make("fused", 1, success_reward=5.0)  # one option changed
    cfg == TaskConfig.from_dict(cfg.to_dict())             # JSON round trip

The defaults of every (behaviour, version) are the one table :data:`VERSION_DEFAULTS`;
version 0 is the paper's reward to the letter. ``TaskConfig(name, version, **options)``
is the same as :meth:`TaskConfig.make`: an option not given takes its version's default.

Adding a field: (1) add it to :class:`TaskConfig` as ``name: type = VERSION_DEFAULT``;
(2) add its value to ``_PAPER`` (the value that gives the behaviour the code had before the
field existed: version 0 must not change, and a model saved before the field existed is
read with this value, see :meth:`TaskConfig.from_dict`); (3) override it in the
``VERSION_DEFAULTS`` entries of version 1 where it differs; (4) check it in
:meth:`TaskConfig._validate`; (5) read it from ``Task.config`` in
:class:`facl_nav.envs.tasks.Task`. Both envs take every field as a keyword
(``**task_options``, through :func:`resolve_task_config`): nothing to add there.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from facl_nav.envs.tasks import ACTION_TYPES, GOAL_RADIUS, GOAL_REWARD_MODES, TASK_NAMES, TASKS

#: Top rotation of a P2-DX (deg/s): its firmware's ROTVELMAX default (P2OS manual).
MAX_ROTATION_LIMIT_DEG_S = 300.0


class TaskConfigError(ValueError):
    """Invalid or conflicting task settings; the message says what is wrong and what is
    allowed."""


class _VersionDefault:
    """The default of a task option: take the value of the task's version."""

    _instance: _VersionDefault | None = None

    def __new__(cls) -> _VersionDefault:
        if cls._instance is None:
            cls._instance = super().__new__(cls)
        return cls._instance

    def __repr__(self) -> str:
        return "VERSION_DEFAULT"

    def __reduce__(self) -> str:
        return "VERSION_DEFAULT"


#: The default of every task option of a constructor: "the value of the task's version".
VERSION_DEFAULT: Any = _VersionDefault()

#: The options of version 0, the paper's reward (section 4 as read in docs/design.md).
_PAPER: dict[str, Any] = {
    "action_type": "continuous",
    "include_raw_sonar": False,
    "goal_radius": GOAL_RADIUS,
    "close_radius": None,  # None: the success radius
    "avoidance_horizon": None,  # None: the paper's rule
    "success_reward": 0.0,
    "collision_reward": 0.0,
    "goal_reward_mode": "paper",
    "avoidance_range": None,  # None: the avoidance term speaks at any distance
    "goal_first": False,
    "idle_reward": 0.0,  # the goal reward's "still" case
    "speed_scaled_alignment": False,
    "min_turn_deg_s": 0.0,  # any rotation counts as turning
    "escape_speed_mm_s": None,  # None: no escape rule
    "max_rotation_deg_s": 20.0,  # the paper's top rotation
    "turn_slowdown": 0.0,  # the frontal law alone sets the translation
}

#: (behaviour, version) -> the default of every option: the single source of truth of what
#: a version is. Version 0 is the paper's reward and never changes; version 1 is the
#: project's reading (docs/design.md section 4b).
VERSION_DEFAULTS: dict[tuple[str, int], dict[str, Any]] = {
    ("goal_seeking", 0): {**_PAPER},
    ("obstacle_avoidance", 0): {**_PAPER},
    ("fused", 0): {**_PAPER},
    ("goal_seeking", 1): {
        **_PAPER,
        "idle_reward": -1.0,  # standing still is not a way to the goal
        "speed_scaled_alignment": True,  # aligned and moving pays Vit / 350: faster is better
    },
    ("obstacle_avoidance", 1): {
        **_PAPER,
        "min_turn_deg_s": 5.0,  # a command nearer 0 than the smallest turn is no turn
        "escape_speed_mm_s": 35.0,  # held by the frontal law: only a turn that opens the front
        "collision_reward": -10.0,  # touching costs
    },
    ("fused", 1): {
        **_PAPER,
        # Each departure is measured alone in benchmarks/RESULTS.md ("v1 ablations").
        "avoidance_range": (0.8, 0.45),  # avoid only near an obstacle (0.8 m ahead, 0.45 m aside)
        "goal_first": True,  # an obstacle beyond a goal ahead is not in the way
        "min_turn_deg_s": 5.0,  # as in avoidance v1: a command nearer 0 is no turn
        "goal_reward_mode": "rotation",  # the fusion does not choose Vit: judge the turn only
        "success_reward": 10.0,  # arriving pays
        "collision_reward": -10.0,  # touching costs
    },
}
#: Version 2 of the fusion: v1's reward on an action the P2-DX can do and a controller
#: needs to pass doors (docs/design.md section 4c; the oracle's screen in
#: benchmarks/RESULTS.md): rotations up to V2_MAX_ROTATION_DEG_S, and a translation that
#: falls with the turn, to a turn on the spot at the top rotation.
V2_MAX_ROTATION_DEG_S = 60.0
VERSION_DEFAULTS[("fused", 2)] = {
    **VERSION_DEFAULTS[("fused", 1)],
    "max_rotation_deg_s": V2_MAX_ROTATION_DEG_S,
    "turn_slowdown": 1.0,
}

#: The task versions that exist.
VERSIONS: tuple[int, ...] = tuple(sorted({v for _, v in VERSION_DEFAULTS}))


@dataclass(frozen=True)
class TaskConfig:
    """The settings of one task, validated at construction (:class:`TaskConfigError`).

    Args:
        name: the behaviour, ``goal_seeking``, ``obstacle_avoidance`` or ``fused``.
        version: the reward version, 0 (the paper's) or 1 (the project's reading); the
            options not given take its defaults (:data:`VERSION_DEFAULTS`).
        action_type: ``continuous`` (a Box) or ``discrete`` (an index).
        include_raw_sonar: append the 8 raw sonar ranges to the observation.
        goal_radius: the success radius (m, > 0).
        close_radius: "close to the goal" of the goal reward (m, > 0); None: ``goal_radius``.
        avoidance_horizon: distance (m, > 0) beyond which the avoidance reward sees both
            sides as clear; None: the paper's rule.
        success_reward: added on the step that reaches the goal (finite).
        collision_reward: added on the step that collides (finite).
        goal_reward_mode: ``paper`` (section 4.1) or ``rotation`` (translation conditions
            dropped, :func:`facl_nav.envs.tasks.rotation_goal_reward`).
        avoidance_range: ``(front_m, side_m)``: the avoidance term speaks (+-1) only while
            the front groups read under ``front_m`` or a side group under ``side_m``, and is
            0 otherwise; None: at any distance (the paper).
        goal_first: the avoidance term is 0 while the goal is ahead and nearer than every
            sonar group (an obstacle beyond the goal is not in the way).
        idle_reward: the goal reward's "still" case (theta * theta_dot = 0 and Vit = 0);
            the paper's 0.
        speed_scaled_alignment: the goal reward's "aligned and moving" case pays
            Vit / 350 mm/s instead of 1.
        min_turn_deg_s: the avoidance term counts a rotation under this (deg/s, >= 0) as
            none; 0: any rotation turns (the paper).
        escape_speed_mm_s: while the frontal law holds the translation at or under this
            (mm/s), the avoidance term pays +1 only for a turn that opens the front (the
            frontal distance grows over the step) and -1 otherwise; None: off (the paper).
        max_rotation_deg_s: the top rotation (deg/s, in (0, 300]) of avoidance and fusion:
            their 5 rotations are this times -1, -1/2, 0, 1/2, 1, and a continuous action
            of 1 is this; the paper's 20. Goal seeking keeps the paper's 7 rotations.
        turn_slowdown: s in [0, 1]; the frontal law's translation is multiplied by
            ``1 - s * |rotation| / max_rotation_deg_s``, so with 1 the robot turns on the
            spot at the top rotation; the paper's 0 (avoidance and fusion only).
    """

    name: str
    version: int = 0
    action_type: str = VERSION_DEFAULT
    include_raw_sonar: bool = VERSION_DEFAULT
    goal_radius: float = VERSION_DEFAULT
    close_radius: float | None = VERSION_DEFAULT
    avoidance_horizon: float | None = VERSION_DEFAULT
    success_reward: float = VERSION_DEFAULT
    collision_reward: float = VERSION_DEFAULT
    goal_reward_mode: str = VERSION_DEFAULT
    avoidance_range: tuple[float, float] | None = VERSION_DEFAULT
    goal_first: bool = VERSION_DEFAULT
    idle_reward: float = VERSION_DEFAULT
    speed_scaled_alignment: bool = VERSION_DEFAULT
    min_turn_deg_s: float = VERSION_DEFAULT
    escape_speed_mm_s: float | None = VERSION_DEFAULT
    max_rotation_deg_s: float = VERSION_DEFAULT
    turn_slowdown: float = VERSION_DEFAULT

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or self.name not in TASK_NAMES:
            raise TaskConfigError(f"unknown task {self.name!r}; allowed: {', '.join(TASK_NAMES)}")
        version = self.version
        if isinstance(version, bool) or not isinstance(version, numbers.Integral):
            raise TaskConfigError(f"version must be an integer in {VERSIONS}, got {version!r}")
        if (self.name, int(version)) not in VERSION_DEFAULTS:
            has = tuple(v for n, v in VERSION_DEFAULTS if n == self.name)
            raise TaskConfigError(f"{self.name} has no version {version}; allowed versions: {has}")
        object.__setattr__(self, "version", int(version))
        defaults = VERSION_DEFAULTS[(self.name, self.version)]
        for key in OPTION_FIELDS:
            if getattr(self, key) is VERSION_DEFAULT:
                object.__setattr__(self, key, defaults[key])
        self._validate()

    def _validate(self) -> None:
        """Check and normalise every option (numbers become floats)."""
        _choice(self, "action_type", ACTION_TYPES)
        _choice(self, "goal_reward_mode", GOAL_REWARD_MODES)
        if not isinstance(self.include_raw_sonar, (bool, np.bool_)):
            raise TaskConfigError(
                f"include_raw_sonar must be True or False, got {self.include_raw_sonar!r}"
            )
        object.__setattr__(self, "include_raw_sonar", bool(self.include_raw_sonar))
        _number(self, "goal_radius", positive=True)
        _number(self, "close_radius", positive=True, none="the success radius")
        _number(self, "avoidance_horizon", positive=True, none="the paper's rule")
        _number(self, "success_reward")
        _number(self, "collision_reward")
        _distance_pair(self, "avoidance_range")
        for key in ("goal_first", "speed_scaled_alignment"):
            value = getattr(self, key)
            if not isinstance(value, (bool, np.bool_)):
                raise TaskConfigError(f"{key} must be True or False, got {value!r}")
            object.__setattr__(self, key, bool(value))
        _number(self, "idle_reward")
        _number(self, "min_turn_deg_s", nonnegative=True)
        _number(self, "escape_speed_mm_s", nonnegative=True, none="off")
        _number(self, "max_rotation_deg_s", positive=True)
        if not self.max_rotation_deg_s <= MAX_ROTATION_LIMIT_DEG_S:
            raise TaskConfigError(
                f"max_rotation_deg_s must be a finite number in (0, {MAX_ROTATION_LIMIT_DEG_S:g}]"
                f" (deg/s, the P2-DX's top rotation), got {self.max_rotation_deg_s}"
            )
        _number(self, "turn_slowdown", nonnegative=True)
        if not self.turn_slowdown <= 1.0:
            raise TaskConfigError(
                f"turn_slowdown must be a finite number in [0, 1], got {self.turn_slowdown}"
            )
        if self.name == "goal_seeking":
            for key in ("max_rotation_deg_s", "turn_slowdown"):
                if getattr(self, key) != _PAPER[key]:
                    raise TaskConfigError(
                        f"{key} applies to obstacle avoidance and fusion, whose translation "
                        f"follows the frontal law; goal seeking chooses its own: allowed "
                        f"{_PAPER[key]!r} (the default), got {getattr(self, key)!r}"
                    )

    # --- constructors --------------------------------------------------------------------
    @classmethod
    def make(cls, name: str, version: int = 0, **options: Any) -> TaskConfig:
        """The config of behaviour ``name`` at ``version``; options not given take that
        version's defaults. An unknown option is a :class:`TaskConfigError` naming it."""
        _check_keys(options, OPTION_FIELDS, "task option")
        return cls(name, version, **options)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], missing: str = "version") -> TaskConfig:
        """The config of a dict of :meth:`to_dict` (or any subset with ``name``).

        Unknown keys are a :class:`TaskConfigError` naming them. An option missing from
        ``data`` takes, with ``missing="version"``, the default of ``data``'s version; with
        ``missing="paper"``, the paper's value (version 0), which is the behaviour before
        that option existed: how a saved model written before an option was added is read.
        ``version`` missing is 0.
        """
        if not isinstance(data, Mapping):
            raise TaskConfigError(f"a task config must be a dict, got {type(data).__name__}")
        if missing not in ("version", "paper"):
            raise ValueError(f"missing must be 'version' or 'paper', got {missing!r}")
        _check_keys(data, FIELDS, "task config key")
        if "name" not in data:
            raise TaskConfigError(f"a task config needs a 'name' ({', '.join(TASK_NAMES)})")
        data = dict(data)
        if missing == "paper":
            data = {**{k: v for k, v in _PAPER.items() if k in OPTION_FIELDS}, **data}
        return cls(**data)

    @classmethod
    def coerce(cls, value: TaskConfig | Mapping[str, Any]) -> TaskConfig:
        """A TaskConfig as is, or one from its dict."""
        if isinstance(value, TaskConfig):
            return value
        if isinstance(value, Mapping):
            return cls.from_dict(value)
        raise TaskConfigError(
            f"task_config must be a TaskConfig or its dict, got {type(value).__name__}"
        )

    # --- views ---------------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """Every field as plain JSON types (str, int, float, bool, None, lists)."""
        return {
            f: list(v) if isinstance(v, tuple) else v
            for f, v in ((f, getattr(self, f)) for f in FIELDS)
        }

    def options(self) -> dict[str, Any]:
        """The option fields (every field but ``name`` and ``version``)."""
        return {f: getattr(self, f) for f in OPTION_FIELDS}

    def replace(self, **changes: Any) -> TaskConfig:
        """A validated copy with some fields changed (the others keep their values, even
        when ``version`` changes)."""
        _check_keys(changes, FIELDS, "task config key")
        return dataclasses.replace(self, **changes)

    def differences(self, other: TaskConfig) -> dict[str, tuple[Any, Any]]:
        """``{field: (self's value, other's value)}`` of the fields that differ."""
        return {
            f: (getattr(self, f), getattr(other, f))
            for f in FIELDS
            if getattr(self, f) != getattr(other, f)
        }

    def is_default(self) -> bool:
        """Whether every option has its version's default."""
        return self.options() == VERSION_DEFAULTS[(self.name, self.version)]

    @property
    def uses_goal(self) -> bool:
        """Whether the task has a goal (goal seeking, fusion)."""
        return TASKS[self.name].uses_goal

    @property
    def label(self) -> str:
        """A short description, e.g. ``fused v1 (success_reward=5.0)``: the name, the
        version and the options that differ from the version's defaults."""
        defaults = VERSION_DEFAULTS[(self.name, self.version)]
        changed = [f"{k}={v!r}" for k, v in self.options().items() if defaults[k] != v]
        return f"{self.name} v{self.version}" + (f" ({', '.join(changed)})" if changed else "")


#: Every field of a config, in order, and the option fields (all but name and version).
FIELDS: tuple[str, ...] = tuple(f.name for f in dataclasses.fields(TaskConfig))
OPTION_FIELDS: tuple[str, ...] = FIELDS[2:]
assert all(set(d) == set(OPTION_FIELDS) for d in VERSION_DEFAULTS.values()), (
    "every VERSION_DEFAULTS entry must give every option"
)


def _check_keys(data: Mapping[str, Any], allowed: tuple[str, ...], what: str) -> None:
    unknown = sorted(set(data) - set(allowed))
    if unknown:
        raise TaskConfigError(f"unknown {what}s {unknown}; allowed: {', '.join(allowed)}")


def _choice(cfg: TaskConfig, key: str, allowed: tuple[str, ...]) -> None:
    value = getattr(cfg, key)
    if not isinstance(value, str) or value not in allowed:
        raise TaskConfigError(f"{key} must be one of {allowed}, got {value!r}")


def _number(
    cfg: TaskConfig,
    key: str,
    positive: bool = False,
    none: str | None = None,
    nonnegative: bool = False,
) -> None:
    value = getattr(cfg, key)
    if value is None and none is not None:
        return
    allowed = "a finite number" + (" > 0 (m)" if positive else " >= 0" if nonnegative else "")
    if none is not None:
        allowed += f" or None ({none})"
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise TaskConfigError(f"{key} must be {allowed}, got {value!r}")
    value = float(value)
    if not math.isfinite(value) or (positive and not value > 0) or (nonnegative and value < 0):
        raise TaskConfigError(f"{key} must be {allowed}, got {value}")
    object.__setattr__(cfg, key, value)


def _distance_pair(cfg: TaskConfig, key: str) -> None:
    value = getattr(cfg, key)
    if value is None:
        return
    allowed = "None or two finite distances > 0 (front m, side m)"
    if not isinstance(value, (tuple, list, np.ndarray)):
        raise TaskConfigError(f"{key} must be {allowed}, got {value!r}")
    if any(isinstance(v, bool) or not isinstance(v, numbers.Real) for v in value):
        raise TaskConfigError(f"{key} must be {allowed}, got {value!r}")
    pair = tuple(float(v) for v in value)
    if len(pair) != 2 or not all(math.isfinite(v) and v > 0 for v in pair):
        raise TaskConfigError(f"{key} must be {allowed}, got {value!r}")
    object.__setattr__(cfg, key, pair)


def resolve_task_config(
    task_config: TaskConfig | Mapping[str, Any] | None = None, **given: Any
) -> TaskConfig:
    """The config of an env's keyword arguments.

    ``given`` holds ``task`` (the behaviour), ``version`` and any option; a value that is
    :data:`VERSION_DEFAULT` counts as not given. Without ``task_config`` the result is
    ``TaskConfig.make(task or "fused", version or 0, **options)``. With one (a TaskConfig
    or its dict), every given argument must agree with it: a conflict is a
    :class:`TaskConfigError` naming each argument, its value and the config's.
    """
    given = {k: v for k, v in given.items() if v is not VERSION_DEFAULT}
    if "task" in given:
        given["name"] = given.pop("task")
    if task_config is None:
        name = given.pop("name", "fused")
        return TaskConfig.make(name, given.pop("version", 0), **given)
    config = TaskConfig.coerce(task_config)
    if not given:
        return config
    asked = config.replace(**given)  # validates and normalises the given values
    conflicts = config.differences(asked)
    if conflicts:
        parts = ", ".join(
            f"{'task' if k == 'name' else k}={b!r} (task_config has {a!r})"
            for k, (a, b) in conflicts.items()
        )
        raise TaskConfigError(f"arguments conflict with task_config {config.label}: {parts}")
    return config
