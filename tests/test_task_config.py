"""TaskConfig: validation, version defaults, the dict round trip, conflicts, the Task it builds."""

from __future__ import annotations

import json
import pickle

import numpy as np
import pytest

from facl_nav.envs.task_config import (
    FIELDS,
    OPTION_FIELDS,
    VERSION_DEFAULT,
    VERSION_DEFAULTS,
    VERSIONS,
    TaskConfig,
    TaskConfigError,
    resolve_task_config,
)
from facl_nav.envs.tasks import (
    GOAL_RADIUS,
    TASK_NAMES,
    Command,
    FusedNavigation,
    Reading,
    Task,
    make_task,
)

#: The options a Task took before TaskConfig existed, at the paper's values; fields added
#: since must keep version 0 as it was, which these tests cannot know.
PAPER = {
    "action_type": "continuous",
    "include_raw_sonar": False,
    "goal_radius": GOAL_RADIUS,
    "close_radius": None,
    "avoidance_horizon": None,
    "success_reward": 0.0,
    "collision_reward": 0.0,
    "goal_reward_mode": "paper",
}


def test_fields_are_the_task_options_plus_name_and_version() -> None:
    import inspect

    assert FIELDS[:2] == ("name", "version")
    # the keyword options a Task took before the config existed, and any added since
    assert set(PAPER) <= set(OPTION_FIELDS) and "name" not in OPTION_FIELDS
    assert VERSIONS == (0, 1, 2)
    # versions 0 and 1 of every behaviour; version 2 of the fusion only (its faster action)
    assert set(VERSION_DEFAULTS) == {(n, v) for n in TASK_NAMES for v in (0, 1)} | {("fused", 2)}
    assert "config" in inspect.signature(Task.__init__).parameters


@pytest.mark.parametrize("name", TASK_NAMES)
def test_version_0_is_the_paper(name: str) -> None:
    cfg = TaskConfig.make(name)
    assert cfg.version == 0 and cfg.is_default()
    assert {k: v for k, v in cfg.options().items() if k in PAPER} == PAPER
    assert TaskConfig(name) == cfg == TaskConfig.make(name, version=0)
    assert cfg.options() == VERSION_DEFAULTS[(name, 0)]


def test_version_1_defaults_come_from_the_table() -> None:
    for name in TASK_NAMES:
        v1 = TaskConfig.make(name, 1)
        assert v1.options() == VERSION_DEFAULTS[(name, 1)] and v1.is_default()
        assert TaskConfig(name, 1) == v1  # the positional constructor applies them too
        assert v1.options() != TaskConfig.make(name, 0).options()
        assert v1.differences(TaskConfig.make(name, 0))["version"] == (1, 0)
    # v1 may change rewards only: the observation and action layout stay the paper's
    for name in TASK_NAMES:
        v0, v1 = make_task(name), make_task(name, version=1)
        assert v0.observation_space == v1.observation_space
        assert v0.action_space == v1.action_space
        assert v0.goal_radius == v1.goal_radius


