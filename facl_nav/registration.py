"""Registration of the Gymnasium env ids; safe to call any number of times.

Version 0 of a behaviour is the paper's reward, version 1 the project's reading, version 2
of the fusion v1's reward on a faster action: no version is out of date. Gymnasium warns
("The environment ... is out of date") whenever an id has a higher version, so
:func:`register_envs` silences that one warning for facl-nav's ids.
"""

from __future__ import annotations

import warnings

import gymnasium as gym

#: env id -> (entry point, max_episode_steps, default kwargs)
ENV_SPECS: dict[str, tuple[str, int | None, dict]] = {
    "facl_nav/GoalSeeking-v0": (
        "facl_nav.envs.nav_env:NavEnv",
        # 100 s: the paper's slowest moving actions (150 mm/s, 5 deg/s) cross the 10 m
        # default field, turn included, within the limit.
        1000,
        {"task": "goal_seeking"},
    ),
    "facl_nav/ObstacleAvoidance-v0": (
        "facl_nav.envs.nav_env:NavEnv",
        1000,
        {"task": "obstacle_avoidance"},
    ),
    "facl_nav/FusedNavigation-v0": (
        "facl_nav.envs.nav_env:NavEnv",
        1000,
        {"task": "fused"},
    ),
    # v1: the project's reading of the rewards (docs/design.md section 4b); everything else as v0.
    "facl_nav/GoalSeeking-v1": (
        "facl_nav.envs.nav_env:NavEnv",
        1000,
        {"task": "goal_seeking", "version": 1},
    ),
    "facl_nav/ObstacleAvoidance-v1": (
        "facl_nav.envs.nav_env:NavEnv",
        1000,
        {"task": "obstacle_avoidance", "version": 1},
    ),
    "facl_nav/FusedNavigation-v1": (
        "facl_nav.envs.nav_env:NavEnv",
        1000,
        {"task": "fused", "version": 1},
    ),
    # The fused v1 task on procedural indoor floors (facl_nav/envs/indoor.py). 250 s: the
    # longest shortest paths of 20 x 20 m floors are about 45 m, 130 s at the top speed,
    # and a controller held to 20 deg/s loses time at every door.
    "facl_nav/IndoorNavigation-v1": (
        "facl_nav.envs.nav_env:NavEnv",
        2500,
        {"task": "fused", "version": 1, "scenario": "indoor"},
    ),
    # v2: the fusion's v1 reward on the P2-DX's faster action (rotations up to 60 deg/s,
    # the translation falling with the turn to a turn on the spot; task_config.py), on the
    # clutter maps and on the indoor floors.
    "facl_nav/FusedNavigation-v2": (
        "facl_nav.envs.nav_env:NavEnv",
        1000,
        {"task": "fused", "version": 2},
    ),
    "facl_nav/IndoorNavigation-v2": (
        "facl_nav.envs.nav_env:NavEnv",
        2500,
        {"task": "fused", "version": 2, "scenario": "indoor"},
    ),
    "facl_nav/P2OS-v0": (
        "facl_nav.p2os.env:P2OSEnv",
        None,
        {},
    ),
}


def env_id_version(env_id: str | None) -> int | None:
    """The version of an env id (``facl_nav/X-v1`` -> 1); None without an id or a version."""
    if not env_id:
        return None
    from gymnasium.envs.registration import parse_env_id

    try:
        return parse_env_id(env_id)[2]
    except gym.error.Error:
        return None


def register_envs() -> None:
    """Register every facl-nav env id that is not registered yet."""
    warnings.filterwarnings(
        "ignore",
        message=r".*The environment facl_nav/\w+-v\d+ is out of date",
        category=DeprecationWarning,
    )
    for env_id, (entry_point, max_steps, kwargs) in ENV_SPECS.items():
        if env_id in gym.registry:
            continue
        gym.register(
            id=env_id,
            entry_point=entry_point,
            max_episode_steps=max_steps,
            kwargs=dict(kwargs),
        )
