"""Observation wrappers for agents that read more than the paper's observation.

The paper's observation (sonar groups, goal bearing and distance) is what every learner
sees. The hand-written baselines a roboticist would pick instead also use the robot's
odometry (Bug2's m-line and hit point), which the simulated body and the P2OS body both
report as :attr:`facl_nav.envs.base.TaskEnv.pose`; :class:`PoseObservation` appends it to
the observation, so that such an agent keeps SB3's ``predict(obs)`` shape and runs in the
same batched evaluation as every other agent.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from facl_nav.envs.base import TaskEnv

#: Names of the three entries :class:`PoseObservation` appends (x m, y m, theta rad).
POSE_OBSERVATION_NAMES = ("x", "y", "theta")
#: Bound (m) of the appended x and y: every map of facl-nav lies within 20 m of its origin,
#: and the robot's odometry frame is zeroed at reset.
POSE_BOUND_M = 100.0


class PoseObservation(gym.ObservationWrapper):
    """The env's observation with the robot's pose ``(x m, y m, theta rad)`` appended.

    The pose is the body's own (:attr:`~facl_nav.envs.base.TaskEnv.pose`): the true pose
    in the map's frame on the simulated body, the odometry on a robot. The observation
    space is the task's Box with three more entries, x and y in
    [-:data:`POSE_BOUND_M`, :data:`POSE_BOUND_M`] m and theta in [-pi, pi] rad.
    """

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        if not isinstance(env.unwrapped, TaskEnv):
            raise TypeError(
                f"PoseObservation needs a facl-nav env (its body reports the pose), got "
                f"{type(env.unwrapped).__name__}"
            )
        space = env.observation_space
        if not isinstance(space, gym.spaces.Box) or len(space.shape) != 1:
            raise TypeError(f"PoseObservation needs a flat Box observation, got {space}")
        low = np.array([-POSE_BOUND_M, -POSE_BOUND_M, -np.pi], dtype=space.dtype)
        self.observation_space = gym.spaces.Box(
            np.concatenate([space.low, low]), np.concatenate([space.high, -low]), dtype=space.dtype
        )
        self.task_size = int(space.shape[0])

    def observation(self, observation: Any) -> np.ndarray:
        pose = self.env.unwrapped.pose
        return np.concatenate([np.asarray(observation), pose.astype(observation.dtype)])
