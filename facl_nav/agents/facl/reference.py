"""FACL's time step in plain numpy, the readable reference (``FACL(..., fast=False)``).

The learner is a zero-order Takagi-Sugeno system (:mod:`facl_nav.agents.fis`) whose rule
``i`` holds a critic conclusion ``v[i]`` and a quality ``q[i, u]`` for each of the ``J``
discrete actions ``u`` shared by all rules. One time step, with the paper's equation
numbers (also written next to the code that implements each of them, here and in the numba
twins of :mod:`facl_nav.agents.facl.kernels`):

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

:class:`LearnerArrays` holds the learner's state that both implementations update in place.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from facl_nav.agents.facl.kernels import (
    _P_1MAVG,
    _P_ALR,
    _P_AVG,
    _P_BMAX,
    _P_BMIN,
    _P_DBD,
    _P_DEC,
    _P_FLOOR,
    _P_GAMMA,
    _P_GL,
    _P_GLA,
    _P_GRHO,
    _P_KAPPA,
    _P_SP,
)
from facl_nav.agents.facl.params import DIRECTED_HORIZON
from facl_nav.agents.fis import GridFIS


def random_exploration(q: np.ndarray, psi: np.ndarray, s_p: float) -> np.ndarray:
    """The random exploration term eta = s_f psi of one rule, (21)-(22).

    ``q`` (J,) the rule's qualities, ``psi`` (J,) positive Exp(1) draws. The largest entry
    of the result is ``s_p (max q - min q)`` unless all qualities are equal (then psi).
    """
    qmax, qmin = float(np.max(q)), float(np.min(q))
    s_f = 1.0 if qmax == qmin else s_p * (qmax - qmin) / float(np.max(psi))  # (21)
    return s_f * psi  # (22)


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


def consensus_action(fis: GridFIS, q: np.ndarray, actions: np.ndarray, x: np.ndarray) -> int:
    """The numpy reference of :func:`nb_consensus`: the index of the candidate action with
    the largest phi-weighted quality over the rules firing at ``x``."""
    rules, phi = fis.active(x)
    return int(np.argmax(phi @ q[rules]))
