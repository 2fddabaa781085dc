"""Fuzzy Actor-Critic Learning (FACL), section 2 of Souissi & Rezine, after Jouffe (1997).

The learner is a zero-order Takagi-Sugeno system (:mod:`facl_nav.agents.fis`) whose rule
``i`` holds a critic conclusion ``v[i]`` and a quality ``q[i, u]`` for each of the ``J``
discrete actions ``u`` shared by all rules. One time step, with the paper's equation
numbers (also written next to the code that implements each of them):

* (1)  ``V(S) = sum_i phi_i v_i``, ``phi`` the normalised truth values of the firing rules.
* (10) the value of the new state with the old parameters, ``V_t(S_{t+1})``; 0 when
  ``S_{t+1}`` is terminal (a terminal state cuts the bootstrap; a time-limit truncation
  does not: it bootstraps on the last observation).
* (11) Baird's residual correction of the critic trace, ``phibar_t - gamma rho phi_{t+1}``.
  *Reading chosen*: the corrected trace is used by this step's (13) and (14) only; the
  recursion (18) continues from the uncorrected trace (the residual term belongs to the
  current transition, as in Baird's residual-gradient update; a persistent correction would
  keep subtracting ``phi_{t+1}`` from the memory of later steps). With ``rho = 0`` this is
  plain TD(lambda).
* (2)/(12) the TD error ``eps = r + gamma V_t(S_{t+1}) - V_t(S_t)``.
* (13) Delta-Bar-Delta critic rates per rule: ``delta_i = eps phibar_i``; ``beta_i + kappa``
  if ``deltabar_i delta_i > 0``, ``beta_i (1 - decrease)`` if ``< 0``; ``deltabar_i =
  (1 - average) delta_i + average deltabar_i``. The paper uses one psi for ``decrease`` and
  ``average`` and gives no numbers: we keep two (see :class:`FACLParams`) and clip
  ``beta`` to ``[beta_min, beta_max]``.
* (14) ``v += eps beta * phibar``;  (15) ``q += eps e`` (times ``actor_lr``, 1 in the paper).
* (16) the new state's value with the new parameters, ``V_{t+1}(S_{t+1})``, kept for the
  next TD error.
* (17)/(20) the election in every firing rule: ``argmax_u q(u) + eta(u) + rho(u)``, with
  (21)-(23) the random term ``eta = s_f psi``, ``psi`` i.i.d. Exp(1) and ``s_f =
  s_p (max q - min q) / max psi`` (1 when all qualities are equal), so the largest noise is
  ``s_p`` times the qualities' spread; and (24) the directed term ``rho(u) = theta /
  exp(n(u))`` over (25) the per-rule counts of elections ``n``.
  (Taken as 0 after :data:`DIRECTED_HORIZON` elections, below 1e-27 theta.)
* (4) the global action: the phi-weighted sum of the elected actions. Goal seeking elects
  (rotation, translation) pairs; avoidance and fusion elect rotations and the env's frontal
  law sets the translation.
* (18)/(19) the traces: ``phibar = gamma lambda phibar + phi`` and
  ``e = gamma lambda' e + phi`` on the elected action of each firing rule; values under
  ``trace_floor`` are set to 0 (subnormal floats would slow everything tenfold).

The executed action is the one whose qualities are updated: the elected indices that make
the global action are the ones added to the actor trace.

The greedy policy (``predict(deterministic=True)``) reads the learned table in one of four
ways (:attr:`FACLParams.greedy_readout`):

* ``"weighted"`` (the paper's): each firing rule elects its best-quality action and (4)
  sums them, weighted by phi.
* ``"consensus"`` (a departure, in no preset): the one candidate action ``u`` with
  the largest phi-weighted quality ``sum_i phi_i q_i(u)``, the greedy action of the fuzzy
  quality function (3) if every firing rule elected the same ``u``. When firing rules elect
  opposite turns of about equal weight, the weighted sum (4) cancels them into no turn at
  all, a stable point in front of an obstacle (benchmarks/RESULTS.md, "the greedy
  readout"); the consensus takes the side the rules value most together, but it switches
  between opposite turns where the weighted sum steers smoothly. Measured, not adopted
  (:data:`_V1_CHANGES`).
* ``"committed"`` (a departure): the weighted sum (4), with a hysteresis on the turn's
  direction while the front is closed (:mod:`facl_nav.agents.commitment`): under
  :attr:`FACLParams.commit_front_m` the robot keeps turning, at the largest candidate
  rate, the way it took when the front closed in (the rules' turn, or the goal's side; on
  a task without goal away from the nearer side), so that opposite turns can no longer
  cancel into a hold; with the front open the command is (4) itself. It has a policy
  state (one direction per episode, SB3's ``predict(state, episode_start)``).
* ``"escape"`` (a departure): the committed readout with a Bug-like escape from concave
  obstacles (:mod:`facl_nav.agents.commitment`): when the front closes with the goal
  ahead, the rules read the goal at the obstacle's side until the goal is nearer than it
  was then (or much farther), so the robot follows the obstacle's wall out of a U instead of
  looping back into it. Its state is three numbers per episode. On a task without a goal it
  is the committed readout.

Training is the paper's with every readout.

Two implementations of one step give the same numbers: a plain-numpy reference
(``fast=False``, readable) and a numba kernel (``fast=True``, the default). Both draw the
exploration vectors ``psi`` from the agent's numpy Generator in the same blocks, and both
sum over the firing rules slot by slot in the same order.
"""

from __future__ import annotations

import json
import math
import sys
import time
import zipfile
from collections import deque
from dataclasses import asdict, dataclass, fields, replace
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from numba import njit

from facl_nav.agents.callbacks import as_callback, single_vec_env, step_locals
from facl_nav.agents.commitment import COMMIT_FRONT_M, Commitment
from facl_nav.agents.fis import GridFIS, fire_kernel, make_fis
from facl_nav.agents.logger import configure, default_logger, writes_anything
from facl_nav.registration import env_id_version

#: Version of the saved-model format: 2 adds the task's settings (``task_config``) and the
#: env id's version to the header; format 1 files are still read (see :meth:`FACL.load`).
FORMAT_VERSION = 2
#: The model formats :meth:`FACL.load` reads.
READABLE_FORMATS = (1, 2)
#: Number of elections after which the directed-exploration term (24) is taken as 0.
DIRECTED_HORIZON = 64
#: How the greedy policy reads the rules (:attr:`FACLParams.greedy_readout`).
GREEDY_READOUTS = ("weighted", "consensus", "committed", "escape", "bug2")
#: The greedy readouts that keep a state from step to step (:meth:`FACL.predict`).
STATEFUL_READOUTS = ("committed", "escape", "bug2")
#: The plain loop's new-episode test (:meth:`FACL.predict`): a jump of the goal's distance
#: (m) or bearing (rad) from one observation to the next, ten times what the robot moves
#: (0.035 m) or turns (20 deg/s: 0.035 rad; 60 deg/s on v2: 0.1 rad) in a 100 ms period ...
NEW_EPISODE_GOAL_JUMP_M = 0.35
NEW_EPISODE_BEARING_JUMP_RAD = 1.0
#: ... or, without a goal, of the sonar groups (m, summed over the groups).
NEW_EPISODE_SONAR_JUMP_M = 3.0
#: Exploration vectors drawn per refill of the psi stream (about this many numbers).
PSI_BLOCK_NUMBERS = 1 << 16