def test_options_given_override_the_version_defaults() -> None:
    v1 = VERSION_DEFAULTS[("fused", 1)]
    cfg = TaskConfig.make("fused", 1, success_reward=123, avoidance_horizon=None)
    assert cfg.success_reward == 123.0 and isinstance(cfg.success_reward, float)
    assert cfg.avoidance_horizon is None  # None is a value, not "the default"
    assert cfg.collision_reward == v1["collision_reward"] and not cfg.is_default()
    expected = ["success_reward=123.0"]
    if v1["avoidance_horizon"] is not None:
        expected.insert(0, "avoidance_horizon=None")
    assert cfg.label == f"fused v1 ({', '.join(expected)})"
    assert TaskConfig.make("fused", 1, success_reward=VERSION_DEFAULT).is_default()


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"name": "dance"}, r"unknown task 'dance'; allowed: goal_seeking, obstacle_avoidance"),
        ({"version": 3}, r"fused has no version 3; allowed versions: \(0, 1, 2\)"),
        (
            {"name": "goal_seeking", "version": 2},
            r"goal_seeking has no version 2; allowed versions: \(0, 1\)",
        ),
        ({"version": "1"}, r"version must be an integer in \(0, 1, 2\), got '1'"),
        ({"version": True}, "version must be an integer"),
        ({"action_type": "joystick"}, r"action_type must be one of \('continuous', 'discrete'\)"),
        ({"goal_reward_mode": "shaped"}, r"goal_reward_mode must be one of \('paper', 'rotation'"),
        ({"include_raw_sonar": 1}, "include_raw_sonar must be True or False, got 1"),
        ({"goal_radius": 0.0}, r"goal_radius must be a finite number > 0 \(m\), got 0.0"),
        ({"goal_radius": None}, "goal_radius must be a finite number > 0"),
        ({"close_radius": -1}, r"close_radius must be .* or None \(the success radius\)"),
        ({"avoidance_horizon": float("inf")}, r"avoidance_horizon must be .*None \(the paper"),
        ({"success_reward": float("nan")}, "success_reward must be a finite number, got nan"),
        ({"collision_reward": "-10"}, "collision_reward must be a finite number, got '-10'"),
        ({"collision_reward": True}, "collision_reward must be a finite number, got True"),
        ({"speed": 3}, r"unknown task options \['speed'\]; allowed: action_type, "),
    ],
)
def test_validation_says_what_is_wrong_and_what_is_allowed(kwargs: dict, match: str) -> None:
    kwargs = {"name": "fused", **kwargs}
    with pytest.raises(TaskConfigError, match=match):
        TaskConfig.make(kwargs.pop("name"), **kwargs)


def test_errors_are_value_errors_and_the_config_is_frozen() -> None:
    assert issubclass(TaskConfigError, ValueError)
    cfg = TaskConfig.make("fused")
    with pytest.raises(AttributeError):
        cfg.success_reward = 1.0  # type: ignore[misc]
    with pytest.raises(TaskConfigError, match="success_reward"):
        cfg.replace(success_reward=float("nan"))  # replace validates too
    assert cfg.replace(version=1).options() == cfg.options()  # replace keeps the values


@pytest.mark.parametrize(("name", "version"), sorted(VERSION_DEFAULTS))
def test_dict_round_trip_is_json_safe(name: str, version: int) -> None:
    cfg = TaskConfig.make(name, version, include_raw_sonar=True, close_radius=0.5)
    data = cfg.to_dict()
    assert list(data) == list(FIELDS)
    text = json.dumps(data, allow_nan=False)
    assert TaskConfig.from_dict(json.loads(text)) == cfg
    assert hash(TaskConfig.from_dict(data)) == hash(cfg)
    assert pickle.loads(pickle.dumps(cfg)) == cfg
    assert pickle.loads(pickle.dumps(VERSION_DEFAULT)) is VERSION_DEFAULT


def test_from_dict_refuses_unknown_keys_and_fills_missing_ones() -> None:
    with pytest.raises(TaskConfigError, match=r"unknown task config keys \['colour', 'speed'\]"):
        TaskConfig.from_dict({"name": "fused", "speed": 1, "colour": "red"})
    with pytest.raises(TaskConfigError, match="needs a 'name'"):
        TaskConfig.from_dict({"version": 1})
    with pytest.raises(TaskConfigError, match="must be a dict"):
        TaskConfig.from_dict(["fused"])  # type: ignore[arg-type]
    assert TaskConfig.from_dict({"name": "fused", "version": 1}) == TaskConfig.make("fused", 1)
    # an option missing from a saved dict (written before the option existed): paper value
    saved = TaskConfig.make("fused", 1, avoidance_horizon=0.75, success_reward=3.0).to_dict()
    del saved["avoidance_horizon"]
    v1 = VERSION_DEFAULTS[("fused", 1)]
    assert TaskConfig.from_dict(saved).avoidance_horizon == v1["avoidance_horizon"]
    assert TaskConfig.from_dict(saved, missing="paper").avoidance_horizon is None
    assert TaskConfig.from_dict(saved, missing="paper").success_reward == 3.0


