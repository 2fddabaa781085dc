"""The agents the benchmark knows, each with its env variant, constructor and training call.

An :class:`AgentEntry` tells the harness how to treat one agent so that all agents can be
driven identically: which ``action_type`` of the env it uses, how to build it from an env
factory and a seed, how to train it for an exact number of env steps, and which wrapper
(if any) its evaluation env needs so that it sees the observations it was trained on.

* ``facl``: :class:`facl_nav.agents.facl.FACL` on the continuous action variant, with its
  own default parameters (the paper's, per task).
* ``ppo``, ``dqn``, ``a2c``, ``sac``, ``td3``: Stable-Baselines3 with the table of
  :mod:`facl_nav.agents.baselines` (CPU, torch threads fixed).
* ``rule``: the hand-written reactive rule of :mod:`facl_nav.agents.rule`, the floor every
  learner is compared with. It learns nothing: its budget is counted, no env step is taken,
  and its curve is flat.
* ``bug2`` and ``oracle``: the other hand-written agents of
  :mod:`facl_nav.agents.handwritten` (Bug2 on sonar and odometry; A* on the true map, the
  ceiling), each evaluated on the env its wrapper makes; like the rule, they learn nothing.

Register another agent by adding an entry to :data:`AGENTS`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym

from facl_nav.agents.commitment import COMMIT_FRONT_M

EnvFactory = Callable[[], gym.Env]


@dataclass(frozen=True)
class AgentEntry:
    """How the harness builds, trains and evaluates one kind of agent."""

    name: str
    #: env id -> the env's ``action_type`` kwarg for this agent.
    action_type: Callable[[str], str]
    #: (training env factory, seed, env id, torch threads) -> agent with ``predict``.
    build: Callable[[EnvFactory, int, str, int], Any]
    #: (agent, env-step budget) -> None; trains for exactly the budget.
    learn: Callable[[Any, int], None]
    #: (evaluation env, env id) -> the env as the agent must see it.
    wrap_eval_env: Callable[[gym.Env, str], gym.Env] = field(default=lambda env, env_id: env)
    #: env id -> JSON-friendly description of the agent's parameters (part of the run id).
    describe: Callable[[str], dict[str, Any]] = field(default=lambda env_id: {})
    #: env id -> env steps the agent takes at once (its number of env copies); the budget
    #: must be a multiple of it to be met exactly.
    step_multiple: Callable[[str], int] = field(default=lambda env_id: 1)
    #: False for a fixed policy (the rule): it is evaluated once, at env step 0.
    learns: bool = True


# --- FACL -----------------------------------------------------------------------------
def _facl_build(make_env: EnvFactory, seed: int, env_id: str, torch_threads: int) -> Any:
    from facl_nav.agents.facl import FACL

    return FACL(make_env(), seed=seed)


def _facl_learn(agent: Any, steps: int) -> None:
    agent.learn(total_timesteps=steps)


#: FACL parameters added after runs were recorded, at the value that gives the behaviour
#: the code had before them: left out of a run's identity at that value, so that the runs
#: recorded before still stand for their runs (a changed value makes new runs).
_FACL_LATER_DEFAULTS: dict[str, Any] = {
    "greedy_readout": "weighted",
    "commit_front_m": COMMIT_FRONT_M,
}


def _facl_describe(env_id: str) -> dict[str, Any]:
    """FACL's preset parameters for the env's task (so a changed preset makes new runs)."""
    from dataclasses import asdict

    from facl_nav.agents.facl import preset
    from facl_nav.registration import ENV_SPECS

    desc: dict[str, Any] = {"action_type": "continuous"}
    kwargs = ENV_SPECS.get(env_id, (None, None, {}))[2]
    if "task" in kwargs:
        params = asdict(preset(kwargs["task"], kwargs.get("version", 0)))
        desc["params"] = {
            k: v for k, v in params.items() if _FACL_LATER_DEFAULTS.get(k, object()) != v
        }
    return desc


# --- the hand-written rule --------------------------------------------------------------
def _rule_build(make_env: EnvFactory, seed: int, env_id: str, torch_threads: int) -> Any:
    from facl_nav.agents.rule import ReactiveRule

    return ReactiveRule(make_env())


def _rule_describe(env_id: str) -> dict[str, Any]:
    from facl_nav.agents import rule

    return {
        "action_type": "continuous",
        "front_m": rule.FRONT_M,
        "side_m": rule.SIDE_M,
        "gain": rule.GAIN,
        "aligned_deg": rule.ALIGNED_DEG,
        "goal_margin_m": rule.GOAL_MARGIN_M,
    }


# --- the other hand-written agents (facl_nav.agents.handwritten) -------------------------
def _handwritten_entry(name: str) -> AgentEntry:
    """A hand-written agent that learns nothing, evaluated on the env its wrapper makes."""

    def build(make_env: EnvFactory, seed: int, env_id: str, torch_threads: int) -> Any:
        from facl_nav.agents.handwritten import get_handwritten

        entry = get_handwritten(name)
        return entry.build(entry.wrap(make_env()))

    def wrap_eval_env(env: gym.Env, env_id: str) -> gym.Env:
        from facl_nav.agents.handwritten import get_handwritten

        return get_handwritten(name).wrap(env)

    def describe(env_id: str) -> dict[str, Any]:
        from facl_nav.agents.handwritten import get_handwritten

        return {"action_type": "continuous", **get_handwritten(name).describe()}

    return AgentEntry(
        name,
        action_type=lambda env_id: "continuous",
        build=build,
        learn=lambda agent, steps: None,
        wrap_eval_env=wrap_eval_env,
        describe=describe,
        learns=False,
    )


# --- Stable-Baselines3 ------------------------------------------------------------------
def _sb3_entry(algo: str) -> AgentEntry:
    def action_type(env_id: str) -> str:
        from facl_nav.agents.baselines import action_type as table_action_type

        return table_action_type(algo, env_id)

    def build(make_env: EnvFactory, seed: int, env_id: str, torch_threads: int) -> Any:
        from facl_nav.agents.baselines import make_baseline

        return make_baseline(algo, make_env, seed=seed, env_id=env_id, torch_threads=torch_threads)

    def learn(agent: Any, steps: int) -> None:
        from facl_nav.agents.baselines import stop_at_budget

        agent.learn(total_timesteps=steps, callback=stop_at_budget(steps), progress_bar=False)

    def wrap_eval_env(env: gym.Env, env_id: str) -> gym.Env:
        from facl_nav.agents.baselines import hyperparameters, wrap_observation

        if hyperparameters(algo, env_id).get("rescale_obs", False):
            return wrap_observation(env)
        return env

    def describe(env_id: str) -> dict[str, Any]:
        from facl_nav.agents.baselines import describe_hyperparameters, hyperparameters

        return {
            "action_type": action_type(env_id),
            "hyperparameters": describe_hyperparameters(hyperparameters(algo, env_id)),
        }

    def step_multiple(env_id: str) -> int:
        from facl_nav.agents.baselines import hyperparameters

        return int(hyperparameters(algo, env_id).get("n_envs", 1))

    return AgentEntry(algo, action_type, build, learn, wrap_eval_env, describe, step_multiple)


AGENTS: dict[str, AgentEntry] = {
    "facl": AgentEntry(
        "facl",
        action_type=lambda env_id: "continuous",
        build=_facl_build,
        learn=_facl_learn,
        describe=_facl_describe,
    ),
    **{algo: _sb3_entry(algo) for algo in ("ppo", "dqn", "a2c", "sac", "td3")},
    "rule": AgentEntry(
        "rule",
        action_type=lambda env_id: "continuous",
        build=_rule_build,
        learn=lambda agent, steps: None,
        describe=_rule_describe,
        learns=False,
    ),
    **{name: _handwritten_entry(name) for name in ("bug2", "rule+map", "oracle")},
}


def get_agent(name: str) -> AgentEntry:
    """The entry of an agent name; ValueError naming the allowed ones otherwise."""
    try:
        return AGENTS[name]
    except KeyError:
        raise ValueError(f"unknown agent {name!r}; allowed: {', '.join(AGENTS)}") from None