@dataclass(frozen=True)
class FACLParams:
    """FACL's parameters (paper's names in brackets). Defaults: the goal-seeking preset.

    Attributes:
        gamma: discount factor [gamma].
        lam: critic trace decay [lambda].
        lam_actor: actor trace decay [lambda'].
        rho: residual weight of Baird's correction (11) [rho], in [0, 1].
        s_p: largest random noise relative to the qualities' spread (21) [s_p].
        theta: weight of the directed exploration (24) [theta].
        beta0: initial (and, without Delta-Bar-Delta, constant) critic rate [beta].
        beta_min, beta_max: bounds of the critic rates (not in the paper).
            Slow by default (0.01, at most 0.05): the comment on the defaults says why.
        dbd_kappa: additive increase of a rate (13) [k].
        dbd_decrease: relative decrease of a rate (13) [psi].
        dbd_average: weight of the past in the average deltabar (13) [psi].
        actor_lr: factor on the actor update (15); 1 in the paper.
        residual: use the residual correction (11); False is plain TD(lambda).
        delta_bar_delta: adapt the critic rates (13); False keeps them at beta0.
        directed: use the directed exploration (24)-(25).
        trace_floor: traces below this are set to 0.
        greedy_readout: how the greedy policy reads the rules (module docstring):
            ``"weighted"``, the paper's (4), ``"consensus"``, ``"committed"``,
            ``"escape"`` or ``"bug2"``.
        commit_front_m: the front distance (m, > 0) under which the ``"committed"`` and
            ``"escape"`` readouts hold their turn's direction
            (:mod:`facl_nav.agents.commitment`).
    """

    gamma: float = 0.9
    lam: float = 0.9
    lam_actor: float = 0.9
    rho: float = 0.5
    s_p: float = 0.1
    theta: float = 50.0
    # The critic rates are slow (the paper gives no numbers). Early on, the directed
    # exploration (24) tries every action of a rule a few times, most of them punished, so
    # a fast critic's values go well below 0. While they relax back, every step earns a TD
    # error of at least -(1 - gamma) V > 0 whatever the action, and a trace re-fed on every
    # step grows to 1 / (1 - gamma lambda') = 5.3: the action elected in that phase takes
    # a lead the random exploration (21)-(23) cannot bridge. Measured (goal seeking, seed
    # 0): standing still, reward 0, reached quality 37 in 60 steps while the rewarded
    # rotations stood at 3, and that rule never turned again. With a slow critic the TD
    # error stays close to the reward in that phase, so the actor ranks actions by it.
    # (Goal seeking, 10 seeds x 20,000 steps: beta in [0.001, 0.5] from 0.05, median
    # 90 %, worst seed 0 %; in [0.001, 0.05] from 0.01, median 100 %, worst 77 %.)
    beta0: float = 0.01
    beta_min: float = 1e-3
    beta_max: float = 0.05
    dbd_kappa: float = 0.005
    dbd_decrease: float = 0.2
    dbd_average: float = 0.7
    actor_lr: float = 1.0
    residual: bool = True
    delta_bar_delta: bool = True
    directed: bool = True
    trace_floor: float = 1e-12
    greedy_readout: str = "weighted"
    commit_front_m: float = COMMIT_FRONT_M

    def __post_init__(self) -> None:
        if self.greedy_readout not in GREEDY_READOUTS:
            raise ValueError(
                f"greedy_readout must be one of {', '.join(GREEDY_READOUTS)}, "
                f"got {self.greedy_readout!r}"
            )
        for name in ("gamma", "lam", "lam_actor", "rho", "dbd_decrease", "dbd_average"):
            value = getattr(self, name)
            if not 0.0 <= value <= 1.0:
                raise ValueError(f"{name} must be in [0, 1], got {value}")
        if not (math.isfinite(self.commit_front_m) and self.commit_front_m > 0.0):
            raise ValueError(
                f"commit_front_m must be a finite number > 0 (m), got {self.commit_front_m}"
            )
        for name in ("s_p", "theta", "dbd_kappa", "actor_lr", "trace_floor"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"{name} must be a finite number >= 0, got {value}")
        if not 0.0 < self.beta_min <= self.beta0 <= self.beta_max:
            raise ValueError(
                "need 0 < beta_min <= beta0 <= beta_max, got"
                f" {self.beta_min}, {self.beta0}, {self.beta_max}"
            )

    def kernel_vector(self) -> np.ndarray:
        """The parameters as the float64 vector ``P`` the step functions read, one slot per
        ``_P_*`` constant (products such as ``gamma * lambda`` are computed once here)."""
        P = np.empty(_P_SIZE, dtype=np.float64)
        P[_P_GAMMA] = self.gamma
        P[_P_GL] = self.gamma * self.lam
        P[_P_GLA] = self.gamma * self.lam_actor
        P[_P_GRHO] = self.gamma * self.rho if self.residual else 0.0
        P[_P_SP] = self.s_p
        P[_P_KAPPA] = self.dbd_kappa
        P[_P_DEC] = 1.0 - self.dbd_decrease
        P[_P_AVG] = self.dbd_average
        P[_P_1MAVG] = 1.0 - self.dbd_average
        P[_P_BMIN] = self.beta_min
        P[_P_BMAX] = self.beta_max
        P[_P_FLOOR] = self.trace_floor
        P[_P_ALR] = self.actor_lr
        P[_P_DBD] = 1.0 if self.delta_bar_delta else 0.0
        return P

    def to_dict(self) -> dict[str, Any]:
        """The parameters as a JSON-friendly dict (field name -> value), as a model's
        header saves them."""
        return asdict(self)


# The slots of FACLParams.kernel_vector(), the vector P that both step functions (reference
# and numba) read; numba compiles these module constants in as constants.
_P_GAMMA = 0  # gamma, the discount of (10) and (12)
_P_GL = 1  # gamma * lambda, the decay of the critic trace (18)
_P_GLA = 2  # gamma * lambda', the decay of the actor trace (19)
_P_GRHO = 3  # gamma * rho, the weight of the residual correction (11); 0 without it
_P_SP = 4  # s_p, the scale of the random exploration (21)
_P_KAPPA = 5  # Delta-Bar-Delta's additive increase of a rate (13)
_P_DEC = 6  # 1 - dbd_decrease, the factor of a decreased rate (13)
_P_AVG = 7  # dbd_average, the weight of the past in deltabar (13)
_P_1MAVG = 8  # 1 - dbd_average, the weight of the present in deltabar (13)
_P_BMIN = 9  # beta_min, the lowest critic rate
_P_BMAX = 10  # beta_max, the highest critic rate
_P_FLOOR = 11  # trace_floor: traces under it are set to 0
_P_ALR = 12  # actor_lr, the factor of the actor update (15)
_P_DBD = 13  # 1.0: adapt the critic rates (13); 0.0: keep them at beta0
#: Length of the parameter vector P.
_P_SIZE = 14

_PAPER_GOAL = {"theta": 50.0, "lam": 0.9, "lam_actor": 0.9, "rho": 0.5, "s_p": 0.1, "gamma": 0.9}
_PAPER: dict[str, dict[str, Any]] = {
    "goal_seeking": dict(_PAPER_GOAL),
    "obstacle_avoidance": dict(_PAPER_GOAL),
    "fused": {**_PAPER_GOAL, "theta": 20.0, "s_p": 0.9},
}
#: Changes of the v1 presets from the paper's, each justified by a measurement
#: (benchmarks/RESULTS.md, "v1 presets").
_V1_CHANGES: dict[str, dict[str, Any]] = {
    # s_p 0.1 -> 0.3: on the v1 reward the paper's s_p leaves the worst of 10 seeds at 93 %,
    # 0.3 brings all 10 to 100 % (20,000 steps, 100 held-out episodes each).
    "goal_seeking": {"s_p": 0.3},
    # The committed readout on avoidance, its direction always away from the nearer side
    # (agents/commitment.py), 10 seeds: with the front closed under 0.45 m, 99.0 % of
    # 1,000-step episodes collision-free, the tight corner left by 10 of 10 seeds, the U by
    # 10 (the weighted sum (4): 98.5 %, 9, 10; the rules' turn first: 99.0 %, 9, 10). Under
    # 0.4 m: 98.0 %, 10, 10; under 0.5 m: 100 %, 8, 10 (benchmarks/RESULTS.md, "obstacle
    # avoidance"; benchmarks/screens/avoid_commit_screen.py).
    "obstacle_avoidance": {"greedy_readout": "committed", "commit_front_m": 0.45},
    # The committed readout (module docstring): the weighted sum (4) held the robot still
    # in front of obstacles on 13 of seed 0's 21 failures. With the turn held while the
    # front is closed, 100 held-out maps: 90, 96, 98, 94 % on seeds 0-3 against 79, 89, 90,
    # 79 %; the paper's protocol stays at 100 % (benchmarks/RESULTS.md, "greedy readout").
    # The consensus readout lifts the maps less (87.5 %, 10 seeds) and breaks the protocol
    # (two seeds at 0 %: it chatters between opposite turns): in no preset.
    # The escape readout (the commitment with a Bug-like escape from concave obstacles,
    # agents/commitment.py), 10 seeds: the U trap 100 % median [91-100] against 0 % with the
    # commitment alone, the held-out maps 91.5 % against 95.0 %, the paper's protocol 100 %
    # median either way (benchmarks/RESULTS.md, "the concave trap").
    "fused": {"greedy_readout": "escape"},
}
#: Parameters per (behaviour, task version). Goal seeking and fusion are the paper's
#: (sections 4.1, 4.3); the paper gives none for avoidance, which keeps the goal-seeking
#: values. Version 1 changes them only where :data:`_V1_CHANGES` says.
PRESETS: dict[tuple[str, int], dict[str, Any]] = {
    **{(task, 0): dict(values) for task, values in _PAPER.items()},
    **{(task, 1): {**_PAPER[task], **_V1_CHANGES[task]} for task in _PAPER},
}
#: The fusion's version 2 (v1's reward on the faster action, task_config.py) starts from
#: the v1 preset.
PRESETS[("fused", 2)] = dict(PRESETS[("fused", 1)])

PARAM_NAMES = tuple(f.name for f in fields(FACLParams))


def preset(task: str, version: int = 0, **overrides: Any) -> FACLParams:
    """The parameters of a behaviour's task version, with keyword overrides; an unknown
    behaviour or version is a ValueError, an unknown parameter name a TypeError."""
    if (task, version) not in PRESETS:
        allowed = ", ".join(f"{t} v{v}" for t, v in PRESETS)
        raise ValueError(f"no FACL preset for {task!r} version {version!r}; allowed: {allowed}")
    unknown = sorted(set(overrides) - set(PARAM_NAMES))
    if unknown:
        raise TypeError(f"unknown FACL parameter(s) {unknown}; allowed: {', '.join(PARAM_NAMES)}")
    return FACLParams(**{**PRESETS[(task, version)], **overrides})


def directed_table(theta: float, enabled: bool = True) -> np.ndarray:
    """rho(n) = theta / exp(n) (24) for n = 0 .. DIRECTED_HORIZON - 1 (zeros if disabled)."""
    if not enabled:
        return np.zeros(DIRECTED_HORIZON)
    return theta / np.exp(np.arange(DIRECTED_HORIZON, dtype=np.float64))


