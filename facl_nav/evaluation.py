"""The one evaluation of facl-nav: episodes, their outcome, their metrics, the seed convention.

Everything that evaluates a policy (``facl-nav train`` and ``eval``, ``facl-nav bench``,
the scripts of ``benchmarks/``) goes through this module, so that they all decide an
episode's outcome by one rule (:func:`episode_outcome`), draw held-out episodes from one
seed convention (:data:`EVAL_SEED_BASE`, :func:`eval_seeds`) and summarise them one way
(:func:`summarize`). It sits below both the agents and the benchmark and imports neither.

Seeds: evaluation episode ``k`` is ``env.reset(seed=EVAL_SEED_BASE + k)`` (100,000 + k);
``facl-nav tune`` validates on ``VALIDATION_SEED_BASE + k`` (300,000 + k) instead.
Training seeds are below :data:`EVAL_SEED_BASE`, so a training episode never meets an
evaluation map. The seed draws the start, the goal and, on random maps, the map, so every
agent meets the same held-out scenarios.

An evaluation runs one episode per seed, the episodes in lockstep on one env each, so that
the policy is called once per step for all of them (:func:`run_episodes`).

Outcome of an episode, judged on the last step (:func:`episode_outcome`; the categories
are exclusive):

* goal-directed tasks (goal seeking, fused navigation):
  ``success`` if it terminated with ``info["is_success"]``; else ``collision`` if
  ``info["collision"]``; else ``timeout`` if it was truncated; else ``other``.
* obstacle avoidance (no goal; ``is_success`` means "no collision so far"):
  ``collision`` if ``info["collision"]``; else ``success`` if it lasted to the time limit
  (truncated) with ``info["is_success"]``; else ``other``. Its timeout rate is therefore 0,
  and time to goal and SPL are not defined (``None``). Plots call its success "no
  collision".

Other metrics:

* time to goal (s): steps of a successful goal-directed episode times the control period,
  averaged over the successful episodes only (``None`` if none succeeded).
* SPL, Success weighted by Path Length (Anderson et al., 2018):
  ``mean_i S_i * l_i / max(p_i, l_i)`` with ``S_i`` the success indicator, ``l_i`` the
  shortest start-goal path on the map inflated by the robot radius, ``p_i`` the length of
  the path the robot drove (sum of the pose displacements, m). Episodes whose goal is
  unreachable (``l_i`` infinite or NaN) are left out.
* return: the undiscounted sum of the env's rewards (the paper's reward), per episode.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass
from typing import Any

import gymnasium as gym
import numpy as np

from facl_nav.envs.pioneer import CONTROL_PERIOD
from facl_nav.registration import ENV_SPECS

#: Seed of held-out evaluation episode 0 (episode k: ``EVAL_SEED_BASE + k``). Training
#: seeds must be below it, so that they never equal an evaluation seed.
EVAL_SEED_BASE = 100_000
#: Seed of validation episode 0 (episode k: ``VALIDATION_SEED_BASE + k``), the episodes
#: ``facl-nav tune`` scores its trials on: neither training seeds (below
#: :data:`EVAL_SEED_BASE`) nor evaluation seeds (``EVAL_SEED_BASE + k`` for
#: k < ``VALIDATION_SEED_BASE - EVAL_SEED_BASE``), so that tuning never looks at the maps
#: the benchmark reports on.
VALIDATION_SEED_BASE = 300_000

#: The outcomes an episode can have (:func:`episode_outcome`).
OUTCOMES = ("success", "collision", "timeout", "other")

#: Registered env ids of tasks that have no goal (success means surviving to the time
#: limit) and of tasks that end at a goal, every version; read from the registration table.
GOAL_FREE_ENV_IDS = frozenset(
    env_id for env_id, (_, _, kw) in ENV_SPECS.items() if kw.get("task") == "obstacle_avoidance"
)
GOAL_DIRECTED_ENV_IDS = frozenset(
    env_id
    for env_id, (_, _, kw) in ENV_SPECS.items()
    if kw.get("task") in ("goal_seeking", "fused")
)

#: Every metric an evaluation reports, with its unit, in report order.
METRICS: dict[str, str] = {
    "success_rate": "fraction",
    "collision_rate": "fraction",
    "timeout_rate": "fraction",
    "mean_time_to_goal_s": "s",
    "spl": "fraction",
    "mean_return": "reward",
}

Policy = Callable[[Any], Any]
ShortestPathFn = Callable[[Any, Sequence[float], Sequence[float]], float]


@dataclass
class EpisodeResult:
    """What one evaluation episode did."""

    seed: int
    outcome: str  # "success" | "collision" | "timeout" | "other"
    steps: int
    time_s: float
    episode_return: float
    path_length_m: float
    shortest_path_m: float | None
    spl: float | None


def eval_seeds(episodes: int, base: int = EVAL_SEED_BASE) -> list[int]:
    """The reset seeds of ``episodes`` held-out episodes: ``base, base + 1, ...``."""
    if isinstance(episodes, bool) or not isinstance(episodes, int) or episodes < 0:
        raise ValueError(f"episodes must be an integer >= 0, got {episodes!r}")
    return [base + k for k in range(episodes)]


def validation_seeds(episodes: int) -> list[int]:
    """The reset seeds of ``episodes`` validation episodes: ``VALIDATION_SEED_BASE``,
    ``+ 1``, ... (disjoint from the training seeds, and from the evaluation seeds of any
    evaluation of fewer than ``VALIDATION_SEED_BASE - EVAL_SEED_BASE`` episodes)."""
    return eval_seeds(episodes, VALIDATION_SEED_BASE)


def episode_outcome(
    terminated: bool, truncated: bool, info: Mapping[str, Any], goal_directed: bool
) -> str:
    """The outcome of an episode from its last step (the module docstring's rule): one of
    :data:`OUTCOMES`."""
    collision = bool(info.get("collision", False))
    is_success = bool(info.get("is_success", False))
    if goal_directed:
        if terminated and is_success:
            return "success"
        if collision:
            return "collision"
        return "timeout" if truncated else "other"
    if collision:
        return "collision"
    return "success" if truncated and is_success else "other"


class AgentPolicy:
    """``agent.predict`` (SB3's signature: FACL, SB3 models, the rule) as the batch policy
    :func:`run_episodes` calls: observations stacked on axis 0 in, one action per row out.

    It carries the agent's policy state (``predict``'s ``state`` and ``episode_start``:
    FACL's committed readout holds a turn direction, an SB3 recurrent policy its memory)
    from one step to the next: :func:`run_episodes` calls :meth:`begin` before the first
    step, then passes the same rows, episode ``i`` in row ``i``, at every step.
    """

    def __init__(self, agent: Any, deterministic: bool = True) -> None:
        self.agent = agent
        self.deterministic = bool(deterministic)
        self.state: Any = None
        self._starts: np.ndarray | None = None

    def begin(self, n_episodes: int) -> None:
        """Start ``n_episodes`` new episodes: no state, every row at its first step."""
        self.state = None
        self._starts = np.ones(n_episodes, dtype=bool)

    def __call__(self, batch: np.ndarray) -> Any:
        starts = self._starts
        if starts is None or len(starts) != len(batch):
            starts = np.ones(len(batch), dtype=bool)  # no begin: every call a first step
            self.state = None
        actions, self.state = self.agent.predict(
            batch, state=self.state, episode_start=starts, deterministic=self.deterministic
        )
        self._starts = np.zeros(len(batch), dtype=bool)
        return actions


def batch_policy(agent: Any, deterministic: bool = True) -> AgentPolicy:
    """``agent`` as the batch policy of :func:`run_episodes` (:class:`AgentPolicy`)."""
    return AgentPolicy(agent, deterministic)


def _field(obj: Any, name: str) -> Any:
    """``obj.name`` or ``obj[name]``; None if neither exists."""
    if obj is None:
        return None
    if isinstance(obj, Mapping):
        return obj.get(name)
    return getattr(obj, name, None)


def _xy(value: Any) -> tuple[float, float] | None:
    """The first two numbers of a pose or point, or None."""
    if value is None:
        return None
    arr = np.asarray(value, dtype=float).ravel()
    if arr.size < 2:
        return None
    return float(arr[0]), float(arr[1])


def default_shortest_path_fn() -> ShortestPathFn:
    """The project's planner, ``facl_nav.envs.planning.shortest_path_length``."""
    from facl_nav.envs.planning import shortest_path_length

    return shortest_path_length


def is_goal_directed(env_id: str | None, env: gym.Env) -> bool:
    """Whether episodes of this env end at a goal (so time to goal and SPL are defined).

    The env's task decides (``env.unwrapped.task.uses_goal``: any facl-nav env, any
    version, either body); otherwise a registered id is looked up
    (:data:`GOAL_DIRECTED_ENV_IDS`, :data:`GOAL_FREE_ENV_IDS`), else
    ``env.unwrapped.goal_directed``, else True.
    """
    flag = getattr(getattr(env.unwrapped, "task", None), "uses_goal", None)
    if flag is None and env_id in GOAL_DIRECTED_ENV_IDS:
        return True
    if flag is None and env_id in GOAL_FREE_ENV_IDS:
        return False
    if flag is None:
        flag = getattr(env.unwrapped, "goal_directed", None)
    return True if flag is None else bool(flag)


def _to_env_action(action: Any, space: gym.Space) -> Any:
    """Make a policy's action acceptable to ``env.step`` (a Discrete action becomes an int)."""
    if isinstance(space, gym.spaces.Discrete):
        return int(np.asarray(action).reshape(-1)[0])
    return action


class _Episode:
    """The running state of one evaluation episode."""

    def __init__(self, env: gym.Env, seed: int) -> None:
        self.env = env
        self.seed = int(seed)
        self.obs, info = env.reset(seed=seed)
        self.scenario = getattr(env.unwrapped, "scenario", None)
        self.start = _xy(info.get("pose")) or _xy(_field(self.scenario, "start"))
        self.pos = self.start
        self.path = 0.0
        self.total = 0.0
        self.steps = 0
        self.terminated = self.truncated = False
        self.info: dict[str, Any] = info

    @property
    def done(self) -> bool:
        return self.terminated or self.truncated

    def step(self, action: Any) -> None:
        action = _to_env_action(action, self.env.action_space)
        self.obs, reward, self.terminated, self.truncated, self.info = self.env.step(action)
        self.total += float(reward)
        self.steps += 1
        new = _xy(self.info.get("pose"))
        if new is not None and self.pos is not None:
            self.path += math.hypot(new[0] - self.pos[0], new[1] - self.pos[1])
        self.pos = new if new is not None else self.pos

    def result(
        self, goal_directed: bool, shortest_path_fn: ShortestPathFn | None, dt: float
    ) -> EpisodeResult:
        outcome = episode_outcome(self.terminated, self.truncated, self.info, goal_directed)
        shortest = spl = None
        if goal_directed and shortest_path_fn is not None:
            goal = _xy(_field(self.scenario, "goal"))
            if self.start is not None and goal is not None:
                shortest = float(shortest_path_fn(self.scenario, self.start, goal))
                if math.isfinite(shortest):
                    success = 1.0 if outcome == "success" else 0.0
                    denom = max(self.path, shortest)
                    spl = success * shortest / denom if denom > 0 else success
        return EpisodeResult(
            seed=self.seed,
            outcome=outcome,
            steps=self.steps,
            time_s=self.steps * dt,
            episode_return=self.total,
            path_length_m=self.path,
            shortest_path_m=shortest,
            spl=spl,
        )


def run_episodes(
    envs: Sequence[gym.Env],
    policy: Policy,
    seeds: Sequence[int],
    goal_directed: bool,
    shortest_path_fn: ShortestPathFn | None = None,
    control_period_s: float = CONTROL_PERIOD,
) -> list[EpisodeResult]:
    """Run one episode per seed, ``envs[i]`` reset with ``seeds[i]``, all in lockstep.

    ``policy(obs_batch) -> actions`` gets the observations of the episodes still
    running stacked on axis 0 and returns one action per row. A policy with a state has a
    method ``begin(n_episodes)`` (:class:`AgentPolicy`): it is called once, and every call
    then gets all the episodes, episode ``i`` in row ``i`` (a finished one with its last
    observation; its action is not executed). With a deterministic policy
    the results equal those of running the episodes one by one; batching only saves the
    per-call overhead of the policy (large for a torch network).
    """
    if len(envs) < len(seeds):
        raise ValueError(f"need one env per seed: {len(envs)} envs for {len(seeds)} seeds")
    episodes = [_Episode(env, seed) for env, seed in zip(envs, seeds, strict=False)]
    begin = getattr(policy, "begin", None)
    if begin is not None:
        begin(len(episodes))
    running = list(episodes)
    while running:
        # A policy with a state (begin) sees every episode in its own row at every step;
        # the actions of the finished ones are not executed.
        rows = episodes if begin is not None else running
        actions = policy(np.stack([np.asarray(e.obs) for e in rows]))
        for episode, action in zip(rows, actions, strict=True):
            if not episode.done:
                episode.step(action)
        running = [e for e in running if not e.done]
    return [e.result(goal_directed, shortest_path_fn, control_period_s) for e in episodes]


def run_episode(
    env: gym.Env,
    policy: Policy,
    seed: int,
    goal_directed: bool,
    shortest_path_fn: ShortestPathFn | None = None,
    control_period_s: float = CONTROL_PERIOD,
) -> EpisodeResult:
    """Run one episode from ``env.reset(seed=seed)`` with ``policy(obs) -> action``."""

    def one_by_one(batch: np.ndarray) -> list[Any]:
        return [policy(obs) for obs in batch]

    return run_episodes(
        [env], one_by_one, [seed], goal_directed, shortest_path_fn, control_period_s
    )[0]


def summarize(episodes: Sequence[EpisodeResult], goal_directed: bool) -> dict[str, Any]:
    """The metrics of :data:`METRICS` over a list of episodes (``None`` where undefined)."""
    if not episodes:
        raise ValueError("cannot summarise an empty list of episodes")
    n = len(episodes)
    outcomes = [e.outcome for e in episodes]
    successes = [e for e in episodes if e.outcome == "success"]
    spls = [e.spl for e in episodes if e.spl is not None]
    return {
        "success_rate": outcomes.count("success") / n,
        "collision_rate": outcomes.count("collision") / n,
        "timeout_rate": outcomes.count("timeout") / n,
        "other_rate": outcomes.count("other") / n,
        "mean_time_to_goal_s": (
            float(np.mean([e.time_s for e in successes])) if goal_directed and successes else None
        ),
        "spl": float(np.mean(spls)) if goal_directed and spls else None,
        "mean_return": float(np.mean([e.episode_return for e in episodes])),
        "mean_episode_steps": float(np.mean([e.steps for e in episodes])),
        "episodes": n,
    }


def evaluate(
    envs: Sequence[gym.Env],
    policy: Policy,
    seeds: Sequence[int],
    goal_directed: bool,
    shortest_path_fn: ShortestPathFn | None = None,
    control_period_s: float = CONTROL_PERIOD,
) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """:func:`run_episodes`, then :func:`summarize`; returns (metrics, per-episode records)."""
    episodes = run_episodes(envs, policy, seeds, goal_directed, shortest_path_fn, control_period_s)
    return summarize(episodes, goal_directed), [asdict(e) for e in episodes]


def evaluate_env_id(
    env_id: str,
    policy: Policy,
    episodes: int,
    seed_base: int = EVAL_SEED_BASE,
    shortest_path_fn: ShortestPathFn | None = None,
    **env_kwargs: Any,
) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """:func:`evaluate` on ``episodes`` fresh ``gym.make(env_id, **env_kwargs)`` envs, one
    per held-out seed (:func:`eval_seeds` from ``seed_base``); the envs are closed after."""
    seeds = eval_seeds(episodes, seed_base)
    if not seeds:
        raise ValueError("an evaluation needs at least one episode")
    envs = [gym.make(env_id, **env_kwargs) for _ in seeds]
    try:
        goal_directed = is_goal_directed(env_id, envs[0])
        return evaluate(envs, policy, seeds, goal_directed, shortest_path_fn)
    finally:
        for env in envs:
            env.close()
