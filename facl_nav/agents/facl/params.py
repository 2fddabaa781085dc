"""FACL's parameters: :class:`FACLParams`, the presets of each behaviour and task version
(:data:`PRESETS`, :func:`preset`), the readouts' names and the directed-exploration table."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields, replace
from typing import Any

import numpy as np

from facl_nav.agents.commitment import COMMIT_FRONT_M
from facl_nav.agents.facl import kernels as slots

#: Number of elections after which the directed-exploration term (24) is taken as 0.
DIRECTED_HORIZON = 64
#: How the greedy policy reads the rules (:attr:`FACLParams.greedy_readout`).
GREEDY_READOUTS = ("weighted", "consensus", "committed", "escape", "bug2")
#: The greedy readouts that keep a state from step to step (:meth:`FACL.predict`).
STATEFUL_READOUTS = ("committed", "escape", "bug2")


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
        P = np.empty(slots._P_SIZE, dtype=np.float64)
        P[slots._P_GAMMA] = self.gamma
        P[slots._P_GL] = self.gamma * self.lam
        P[slots._P_GLA] = self.gamma * self.lam_actor
        P[slots._P_GRHO] = self.gamma * self.rho if self.residual else 0.0
        P[slots._P_SP] = self.s_p
        P[slots._P_KAPPA] = self.dbd_kappa
        P[slots._P_DEC] = 1.0 - self.dbd_decrease
        P[slots._P_AVG] = self.dbd_average
        P[slots._P_1MAVG] = 1.0 - self.dbd_average
        P[slots._P_BMIN] = self.beta_min
        P[slots._P_BMAX] = self.beta_max
        P[slots._P_FLOOR] = self.trace_floor
        P[slots._P_ALR] = self.actor_lr
        P[slots._P_DBD] = 1.0 if self.delta_bar_delta else 0.0
        return P

    def to_dict(self) -> dict[str, Any]:
        """The parameters as a JSON-friendly dict (field name -> value), as a model's
        header saves them."""
        return asdict(self)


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


def replace_params(params: FACLParams, **changes: Any) -> FACLParams:
    """A copy of ``params`` with some fields changed (validated)."""
    return replace(params, **changes)