def random_exploration(q: np.ndarray, psi: np.ndarray, s_p: float) -> np.ndarray:
    """The random exploration term eta = s_f psi of one rule, (21)-(22).

    ``q`` (J,) the rule's qualities, ``psi`` (J,) positive Exp(1) draws. The largest entry
    of the result is ``s_p (max q - min q)`` unless all qualities are equal (then psi).
    """
    qmax, qmin = float(np.max(q)), float(np.min(q))
    s_f = 1.0 if qmax == qmin else s_p * (qmax - qmin) / float(np.max(psi))  # (21)
    return s_f * psi  # (22)


# --- the plain-numpy reference step --------------------------------------------------------


@dataclass
class LearnerArrays:
    """The learner's state (:attr:`FACL.arrays`): N rules, J actions, S = 2^n slots.
    The step functions update these arrays in place."""

    v: np.ndarray  # (N,) critic conclusions
    q: np.ndarray  # (N, J) action qualities
    beta: np.ndarray  # (N,) critic rates
    dbar: np.ndarray  # (N,) Delta-Bar-Delta averages
    counts: np.ndarray  # (N, J) int64 elections per rule and action
    zc: np.ndarray  # (N,) critic trace phibar
    ze: np.ndarray  # (N, J) actor trace e
    rules: np.ndarray  # (S,) int64 the current state's slots
    phi: np.ndarray  # (S,) their truth values
    elected: np.ndarray  # (S,) int64 elected action per slot (-1 where phi = 0)
    rules2: np.ndarray  # (S,) scratch: next state's slots
    phi2: np.ndarray  # (S,)
    zc_tmp: np.ndarray  # (N,) scratch: the corrected trace (11)
    scal: np.ndarray  # (2,) V_t(S_t) and the last TD error
    out: np.ndarray  # (2,) global command: rotation deg/s, translation mm/s

    @classmethod
    def zeros(cls, n_rules: int, n_actions: int, n_slots: int, beta0: float) -> LearnerArrays:
        return cls(
            v=np.zeros(n_rules),
            q=np.zeros((n_rules, n_actions)),
            beta=np.full(n_rules, float(beta0)),
            dbar=np.zeros(n_rules),
            counts=np.zeros((n_rules, n_actions), dtype=np.int64),
            zc=np.zeros(n_rules),
            ze=np.zeros((n_rules, n_actions)),
            rules=np.zeros(n_slots, dtype=np.int64),
            phi=np.zeros(n_slots),
            elected=np.full(n_slots, -1, dtype=np.int64),
            rules2=np.zeros(n_slots, dtype=np.int64),
            phi2=np.zeros(n_slots),
            zc_tmp=np.zeros(n_rules),
            scal=np.zeros(2),
            out=np.zeros(2),
        )

    #: Arrays saved with a model (the scratch ones are not).
    SAVED = ("v", "q", "beta", "dbar", "counts", "zc", "ze", "rules", "phi", "elected", "scal")


def _ref_value(rules: np.ndarray, phi: np.ndarray, v: np.ndarray) -> float:
    """(1) V = sum over the firing slots of phi_i v_i, slot by slot."""
    total = 0.0
    for s in range(len(rules)):
        total += phi[s] * v[rules[s]]
    return total


def _ref_elect(a: LearnerArrays, psi: np.ndarray, P: np.ndarray, rho_tab: np.ndarray) -> None:
    """(17)/(20): elect an action in every firing rule; (25) count it."""
    for s in range(len(a.rules)):
        if a.phi[s] <= 0.0:
            a.elected[s] = -1
            continue
        i = a.rules[s]
        eta = random_exploration(a.q[i], psi[s], P[_P_SP])  # (21)-(23)
        n = a.counts[i]
        directed = np.where(n < DIRECTED_HORIZON, rho_tab[np.minimum(n, DIRECTED_HORIZON - 1)], 0)
        score = a.q[i] + eta + directed  # (20), with (24)
        best = int(np.argmax(score))
        a.elected[s] = best
        a.counts[i, best] += 1  # (25)


def _ref_command(a: LearnerArrays, actions: np.ndarray) -> None:
    """(4) the global action: phi-weighted sum of the elected actions (deg/s, mm/s)."""
    rot = trans = 0.0
    for s in range(len(a.rules)):
        if a.elected[s] >= 0:
            rot += a.phi[s] * actions[a.elected[s], 0]
            trans += a.phi[s] * actions[a.elected[s], 1]
    a.out[0], a.out[1] = rot, trans


def _ref_add_traces(a: LearnerArrays) -> None:
    """The phi_{t+1} terms of (18) and (19)."""
    for s in range(len(a.rules)):
        if a.elected[s] >= 0:
            a.zc[a.rules[s]] += a.phi[s]  # (18)
            a.ze[a.rules[s], a.elected[s]] += a.phi[s]  # (19)


def ref_begin(
    fis: GridFIS,
    a: LearnerArrays,
    x: np.ndarray,
    psi: np.ndarray,
    P: np.ndarray,
    rho_tab: np.ndarray,
    actions: np.ndarray,
) -> None:
    """Start an episode in state ``x``: traces cleared, V(S_0) (1), election, command (4)."""
    a.rules[:], a.phi[:] = fis.fire(x)
    a.scal[0] = _ref_value(a.rules, a.phi, a.v)  # (1)
    a.zc[:] = 0.0
    a.ze[:] = 0.0
    _ref_elect(a, psi, P, rho_tab)
    _ref_add_traces(a)
    _ref_command(a, actions)


def ref_step(
    fis: GridFIS,
    a: LearnerArrays,
    x: np.ndarray,
    reward: float,
    terminal: bool,
    episode_end: bool,
    psi: np.ndarray,
    P: np.ndarray,
    rho_tab: np.ndarray,
    actions: np.ndarray,
) -> None:
    """Learn from the transition to ``x`` with ``reward``; elect the next action unless the
    episode ended. ``terminal``: x is a terminal state (no bootstrap)."""
    if terminal:
        a.phi2[:] = 0.0
        a.rules2[:] = a.rules
        v_next = 0.0
    else:
        a.rules2[:], a.phi2[:] = fis.fire(x)
        v_next = _ref_value(a.rules2, a.phi2, a.v)  # (10)
    zc_eff = a.zc.copy()
    for s in range(len(a.rules2)):
        zc_eff[a.rules2[s]] -= P[_P_GRHO] * a.phi2[s]  # (11)
    eps = reward + P[_P_GAMMA] * v_next - a.scal[0]  # (2)/(12)
    if P[_P_DBD] > 0.0:  # (13)
        delta = eps * zc_eff
        sign = a.dbar * delta
        beta = np.where(sign > 0.0, a.beta + P[_P_KAPPA], a.beta)
        beta = np.where(sign < 0.0, a.beta * P[_P_DEC], beta)
        a.beta[:] = np.minimum(np.maximum(beta, P[_P_BMIN]), P[_P_BMAX])
        a.dbar[:] = P[_P_1MAVG] * delta + P[_P_AVG] * a.dbar
    a.v += eps * a.beta * zc_eff  # (14)
    a.q += P[_P_ALR] * eps * a.ze  # (15)
    a.scal[1] = eps
    if episode_end:
        return
    a.rules[:], a.phi[:] = a.rules2, a.phi2
    a.scal[0] = _ref_value(a.rules, a.phi, a.v)  # (16)
    a.zc *= P[_P_GL]  # (18), decay
    a.zc[np.abs(a.zc) < P[_P_FLOOR]] = 0.0
    a.ze *= P[_P_GLA]  # (19), decay
    a.ze[np.abs(a.ze) < P[_P_FLOOR]] = 0.0
    _ref_elect(a, psi, P, rho_tab)  # (17)
    _ref_add_traces(a)  # (18), (19)
    _ref_command(a, actions)  # (4)


# --- the numba fast step -------------------------------------------------------------------


@njit(cache=True)
def _nb_value(rules, phi, v):  # pragma: no cover - compiled
    total = 0.0
    for s in range(rules.shape[0]):
        total += phi[s] * v[rules[s]]
    return total  # (1)


@njit(cache=True)
def _nb_elect(
    rules, phi, elected, q, counts, psi, s_p, rho_tab, deterministic=False, count=True
):  # fmt: skip  # pragma: no cover - compiled
    """(17)/(20) in every firing rule: argmax of q + eta (21)-(22) + rho (24), or of q
    alone if ``deterministic``; ``count`` adds the elections to ``counts`` (25)."""
    n_act = q.shape[1]
    horizon = rho_tab.shape[0]
    for s in range(rules.shape[0]):
        if phi[s] <= 0.0:
            elected[s] = -1
            continue
        i = rules[s]
        s_f = 0.0
        if not deterministic:
            qmax = q[i, 0]
            qmin = q[i, 0]
            pmax = psi[s, 0]
            for u in range(1, n_act):
                qmax = max(qmax, q[i, u])
                qmin = min(qmin, q[i, u])
                pmax = max(pmax, psi[s, u])
            s_f = 1.0 if qmax == qmin else s_p * (qmax - qmin) / pmax  # (21)
        best = -1
        best_score = -np.inf
        for u in range(n_act):
            score = q[i, u]
            if not deterministic:
                n = counts[i, u]
                score = score + s_f * psi[s, u] + (rho_tab[n] if n < horizon else 0.0)  # (20)
            if score > best_score:
                best_score = score
                best = u
        elected[s] = best
        if count:
            counts[i, best] += 1  # (25)


@njit(cache=True)
def _nb_finish(rules, phi, elected, zc, ze, actions, out):  # pragma: no cover
    rot = 0.0
    trans = 0.0
    for s in range(rules.shape[0]):
        u = elected[s]
        if u >= 0:
            zc[rules[s]] += phi[s]  # (18)
            ze[rules[s], u] += phi[s]  # (19)
            rot += phi[s] * actions[u, 0]  # (4)
            trans += phi[s] * actions[u, 1]
    out[0] = rot
    out[1] = trans


