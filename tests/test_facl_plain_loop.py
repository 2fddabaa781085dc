"""The plain Gymnasium loop, ``action, _ = model.predict(obs, deterministic=True)``: FACL
keeps the episode's readout state itself (issue 22), so that loop drives as the loop that
passes the state back does."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import facl_nav  # noqa: F401  (registers the env ids)
from facl_nav.agents.facl import FACL

FUSED = "facl_nav/FusedNavigation-v1"


@pytest.fixture(scope="module")
def model() -> FACL:
    agent = FACL(gym.make(FUSED), seed=0)
    agent.learn(3_000)  # a few episodes: rules that turn, so that the held turn matters
    assert agent.params.greedy_readout == "escape"
    return agent


def _drive(model: FACL, how: str, seeds=(3, 4), steps: int = 400) -> list[np.ndarray]:
    """The actions of a greedy loop over episodes ``seeds`` (at most ``steps`` each)."""
    env = gym.make(FUSED, scenario="u_dead_end")
    actions, model_state = [], None
    for seed in seeds:
        obs, _ = env.reset(seed=seed)
        start = True
        for _ in range(steps):
            if how == "plain":
                action, _ = model.predict(obs, deterministic=True)
            elif how == "state":
                action, model_state = model.predict(
                    obs, state=model_state, episode_start=np.array([start]), deterministic=True
                )
            else:  # "forgetful": every call its own batch of one, so no state at all
                action, _ = model.predict(obs[None, :], deterministic=True)
                action = action[0]
            start = False
            actions.append(np.array(action))
            obs, _, terminated, truncated, _ = env.step(action)
            if terminated or truncated:
                break
    return actions


def test_the_plain_loop_drives_as_the_loop_that_passes_the_state(model: FACL) -> None:
    model.reset_state()
    with_state = _drive(model, "state")
    plain = _drive(model, "plain")
    forgetful = _drive(model, "forgetful")
    assert len(plain) == len(with_state)
    assert all(np.array_equal(a, b) for a, b in zip(plain, with_state))
    # the state matters on these episodes: forgetting it changes the drive
    n = min(len(forgetful), len(with_state))
    assert len(forgetful) != len(with_state) or not all(
        np.array_equal(a, b) for a, b in zip(forgetful[:n], with_state[:n])
    )


def test_a_reset_episode_start_or_reset_state_starts_the_kept_state_afresh(model: FACL) -> None:
    env = gym.make(FUSED, scenario="u_dead_end")
    obs, _ = env.reset(seed=3)
    model.reset_state()
    first, kept = model.predict(obs, deterministic=True)
    assert model._plain.state is kept
    # the next observation of the same episode continues the kept state
    obs2, *_ = env.step(first)
    model.predict(obs2, deterministic=True)
    assert model._continues(model._plain.last, obs2 + 0.0)
    # a reset elsewhere (a new goal distance) is a new episode, and so is episode_start
    obs3, _ = gym.make(FUSED).reset(seed=11)
    assert abs(float(obs3[5]) - float(obs2[5])) > 0.35
    assert not model._continues(model._plain.last, obs3)
    model.predict(obs2, deterministic=True, episode_start=np.array([True]))
    model.reset_state()
    assert model._plain.state is None and model._plain.last is None
    # batches and explicit states never touch the kept state
    model.predict(obs[None, :], deterministic=True)
    model.predict(obs, state=np.zeros((1, 3)), episode_start=np.array([False]), deterministic=True)
    assert model._plain.state is None