def test_resolve_task_config_agrees_or_names_the_conflict() -> None:
    assert resolve_task_config() == TaskConfig.make("fused")
    assert resolve_task_config(task="goal_seeking", version=1) == TaskConfig.make("goal_seeking", 1)
    unset = {"success_reward": VERSION_DEFAULT, "version": VERSION_DEFAULT}
    assert resolve_task_config(task="fused", **unset) == TaskConfig.make("fused")
    cfg = TaskConfig.make("fused", 1, success_reward=5.0, collision_reward=-10.0)
    assert resolve_task_config(cfg.to_dict()) == cfg
    # the same values (an int for a float included) are no conflict
    assert resolve_task_config(cfg, task="fused", version=1, success_reward=5) == cfg
    with pytest.raises(TaskConfigError) as err:
        resolve_task_config(cfg, task="goal_seeking", version=0, collision_reward=-10.0)
    message = str(err.value)
    assert "task='goal_seeking' (task_config has 'fused')" in message
    assert "version=0 (task_config has 1)" in message
    assert "collision_reward" not in message  # it agrees
    with pytest.raises(TaskConfigError, match="task_config must be a TaskConfig or its dict"):
        resolve_task_config("fused")  # type: ignore[arg-type]


def test_the_task_is_built_from_the_config() -> None:
    options = {"success_reward": 2.0, "collision_reward": -3.0, "avoidance_horizon": 0.7,
               "goal_reward_mode": "rotation"}  # fmt: skip
    cfg = TaskConfig.make("fused", 1, include_raw_sonar=True, close_radius=0.8, **options)
    task = make_task(cfg)
    assert isinstance(task, FusedNavigation) and task.config is cfg
    assert (task.success_reward, task.collision_reward) == (2.0, -3.0)
    assert (task.avoidance_horizon, task.goal_reward_mode) == (0.7, "rotation")
    assert task.close_radius == 0.8 and task.observation_space.shape == (14,)
    assert make_task(cfg.to_dict()).config == cfg
    again = make_task("fused", version=1, include_raw_sonar=True, close_radius=0.8, **options)
    assert again.config == cfg
    assert make_task("goal_seeking").config == TaskConfig.make("goal_seeking")
    assert make_task("goal_seeking").close_radius == GOAL_RADIUS  # None: the success radius
    with pytest.raises(TypeError, match="not both"):
        make_task(cfg, success_reward=1.0)
    with pytest.raises(ValueError, match="cannot build"):
        FusedNavigation(TaskConfig.make("goal_seeking"))
    with pytest.raises(TaskConfigError, match="allowed"):
        make_task("dance")


def test_v1_fused_task_pays_more_for_arriving_and_less_for_contact() -> None:
    """Built from its config, the v1 task's reward differs from v0 where v1 says it does."""
    v0, v1 = make_task("fused"), make_task("fused", version=1)
    start = Reading(np.full(8, 5.0), np.array([0.0, 0.0, 0.0]), False)
    arrived = Reading(np.full(8, 5.0), np.array([1.9, 0.0, 0.0]), False)
    crashed = Reading(np.full(8, 0.2), np.array([1.0, 0.0, 0.0]), True)
    goal = np.array([2.0, 0.0])
    for task in (v0, v1):
        task.reset(start, goal)
    r0, r1 = v0.step(arrived, Command(0.0, 350.0)), v1.step(arrived, Command(0.0, 350.0))
    assert r0.terminated and r1.terminated and r1.is_success
    assert r1.reward > r0.reward
    for task in (v0, v1):
        task.reset(start, goal)
    c0, c1 = v0.step(crashed, Command(0.0, 350.0)), v1.step(crashed, Command(0.0, 350.0))
    assert c0.terminated and c1.terminated and c1.reward < c0.reward