@njit(cache=True)
def nb_begin(
    x, peaks, offsets, strides, v, q, counts, zc, ze, rules, phi, elected, scal, out,
    psi, P, rho_tab, actions,
):  # fmt: skip  # pragma: no cover - compiled
    """numba twin of :func:`ref_begin`."""
    fire_kernel(x, peaks, offsets, strides, rules, phi)
    scal[0] = _nb_value(rules, phi, v)  # (1)
    zc[:] = 0.0
    ze[:, :] = 0.0
    _nb_elect(rules, phi, elected, q, counts, psi, P[_P_SP], rho_tab)
    _nb_finish(rules, phi, elected, zc, ze, actions, out)


@njit(cache=True)
def nb_step(
    x, reward, terminal, episode_end, peaks, offsets, strides,
    v, q, beta, dbar, counts, zc, ze, rules, phi, elected, rules2, phi2, zc_tmp, scal, out,
    psi, P, rho_tab, actions,
):  # fmt: skip  # pragma: no cover - compiled
    """numba twin of :func:`ref_step`."""
    n_rules = v.shape[0]
    n_act = q.shape[1]
    n_slots = rules.shape[0]
    if terminal:
        for s in range(n_slots):
            phi2[s] = 0.0
            rules2[s] = rules[s]
        v_next = 0.0
    else:
        fire_kernel(x, peaks, offsets, strides, rules2, phi2)
        v_next = _nb_value(rules2, phi2, v)  # (10)
    for i in range(n_rules):
        zc_tmp[i] = zc[i]
    for s in range(n_slots):
        zc_tmp[rules2[s]] -= P[_P_GRHO] * phi2[s]  # (11)
    eps = reward + P[_P_GAMMA] * v_next - scal[0]  # (2)/(12)
    if P[_P_DBD] > 0.0:  # (13)
        for i in range(n_rules):
            delta = eps * zc_tmp[i]
            sign = dbar[i] * delta
            b = beta[i]
            if sign > 0.0:
                b = beta[i] + P[_P_KAPPA]
            if sign < 0.0:
                b = beta[i] * P[_P_DEC]
            beta[i] = min(max(b, P[_P_BMIN]), P[_P_BMAX])
            dbar[i] = P[_P_1MAVG] * delta + P[_P_AVG] * dbar[i]
    for i in range(n_rules):
        v[i] += eps * beta[i] * zc_tmp[i]  # (14)
    ae = P[_P_ALR] * eps
    for i in range(n_rules):
        for u in range(n_act):
            if ze[i, u] != 0.0:
                q[i, u] += ae * ze[i, u]  # (15)
    scal[1] = eps
    if episode_end:
        return
    for s in range(n_slots):
        rules[s] = rules2[s]
        phi[s] = phi2[s]
    scal[0] = _nb_value(rules, phi, v)  # (16)
    floor = P[_P_FLOOR]
    for i in range(n_rules):
        z = zc[i] * P[_P_GL]  # (18), decay
        zc[i] = z if abs(z) >= floor else 0.0
        for u in range(n_act):
            z = ze[i, u] * P[_P_GLA]  # (19), decay
            ze[i, u] = z if abs(z) >= floor else 0.0
    _nb_elect(rules, phi, elected, q, counts, psi, P[_P_SP], rho_tab)  # (17)
    _nb_finish(rules, phi, elected, zc, ze, actions, out)  # (18), (19), (4)


@njit(cache=True)
def nb_act(
    x, peaks, offsets, strides, q, counts, rules, phi, elected, out, psi, s_p, rho_tab,
    actions, deterministic,
):  # fmt: skip  # pragma: no cover - compiled
    """The policy alone: elect (greedy if ``deterministic``) and infer (4); no learning."""
    fire_kernel(x, peaks, offsets, strides, rules, phi)
    _nb_elect(rules, phi, elected, q, counts, psi, s_p, rho_tab, deterministic, False)
    rot = 0.0
    trans = 0.0
    for s in range(rules.shape[0]):
        u = elected[s]
        if u >= 0:
            rot += phi[s] * actions[u, 0]  # (4)
            trans += phi[s] * actions[u, 1]
    out[0] = rot
    out[1] = trans


@njit(cache=True)
def nb_consensus(x, peaks, offsets, strides, q, rules, phi, actions, out):  # pragma: no cover
    """The greedy consensus readout: the action u with the largest sum_i phi_i q_i(u)
    over the firing rules (the first such u on a tie); no learning."""
    fire_kernel(x, peaks, offsets, strides, rules, phi)
    best = 0
    best_score = -np.inf
    for u in range(q.shape[1]):
        score = 0.0
        for s in range(rules.shape[0]):
            if phi[s] > 0.0:
                score += phi[s] * q[rules[s], u]  # (3), every rule on u
        if score > best_score:
            best_score = score
            best = u
    out[0] = actions[best, 0]
    out[1] = actions[best, 1]


def consensus_action(fis: GridFIS, q: np.ndarray, actions: np.ndarray, x: np.ndarray) -> int:
    """The numpy reference of :func:`nb_consensus`: the index of the candidate action with
    the largest phi-weighted quality over the rules firing at ``x``."""
    rules, phi = fis.active(x)
    return int(np.argmax(phi @ q[rules]))


# --- the agent ------------------------------------------------------------------------------


