"""Registration of the Gymnasium env ids; safe to call any number of times."""

from __future__ import annotations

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
    "facl_nav/P2OS-v0": (
        "facl_nav.p2os.env:P2OSEnv",
        None,
        {},
    ),
}


def register_envs() -> None:
    """Register every facl-nav env id that is not registered yet."""
    for env_id, (entry_point, max_steps, kwargs) in ENV_SPECS.items():
        if env_id in gym.registry:
            continue
        gym.register(
            id=env_id,
            entry_point=entry_point,
            max_episode_steps=max_steps,
            kwargs=dict(kwargs),
        )
