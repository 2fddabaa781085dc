"""FACL's time step compiled with numba (``FACL(..., fast=True)``, the default).

Each kernel is the twin of a plain-numpy function of :mod:`facl_nav.agents.facl.reference`
(whose docstring lists the paper's equations; their numbers are written next to the code
here too) and computes the same floats: the firing rules are summed slot by slot in the
same order. The kernels
take the learner's arrays one by one (numba compiles no dataclass) and the parameters as the
float64 vector ``P`` of :meth:`FACLParams.kernel_vector
<facl_nav.agents.facl.params.FACLParams.kernel_vector>`, read through the ``_P_*`` slots.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from facl_nav.agents.fis import fire_kernel

# The slots of FACLParams.kernel_vector(), the vector P that both step functions (reference
# and numba) read; numba compiles these module constants in as constants. They stand in this
# file because numba's cache (cache=True) is renewed only when the file of the compiled
# function changes: slots defined in another file could be renumbered under stale kernels.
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