class _PsiStream:
    """Exp(1) exploration vectors of shape (S, J), drawn from a Generator in blocks."""

    def __init__(self, rng: np.random.Generator, n_slots: int, n_actions: int) -> None:
        self.rng = rng
        self.shape = (n_slots, n_actions)
        self.block = max(1, PSI_BLOCK_NUMBERS // (n_slots * n_actions))
        self.buffer = np.zeros((0, n_slots, n_actions))
        self.index = 0

    def next(self) -> np.ndarray:
        if self.index >= len(self.buffer):
            self.buffer = self.rng.standard_exponential(size=(self.block, *self.shape))
            self.index = 0
        psi = self.buffer[self.index]
        self.index += 1
        return psi


def observation_batch(observation: Any, dim: int) -> tuple[np.ndarray, bool]:
    """``(batch (n, dim) float64, whether one observation (dim,) was given)``, for the
    ``predict`` of every facl-nav policy; a wrong shape or a NaN is a ValueError."""
    obs = np.asarray(observation, dtype=np.float64)
    single = obs.ndim == 1
    batch = obs.reshape(1, -1) if single else obs
    if batch.ndim != 2 or batch.shape[1] != dim:
        raise ValueError(
            f"expected an observation of shape ({dim},) or (n, {dim}), got {obs.shape}"
        )
    if not np.all(np.isfinite(batch)):
        raise ValueError("the observation has a NaN or infinite entry")
    return batch, single


#: The keywords :meth:`FACL.load` accepts (``device`` only for SB3's signature: FACL runs on
#: the CPU whatever it says).
_LOAD_KEYWORDS = ("fast", "verbose", "tensorboard_log", "device")


class _ReadoutPolicy:
    """A FACL model's greedy policy read by one readout, in SB3's ``predict`` shape (the
    controller of the ``"bug2"`` readout's supervisor)."""

    def __init__(self, model: FACL, readout: str) -> None:
        self.model, self.readout = model, readout

    def predict(
        self, observation: Any, state: Any = None, episode_start: Any = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]:  # fmt: skip
        return self.model._predict(observation, state, episode_start, True, self.readout)


class FACLFileError(ValueError):
    """A file that is not a FACL model, is corrupt, or was made for another env."""


class FACL:
    """The FACL agent of the paper, with Stable-Baselines3's ``learn/predict/save/load``.

    Args:
        env: a facl-nav env (``gym.make("facl_nav/...-v0", action_type="continuous")``,
            wrappers allowed) or its id (then made with ``gym.make``, as SB3 does): its
            ``unwrapped.task`` chooses the fuzzy system, the action set and the parameter
            preset. May be None only through :meth:`load`.
        seed: seeds the agent's Generator (exploration) and the env's first reset.
        fis: a :class:`~facl_nav.agents.fis.GridFIS` to use instead of the behaviour's, or a
            dict of peak overrides for :func:`~facl_nav.agents.fis.make_fis`.
        fast: use the numba kernel (True) or the plain-numpy reference (False).
        verbose: 0 logs nothing by default; 1 prints the training log
            (:mod:`facl_nav.agents.logger`) at episode ends, as SB3's ``verbose=1``.
        tensorboard_log: a folder for TensorBoard logs (SB3's argument; needs the
            ``baselines`` extra and tensorboard): each ``learn`` writes to
            ``<tensorboard_log>/<tb_log_name>_<run>``.
        stats_window_size: episodes over which the ``rollout/*`` means are taken (SB3's).
        **params: any :class:`FACLParams` field, overriding the preset (unknown: TypeError).

    Attributes:
        task_config: the :class:`~facl_nav.envs.task_config.TaskConfig` of the env's task,
            saved with the model; :meth:`load` and :meth:`set_env` accept only an env of
            the same task config.
        env: the Gymnasium env the agent learns on (:meth:`get_env` gives SB3's view).
        num_timesteps: environment steps learned from so far (kept across ``learn`` calls
            unless ``reset_num_timesteps=True``).
        episodes: one dict per finished training episode: ``r`` return, ``l`` length,
            ``t`` num_timesteps at its end, ``is_success``, ``collision``.
        ep_info_buffer, ep_success_buffer: SB3's windows of the last
            ``stats_window_size`` episodes (the ``episodes`` dicts; their ``is_success``).
        verbose, tensorboard_log: as given.
    """

    def __init__(
        self,
        env: gym.Env | str | None,
        seed: int | None = None,
        fis: GridFIS | dict[str, Any] | None = None,
        fast: bool = True,
        *,
        verbose: int = 0,
        tensorboard_log: str | Path | None = None,
        stats_window_size: int = 100,
        **params: Any,
    ) -> None:
        if isinstance(env, str):  # an env id, as SB3 takes one
            env = gym.make(env)
        spec = _env_spec(env)
        self._setup(spec, seed, fis, fast, params)
        self._setup_logging(verbose, tensorboard_log, stats_window_size)
        self.env = env

    # --- construction --------------------------------------------------------------------
    def _setup(
        self,
        spec: dict[str, Any],
        seed: int | None,
        fis: GridFIS | dict[str, Any] | None,
        fast: bool,
        params: dict[str, Any],
    ) -> None:
        self.task_name: str = spec["task"]
        #: The settings of the task the model learns (or learned): behaviour, version,
        #: observation layout, reward options (:class:`~facl_nav.envs.task_config.TaskConfig`).
        self.task_config = spec["task_config"]
        self.env_id: str | None = spec["env_id"]
        self.observation_names: tuple[str, ...] = tuple(spec["observation_names"])
        self.params = preset(self.task_name, self.task_config.version, **params)
        if isinstance(fis, GridFIS):
            self.fis = fis
        elif fis is None or isinstance(fis, dict):
            self.fis = make_fis(self.task_name, fis, self.task_config.version)
        else:
            raise TypeError(f"fis must be a GridFIS, a dict of peaks or None, got {type(fis)}")
        missing = [n for n in self.fis.input_names if n not in self.observation_names]
        if missing:
            raise ValueError(
                f"the fuzzy inputs {missing} are not in the observation {self.observation_names}"
            )
        self.obs_index = np.array(
            [self.observation_names.index(n) for n in self.fis.input_names], dtype=np.int64
        )
        self._identity_obs = bool(
            np.array_equal(self.obs_index, np.arange(len(self.observation_names)))
        )
        self.rotations = tuple(float(r) for r in spec["rotations"])
        self.translations = None if spec["translations"] is None else tuple(spec["translations"])
        self.actions = _action_table(self.rotations, self.translations)
        self.action_dim = 1 if self.translations is None else 2
        self._rot_max = max(self.rotations)
        self._trans_max = None if self.translations is None else max(self.translations)
        self._commitment = Commitment.of(self.observation_names, self.rotations)
        self._supervisor: Any = None  # the "bug2" readout's, made at its first use
        self.reset_state()  # the plain loop's state (predict)
        self.seed = seed
        self.fast = bool(fast)
        self.rng = np.random.default_rng(seed)
        #: The exploration draws of a stochastic :meth:`predict`: its own stream, so that
        #: evaluating during training never changes what is learned afterwards.
        self.predict_rng = np.random.default_rng(np.random.SeedSequence(seed).spawn(1)[0])
        self._psi = _PsiStream(self.rng, self.fis.n_slots, len(self.actions))
        self._P = self.params.kernel_vector()
        self._rho_tab = directed_table(self.params.theta, self.params.directed)
        self.arrays = LearnerArrays.zeros(
            self.fis.n_rules, len(self.actions), self.fis.n_slots, self.params.beta0
        )
        self.num_timesteps = 0
        self.episodes: list[dict[str, Any]] = []
        self._env_seeded = False
        self._in_episode = False

    def _setup_logging(
        self, verbose: int, tensorboard_log: str | Path | None, stats_window_size: int
    ) -> None:
        if int(stats_window_size) < 1:
            raise ValueError(f"stats_window_size must be >= 1, got {stats_window_size}")
        self.verbose = int(verbose)
        self.tensorboard_log = None if tensorboard_log is None else str(tensorboard_log)
        self.ep_info_buffer: deque[dict[str, Any]] = deque(maxlen=int(stats_window_size))
        self.ep_success_buffer: deque[bool] = deque(maxlen=int(stats_window_size))
        self._logger: Any = configure(None, [])
        self._custom_logger = False
        self._episode_num = 0
        self._start_time = time.time_ns()
        self._num_timesteps_at_start = self.num_timesteps
        self._td_abs_sum = 0.0
        self._td_count = 0
        self._vec_env: Any = None
        self._spaces: tuple[gym.spaces.Box, gym.spaces.Box] | None = None

    @property
    def n_rules(self) -> int:
        """Number of rules N."""
        return self.fis.n_rules

    @property
    def n_actions(self) -> int:
        """Number of discrete actions J per rule."""
        return len(self.actions)

    @property
    def observation_space(self) -> gym.spaces.Box:
        """The observation space of the model's task (SB3's attribute; with or without an
        env: it is the space of :attr:`task_config`'s task)."""
        return self._task_spaces()[0]

    @property
    def action_space(self) -> gym.spaces.Box:
        """The action space of the model's task: the continuous Box the global action (4)
        is sent in (SB3's attribute)."""
        return self._task_spaces()[1]

    def _task_spaces(self) -> tuple[gym.spaces.Box, gym.spaces.Box]:
        if self._spaces is None:
            from facl_nav.envs.tasks import make_task

            task = make_task(self.task_config)
            self._spaces = (task.observation_space, task.action_space)
        return self._spaces

    @property
    def n_envs(self) -> int:
        """Number of env copies learned on at once (SB3's attribute): always 1."""
        return 1

    def get_env(self) -> Any:
        """The training env as SB3 gives it, for SB3's callbacks (``training_env``): a
        one-env ``DummyVecEnv`` over :attr:`env` itself (stepping it steps :attr:`env`);
        :attr:`env` itself when SB3 is not installed; None without an env."""
        if self.env is None:
            return None
        if self._vec_env is None or self._vec_env.envs[0] is not self.env:
            self._vec_env = single_vec_env(self.env)
            if self._vec_env is None:
                return self.env
        return self._vec_env

    def get_vec_normalize_env(self) -> None:
        """SB3's ``VecNormalize`` wrapper of the training env: FACL has none (None)."""
        return None

    def set_env(self, env: gym.Env) -> None:
        """Use another env (either body) of the same task: its ``task_config`` must equal
        the agent's (behaviour, version, observation layout, reward options), else
        :class:`FACLFileError` names the fields that differ."""
        spec = _env_spec(env)
        _check_compatible(spec, self.task_config, self.observation_names, "this agent")
        self.env = env
        self._vec_env = None
        self._env_seeded = False
        self._in_episode = False

    # --- logging ----------------------------------------------------------------------------
    @property
    def logger(self) -> Any:
        """The logger :meth:`learn` records to (:mod:`facl_nav.agents.logger`): the one
        given to :meth:`set_logger`, else the one the last ``learn`` made (before any: one
        without outputs)."""
        return self._logger

    def set_logger(self, logger: Any) -> None:
        """Record to ``logger`` in every later :meth:`learn` (SB3's ``set_logger``): an SB3
        ``Logger`` (``stable_baselines3.common.logger.configure(folder, ["stdout", "csv",
        "tensorboard"])``) or the built-in one, which needs no SB3
        (``facl_nav.agents.logger.configure(folder, ["stdout", "csv"])``); any object with
        ``record(key, value, exclude=None)`` and ``dump(step)`` will do."""
        self._logger = logger
        self._custom_logger = True

    def dump_logs(self) -> None:
        """Record the training log's keys (:data:`facl_nav.agents.logger.KEYS`: SB3's
        ``rollout/*`` and ``time/*``, FACL's ``train/*``) and dump them at step
        :attr:`num_timesteps`. ``learn`` calls it every ``log_interval`` episodes."""
        elapsed = max((time.time_ns() - self._start_time) / 1e9, sys.float_info.epsilon)
        log = self._logger
        log.record("time/episodes", self._episode_num, exclude="tensorboard")
        if self.ep_info_buffer:
            window = self.ep_info_buffer
            log.record("rollout/ep_rew_mean", float(np.mean([e["r"] for e in window])))
            log.record("rollout/ep_len_mean", float(np.mean([e["l"] for e in window])))
            log.record("rollout/collision_rate", float(np.mean([e["collision"] for e in window])))
        if self.ep_success_buffer:
            log.record("rollout/success_rate", float(np.mean(self.ep_success_buffer)))
        log.record("time/fps", int((self.num_timesteps - self._num_timesteps_at_start) / elapsed))
        log.record("time/time_elapsed", int(elapsed), exclude="tensorboard")
        log.record("time/total_timesteps", self.num_timesteps, exclude="tensorboard")
        if self._td_count:
            log.record("train/td_error", self._td_abs_sum / self._td_count)
        log.record("train/critic_rate", float(np.mean(self.arrays.beta)))
        log.record("train/rules_visited", float(np.mean(self.arrays.counts.sum(axis=1) > 0)))
        self._td_abs_sum, self._td_count = 0.0, 0
        log.dump(step=self.num_timesteps)

    # --- one step, the building blocks of learn() ------------------------------------------
    def _inputs(self, obs: Any) -> np.ndarray:
        x = np.asarray(obs, dtype=np.float64)
        if x.shape != (len(self.observation_names),):
            raise ValueError(
                f"expected an observation of shape ({len(self.observation_names)},)"
                f" {self.observation_names}, got {x.shape}"
            )
        return x if self._identity_obs else x[self.obs_index]

    def _to_action(self, out: np.ndarray) -> np.ndarray:
        """Global command (deg/s, mm/s) to the env's Box action (Task.command_to_action)."""
        a = np.empty(self.action_dim, dtype=np.float32)
        a[0] = min(max(out[0] / self._rot_max, -1.0), 1.0)
        if self.action_dim == 2:
            a[1] = min(max(2.0 * out[1] / self._trans_max - 1.0, -1.0), 1.0)
        return a

    def begin(self, obs: Any) -> np.ndarray:
        """Start an episode at ``obs``; returns the first action to execute."""
        x = self._inputs(obs)
        a = self.arrays
        psi = self._psi.next()
        if self.fast:
            f = self.fis
            nb_begin(
                x, f.peaks_flat, f.offsets, f.strides, a.v, a.q, a.counts, a.zc, a.ze,
                a.rules, a.phi, a.elected, a.scal, a.out, psi, self._P, self._rho_tab,
                self.actions,
            )  # fmt: skip
        else:
            ref_begin(self.fis, a, x, psi, self._P, self._rho_tab, self.actions)
        self._in_episode = True
        return self._to_action(a.out)

    def step(
        self, reward: float, next_obs: Any, terminated: bool, truncated: bool
    ) -> np.ndarray | None:
        """Learn from the last action's outcome; returns the next action, or None at the end
        of an episode (``terminated`` cuts the bootstrap, ``truncated`` does not)."""
        if not self._in_episode:
            raise RuntimeError("call begin(obs) before step()")
        x = self._inputs(next_obs)
        end = bool(terminated or truncated)
        a = self.arrays
        psi = self._psi.next()
        if self.fast:
            f = self.fis
            nb_step(
                x, float(reward), bool(terminated), end, f.peaks_flat, f.offsets, f.strides,
                a.v, a.q, a.beta, a.dbar, a.counts, a.zc, a.ze, a.rules, a.phi, a.elected,
                a.rules2, a.phi2, a.zc_tmp, a.scal, a.out, psi, self._P, self._rho_tab,
                self.actions,
            )  # fmt: skip
        else:
            ref_step(
                self.fis, a, x, float(reward), bool(terminated), end, psi, self._P,
                self._rho_tab, self.actions,
            )  # fmt: skip
        if end:
            self._in_episode = False
            return None
        return self._to_action(a.out)

    @property
    def last_td_error(self) -> float:
        """The TD error (12) of the last step."""
        return float(self.arrays.scal[1])

    @property
    def last_command(self) -> tuple[float, float]:
        """The last global command (4): rotation (deg/s), translation (mm/s; 0 when the
        env's frontal law sets it)."""
        return float(self.arrays.out[0]), float(self.arrays.out[1])

    # --- SB3 protocol ---------------------------------------------------------------------
    def learn(
        self,
        total_timesteps: int,
        callback: Any = None,
        log_interval: int | None = 4,
        tb_log_name: str = "FACL",
        reset_num_timesteps: bool = False,
        progress_bar: bool = False,
    ) -> FACL:
        """Learn for ``total_timesteps`` env steps on :attr:`env`; returns self.

        Args:
            total_timesteps: env steps to take in this call.
            callback: SB3's: a ``BaseCallback``, a list of them, a ``CallbackList``, or a
                function ``callback(locals_, globals_)`` that stops training by returning
                False; called as SB3's off-policy algorithms call them (the calls and the
                keys of ``locals_``: :mod:`facl_nav.agents.callbacks`).
            log_interval: record and dump the training log (:meth:`dump_logs`) at the end
                of every ``log_interval``-th episode (SB3's off-policy default, 4); None:
                never.
            tb_log_name: the TensorBoard run's name (with ``tensorboard_log``).
            reset_num_timesteps: set :attr:`num_timesteps`, the episode count and the
                ``rollout/*`` windows back to 0 first. False by default, unlike SB3: FACL's
                tables always carry on, and so does its step count.
            progress_bar: show a tqdm bar.

        Each call starts a new episode; the first reset of the env uses the agent's seed.
        Neither callbacks nor logging change what is learned (evaluations draw from
        :attr:`predict_rng`).
        """
        if self.env is None:
            raise RuntimeError("this agent has no env: pass one to FACL.load or set_env")
        total = int(total_timesteps)
        if total < 0:
            raise ValueError(f"total_timesteps must be >= 0, got {total_timesteps}")
        if log_interval is not None and int(log_interval) < 1:
            raise ValueError(f"log_interval must be >= 1 or None, got {log_interval}")
        hooks = as_callback(callback)
        if reset_num_timesteps:
            self.num_timesteps = 0
            self._episode_num = 0
            self.ep_info_buffer.clear()
            self.ep_success_buffer.clear()
        self._start_time = time.time_ns()
        self._num_timesteps_at_start = self.num_timesteps
        self._td_abs_sum, self._td_count = 0.0, 0
        if not self._custom_logger:
            self._logger = default_logger(
                self.verbose, self.tensorboard_log, tb_log_name, reset_num_timesteps
            )
        track = log_interval is not None and writes_anything(self._logger)
        env = self.env
        bar = None
        end_at, shown = self.num_timesteps + total, 0
        if progress_bar:
            from tqdm.auto import tqdm

            bar = tqdm(total=total, unit="step", desc=f"FACL {self.env_id or self.task_name}")
        try:
            seed = None if self._env_seeded else self.seed
            obs, info = env.reset(seed=seed)
            self._env_seeded = True
            action = self.begin(obs)
            if hooks is not None:
                hooks.init_callback(self)
                hooks.on_training_start(
                    {
                        "self": self, "total_timesteps": end_at, "callback": hooks,
                        "log_interval": log_interval, "tb_log_name": tb_log_name,
                        "reset_num_timesteps": reset_num_timesteps, "progress_bar": progress_bar,
                    },
                    globals(),
                )  # fmt: skip
                hooks.on_rollout_start()
            scal = self.arrays.scal
            ep_return, ep_len = 0.0, 0
            in_rollout = True
            for t in range(total):
                executed = action
                obs, reward, terminated, truncated, info = env.step(action)
                self.num_timesteps += 1
                ep_return += float(reward)
                ep_len += 1
                action = self.step(reward, obs, terminated, truncated)
                if track:
                    self._td_abs_sum += abs(scal[1])
                    self._td_count += 1
                if action is None:
                    self._record_episode(ep_return, ep_len, info)
                if hooks is not None:
                    hooks.update_locals(
                        step_locals(self, env, hooks, end_at, log_interval, executed, obs,
                                    reward, terminated, truncated, info, action)
                    )  # fmt: skip
                    if not hooks.on_step():
                        in_rollout = False  # SB3 skips on_rollout_end when a callback stops
                        break
                if action is None:
                    if track and self._episode_num % log_interval == 0:
                        self.dump_logs()
                    if hooks is not None:
                        hooks.on_rollout_end()
                    in_rollout = False
                    ep_return, ep_len = 0.0, 0
                    if t + 1 < total:
                        obs, info = env.reset()
                        action = self.begin(obs)
                        in_rollout = True
                        if hooks is not None:
                            hooks.on_rollout_start()
                if bar is not None and (t + 1 - shown >= 1000 or t + 1 == total):
                    bar.update(t + 1 - shown)
                    shown = t + 1
            if hooks is not None:
                if in_rollout:
                    hooks.on_rollout_end()
                hooks.on_training_end()
        finally:
            if bar is not None:  # a callback's stop: show the steps taken, not the last 1000
                bar.update(max(0, self.num_timesteps - (end_at - total) - shown))
                bar.close()
            self._in_episode = False
        return self

    def _record_episode(self, ep_return: float, ep_len: int, info: dict[str, Any]) -> None:
        """Keep a finished episode in :attr:`episodes` and SB3's windows."""
        episode = {
            "r": ep_return,
            "l": ep_len,
            "t": self.num_timesteps,
            "is_success": bool(info.get("is_success", False)),
            "collision": bool(info.get("collision", False)),
        }
        self.episodes.append(episode)
        self.ep_info_buffer.append(episode)
        self.ep_success_buffer.append(episode["is_success"])
        self._episode_num += 1

    def predict(
        self,
        observation: Any,
        state: Any = None,
        episode_start: Any = None,
        deterministic: bool = False,
    ) -> tuple[np.ndarray, Any]:
        """The action for one observation ``(obs_dim,)`` or a batch ``(n, obs_dim)``.

        ``deterministic=True`` is the greedy policy, read as :attr:`FACLParams.greedy_readout`
        says (the paper's: each rule's best-quality action, summed by (4)); otherwise the
        election adds the exploration terms (21)-(24) (counts are read, not changed), drawn
        from :attr:`predict_rng`, not from the training stream. Returns
        ``(action, state)`` with action ``(act_dim,)`` or ``(n, act_dim)`` float32 and
        ``state``. Nothing is learned.

        ``state`` and ``episode_start`` are SB3's: the ``"committed"`` greedy readout keeps
        one number per row, the turn direction it holds, the ``"escape"`` readout three
        (``(n, 3)``: held direction, escape direction, hit distance in m; see
        :mod:`facl_nav.agents.commitment`);
        pass the returned ``state`` back with the next observations of the same episodes,
        and ``episode_start`` (one bool per row) True at an episode's first step (None at
        the first call is the start of every row). Any other readout, a task without front
        sonars, or ``deterministic=False`` passes ``state`` through unchanged.

        The plain loop, ``action, _ = model.predict(obs, deterministic=True)`` on one
        unbatched observation with no state, is safe: the model then keeps that episode's
        state itself and starts it afresh when ``episode_start`` is True or when ``obs`` is
        not the next of the last one (the goal's distance jumped more than
        :data:`NEW_EPISODE_GOAL_JUMP_M` or its bearing more than
        :data:`NEW_EPISODE_BEARING_JUMP_RAD`, as at a reset; without a goal, the sonar
        groups more than :data:`NEW_EPISODE_SONAR_JUMP_M` in sum), or after
        :meth:`reset_state`. A new episode that starts where the last one ended, goal
        included, is not seen: pass ``episode_start=True`` at its first step, or the state.
        Batches and calls with a state never use the kept one.
        """
        plain = state is None and deterministic and self._stateful_readout()
        if plain and np.ndim(observation) == 1:  # the plain loop: the model keeps the state
            row = np.asarray(observation, dtype=np.float64)
            starts = episode_start is not None and bool(np.any(episode_start))
            if not (starts or self._looks_like_a_new_episode(row)):
                state, episode_start = self._plain_state, np.array([False])
            action, self._plain_state = self._predict_greedy_or_not(
                observation, state, episode_start, deterministic
            )
            self._plain_last = row
            return action, self._plain_state
        return self._predict_greedy_or_not(observation, state, episode_start, deterministic)

    def _predict_greedy_or_not(
        self, observation: Any, state: Any, episode_start: Any, deterministic: bool
    ) -> tuple[np.ndarray, Any]:
        readout = self.params.greedy_readout
        if deterministic and readout == "bug2" and self._commitment is not None:
            if self._commitment.goal_angle is not None:
                return self._bug_supervisor().predict(observation, state, episode_start, True)
            readout = "committed"  # without a goal, Bug2 has no m-line: the commitment
        return self._predict(observation, state, episode_start, deterministic, readout)

    def _stateful_readout(self) -> bool:
        """Does the greedy readout keep a state from step to step?"""
        return self._commitment is not None and self.params.greedy_readout in STATEFUL_READOUTS

    def _looks_like_a_new_episode(self, row: np.ndarray) -> bool:
        """Is ``row`` (one observation) not the next of the plain loop's last one? The
        goal's distance or bearing, or else the sonar groups, jumped farther than the
        robot moves in a control period (:data:`NEW_EPISODE_GOAL_JUMP_M`,
        :data:`NEW_EPISODE_BEARING_JUMP_RAD`, :data:`NEW_EPISODE_SONAR_JUMP_M`)."""
        last = self._plain_last
        if last is None or last.shape != row.shape:
            return True
        commit = self._commitment
        if commit.goal_angle is not None and commit.goal_distance is not None:
            jump = abs(row[commit.goal_distance] - last[commit.goal_distance])
            turn = abs(math.remainder(row[commit.goal_angle] - last[commit.goal_angle], math.tau))
            return jump > NEW_EPISODE_GOAL_JUMP_M or turn > NEW_EPISODE_BEARING_JUMP_RAD
        return float(np.abs(row - last).sum()) > NEW_EPISODE_SONAR_JUMP_M

    def reset_state(self) -> None:
        """Forget the state the plain loop's :meth:`predict` keeps (see there)."""
        self._plain_state, self._plain_last = None, None

    def _bug_supervisor(self) -> Any:
        """The ``"bug2"`` readout: Bug2's memory (:mod:`facl_nav.agents.supervisor`)
        around the committed readout of the rules."""
        if self._supervisor is None:
            from facl_nav.agents.supervisor import BugSupervisor
            from facl_nav.envs.tasks import make_task

            controller = _ReadoutPolicy(self, "committed")
            self._supervisor = BugSupervisor(controller, make_task(self.task_config))
        return self._supervisor

    def _predict(
        self, observation: Any, state: Any, episode_start: Any, deterministic: bool, readout: str
    ) -> tuple[np.ndarray, Any]:
        """:meth:`predict` with the greedy policy read by ``readout``."""
        batch, single = observation_batch(observation, len(self.observation_names))
        f, a = self.fis, self.arrays
        rules = np.zeros(f.n_slots, dtype=np.int64)
        phi = np.zeros(f.n_slots)
        elected = np.zeros(f.n_slots, dtype=np.int64)
        out = np.zeros(2)
        actions = np.empty((len(batch), self.action_dim), dtype=np.float32)
        consensus = deterministic and readout == "consensus"
        commit = self._commitment if readout in ("committed", "escape") else None
        committed = deterministic and commit is not None
        # the escape needs a goal; without one the escape readout is the committed one
        escaping = committed and readout == "escape" and commit.goal_angle is not None
        if committed:
            state = commit.start(state, episode_start, len(batch), escaping)
        for k, row in enumerate(batch):
            seen = commit.escape_row(row, state[k]) if escaping else row
            x = seen[self.obs_index]
            if consensus:
                nb_consensus(
                    x, f.peaks_flat, f.offsets, f.strides, a.q, rules, phi, self.actions, out
                )  # fmt: skip
                actions[k] = self._to_action(out)
                continue
            if deterministic:
                psi = np.ones(self._psi.shape)
            else:
                psi = self.predict_rng.standard_exponential(size=self._psi.shape)
            nb_act(
                x, f.peaks_flat, f.offsets, f.strides, a.q, a.counts, rules, phi, elected,
                out, psi, self.params.s_p, self._rho_tab, self.actions, bool(deterministic),
            )  # fmt: skip
            if escaping:
                out[0] = commit.escape_turn(row, seen, out[0], state[k], self.params.commit_front_m)
            elif committed:
                out[0], state[k] = commit.turn(row, out[0], state[k], self.params.commit_front_m)
            actions[k] = self._to_action(out)
        return (actions[0] if single else actions), state

    def value(self, observation: Any) -> float:
        """The critic's value (1) of one observation."""
        rules, phi = self.fis.fire(self._inputs(observation))
        return _ref_value(rules, phi, self.arrays.v)

    def greedy_actions(self) -> np.ndarray:
        """The best-quality action index of every rule (N,)."""
        return np.argmax(self.arrays.q, axis=1)

    # --- persistence ----------------------------------------------------------------------
    def _meta(self) -> dict[str, Any]:
        return {
            "format": "facl-nav FACL model",
            "format_version": FORMAT_VERSION,
            "task": self.task_name,
            "task_config": self.task_config.to_dict(),
            "env_id": self.env_id,
            "env_version": env_id_version(self.env_id),
            "observation_names": list(self.observation_names),
            "rotations": list(self.rotations),
            "translations": None if self.translations is None else list(self.translations),
            "fis": self.fis.to_dict(),
            "params": self.params.to_dict(),
            "seed": self.seed,
            "fast": self.fast,
            "num_timesteps": self.num_timesteps,
            "episodes": len(self.episodes),
            "rng_state": self.rng.bit_generator.state,
            "psi_index": self._psi.index,
            "env_seeded": self._env_seeded,
            "saved_at": time.strftime("%Y-%m-%dT%H:%M:%S"),
        }

    def save(self, path: str | Path) -> Path:
        """Save to ``path`` (``.npz`` appended if missing: SB3's ``CheckpointCallback``
        path ``rl_model_N_steps.zip`` gives ``rl_model_N_steps.zip.npz``, which
        :meth:`load` finds by either name): numpy arrays and a JSON header, no pickle.
        The header carries the task's settings (``task_config``, the dict of
        :attr:`task_config`), the env id and its version, so that :meth:`load` and
        ``facl-nav run`` rebuild the task the policy learned. Returns the path written."""
        path = Path(path)
        if path.suffix != ".npz":
            path = path.with_name(path.name + ".npz")
        path.parent.mkdir(parents=True, exist_ok=True)
        arrays = {name: getattr(self.arrays, name) for name in LearnerArrays.SAVED}
        arrays["psi_buffer"] = self._psi.buffer
        arrays["meta"] = np.array(json.dumps(self._meta()))
        with open(path, "wb") as fh:
            np.savez(fh, **arrays)
        return path

    @classmethod
    def load(cls, path: str | Path, env: gym.Env | None = None, **kwargs: Any) -> FACL:
        """Load a model saved by :meth:`save`, with its :attr:`task_config`. ``env``
        (optional, either body) must have the same task config (behaviour, version,
        observation layout, reward options). ``kwargs`` may be ``fast``, ``verbose`` and
        ``tensorboard_log`` (as in the constructor; not saved with the model) and
        ``device`` (SB3's; ignored: FACL runs on the CPU). ``path``
        may also be given without its ``.npz`` (as SB3's callbacks name their files).

        A format-1 file (saved before the header carried the task's settings) is read as
        the version-0 task of its behaviour with the observation layout its header names
        (``include_raw_sonar`` if it has the raw sonars) and every other option at its
        version-0 default: what ``gym.make`` of its v0 id gave. A format-1 model trained
        with reward options passed to ``gym.make`` therefore loads as the paper's task. An
        option added to :class:`~facl_nav.envs.task_config.TaskConfig` after a file was
        saved takes its paper value (the behaviour before the option existed).

        Raises :class:`FACLFileError` for a missing, corrupt or foreign file, or an env
        whose task config differs from the model's (the message names the fields).
        """
        unknown = set(kwargs) - set(_LOAD_KEYWORDS)
        if unknown:
            raise TypeError(
                f"FACL.load takes only {', '.join(_LOAD_KEYWORDS)} as keywords,"
                f" got {sorted(unknown)}"
            )
        path = Path(path)
        if not path.exists() and path.with_name(path.name + ".npz").exists():
            path = path.with_name(path.name + ".npz")
        content, meta = _read_model_file(path)
        config = _saved_task_config(meta, path)
        if env is not None:
            _check_compatible(_env_spec(env), config, meta["observation_names"], str(path))
        spec = {
            "task": meta["task"],
            "task_config": config,
            "env_id": meta["env_id"],
            "observation_names": meta["observation_names"],
            "rotations": meta["rotations"],
            "translations": meta["translations"],
        }
        agent = cls.__new__(cls)
        try:
            agent._setup(
                spec,
                meta["seed"],
                GridFIS.from_dict(meta["fis"]),
                kwargs.get("fast", meta.get("fast", True)),
                meta["params"],
            )
            for name in LearnerArrays.SAVED:
                ref = getattr(agent.arrays, name)
                arr = content[name]
                if arr.shape != ref.shape or arr.dtype != ref.dtype:
                    raise FACLFileError(
                        f"{path}: array {name!r} has shape {arr.shape} {arr.dtype},"
                        f" expected {ref.shape} {ref.dtype}"
                    )
                if arr.dtype.kind == "f" and not np.all(np.isfinite(arr)):
                    raise FACLFileError(
                        f"{path}: array {name!r} has {int(np.sum(~np.isfinite(arr)))}"
                        " non-finite values (NaN or infinity); a model must be finite"
                    )
                ref[...] = arr
            psi = content["psi_buffer"]
            if psi.ndim != 3 or psi.shape[1:] != agent._psi.shape:
                raise FACLFileError(f"{path}: psi buffer has shape {psi.shape}")
            if psi.dtype.kind != "f" or not np.all(np.isfinite(psi)):
                raise FACLFileError(f"{path}: psi buffer is not finite floats")
            agent._psi.buffer = psi.astype(np.float64)
            agent._psi.index = int(meta["psi_index"])
            agent.rng.bit_generator.state = meta["rng_state"]
            agent.num_timesteps = int(meta["num_timesteps"])
            agent._env_seeded = bool(meta.get("env_seeded", False))
        except FACLFileError:
            raise
        except (KeyError, TypeError, ValueError) as exc:
            raise FACLFileError(f"{path} is a damaged FACL model: {exc!r}") from exc
        agent._setup_logging(kwargs.get("verbose", 0), kwargs.get("tensorboard_log"), 100)
        agent.env = env
        return agent

    def __repr__(self) -> str:
        return (
            f"FACL({self.task_name}, {self.fis.n_rules} rules x {self.n_actions} actions,"
            f" {self.num_timesteps} steps, fast={self.fast})"
        )


def _action_table(rotations: tuple[float, ...], translations: tuple[float, ...] | None):
    """(J, 2) array of (rotation deg/s, translation mm/s); translation 0 with the frontal
    law. Goal seeking: index 3 * i_rot + i_trans, as Task.discrete_command."""
    if translations is None:
        return np.array([[r, 0.0] for r in rotations], dtype=np.float64)
    return np.array([[r, t] for r in rotations for t in translations], dtype=np.float64)


def _env_spec(env: gym.Env | None) -> dict[str, Any]:
    """What FACL needs to know of a facl-nav env; clear errors for anything else."""
    from facl_nav.envs.tasks import Task

    if env is None:
        raise TypeError("FACL needs an env; use FACL.load(path) to use a model without one")
    task = getattr(getattr(env, "unwrapped", None), "task", None)
    if not isinstance(task, Task):
        raise TypeError(
            "FACL works on facl-nav envs (env.unwrapped.task is a facl_nav Task), got"
            f" {type(getattr(env, 'unwrapped', env)).__name__}"
        )
    if not isinstance(env.action_space, gym.spaces.Box):
        raise TypeError(
            "FACL outputs the continuous global action (4): make the env with"
            f" action_type='continuous' (its action space is {env.action_space})"
        )
    obs_space = env.observation_space
    names = task.observation_names
    if not isinstance(obs_space, gym.spaces.Box) or obs_space.shape != (len(names),):
        raise TypeError(
            f"FACL reads the task's observation {names}; the env's observation space is"
            f" {obs_space} (an observation wrapper changed it?)"
        )
    spec = getattr(env, "spec", None) or getattr(env.unwrapped, "spec", None)
    return {
        "task": task.name,
        "task_config": task.config,
        "env_id": getattr(spec, "id", None),
        "observation_names": names,
        "rotations": task.rotations_deg_s,
        "translations": task.translations_mm_s,
    }


def _check_compatible(spec: dict[str, Any], config: Any, names: Any, what: str) -> None:
    """FACLFileError unless the env's task config (and observation) is the model's."""
    env_config = spec["task_config"]
    differ = config.differences(env_config)
    if differ or tuple(spec["observation_names"]) != tuple(names):
        parts = [f"{'task' if k == 'name' else k} (model {a!r}, env {b!r})" for k, (a, b) in
                 differ.items()]  # fmt: skip
        if tuple(spec["observation_names"]) != tuple(names):
            parts.append(f"observation (model {tuple(names)}, env"
                         f" {tuple(spec['observation_names'])})")  # fmt: skip
        raise FACLFileError(
            f"{what} was made for the task {config.label}; the env's task is"
            f" {env_config.label}: they differ in {', '.join(parts)}. Make the env with"
            " task_config=<the model's task_config>"
        )


#: The header keys every model file has (format 2 adds ``task_config`` and ``env_id``), with
#: the JSON types they must have.
_HEADER_KEYS: dict[str, tuple[type, ...]] = {
    "task": (str,),
    "observation_names": (list,),
    "rotations": (list,),
    "translations": (list, type(None)),
    "fis": (dict,),
    "params": (dict,),
    "seed": (int, type(None)),
    "num_timesteps": (int,),
    "rng_state": (dict,),
    "psi_index": (int,),
}
_HEADER_KEYS_V2: dict[str, tuple[type, ...]] = {
    "task_config": (dict,),
    "env_id": (str, type(None)),
}
_ARRAY_KEYS = (*LearnerArrays.SAVED, "psi_buffer")
#: The first bytes of a zip archive (an ``.npz`` file is one).
_ZIP_MAGIC = b"PK\x03\x04"


def _read_model_file(path: Path) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """The arrays and the JSON header of a model file, checked whole (keys, JSON types,
    format); :class:`FACLFileError` says what is missing or wrong."""
    try:
        with open(path, "rb") as fh:
            magic = fh.read(4)
    except FileNotFoundError:
        raise FACLFileError(f"no FACL model at {path}") from None
    except OSError as exc:
        raise FACLFileError(f"cannot read {path}: {exc.strerror or exc}") from exc
    if magic != _ZIP_MAGIC:
        raise FACLFileError(
            f"{path} is not a FACL model file (a FACL model is an .npz archive written by"
            " FACL.save)"
        )
    try:
        with np.load(path, allow_pickle=False) as data:
            content = {k: data[k] for k in data.files}
        meta = json.loads(str(content.pop("meta")))
    except (OSError, ValueError, KeyError, zipfile.BadZipFile, EOFError) as exc:
        reason = "it has no header" if isinstance(exc, KeyError) else type(exc).__name__
        raise FACLFileError(f"{path} is not a readable FACL model ({reason})") from exc
    if not isinstance(meta, dict) or meta.get("format") != "facl-nav FACL model":
        raise FACLFileError(f"{path} is not a FACL model file")
    if meta.get("format_version") not in READABLE_FORMATS:
        raise FACLFileError(
            f"{path} has model format {meta.get('format_version')!r};"
            f" this version reads {READABLE_FORMATS}"
        )
    wanted = {**_HEADER_KEYS, **(_HEADER_KEYS_V2 if meta["format_version"] >= 2 else {})}
    missing = [k for k in wanted if k not in meta]
    if missing:
        raise FACLFileError(f"{path} is a damaged FACL model: its header lacks {missing}")
    wrong = [
        f"{k} ({type(meta[k]).__name__})"
        for k, types in wanted.items()
        if not isinstance(meta[k], types) or isinstance(meta[k], bool)
    ]
    if wrong:
        raise FACLFileError(
            f"{path} is a damaged FACL model: header fields of the wrong type: {wrong}"
        )
    absent = [k for k in _ARRAY_KEYS if k not in content]
    if absent:
        raise FACLFileError(f"{path} is a damaged FACL model: it lacks the arrays {absent}")
    return content, meta


def _saved_task_config(meta: dict[str, Any], path: Path) -> Any:
    """The task config of a model header (format 1: its v0 task, see :meth:`FACL.load`)."""
    from facl_nav.envs.task_config import TaskConfig, TaskConfigError

    names = meta.get("observation_names", [])
    try:
        if meta["format_version"] == 1:
            return TaskConfig.make(meta["task"], 0, include_raw_sonar="sonar0" in names)
        config = TaskConfig.from_dict(meta["task_config"], missing="paper")
    except (KeyError, TypeError, TaskConfigError) as exc:
        raise FACLFileError(f"{path} has no valid task settings: {exc}") from exc
    if config.name != meta.get("task"):
        raise FACLFileError(
            f"{path}: its task config is {config.name!r} but its task is {meta.get('task')!r}"
        )
    return config


def replace_params(params: FACLParams, **changes: Any) -> FACLParams:
    """A copy of ``params`` with some fields changed (validated)."""
    return replace(params, **changes)
