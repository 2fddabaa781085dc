"""Zero-order Takagi-Sugeno fuzzy inference over a grid rule base (the paper's section 2).

Each input has a *strong partition*: ``m`` fuzzy sets given by their peaks
``c_0 < c_1 < ... < c_{m-1}`` (in the input's unit: m or rad). The first set is a trapezoid
shoulder equal to 1 on ``(-inf, c_0]``, the last one a shoulder equal to 1 on
``[c_{m-1}, +inf)``, every inner set a triangle with its feet on the neighbouring peaks.
Between two peaks exactly two sets are non-zero and they sum to 1, so the memberships sum
to 1 everywhere; an input outside ``[c_0, c_{m-1}]`` is clipped to that range (it sits on
a shoulder).

The rule base is the grid of all combinations of sets (``prod(m_j)`` rules, rule index
row-major: the last input varies fastest). A rule's truth value is the product of its
memberships, and the vector of truth values is normalised to sum to 1 (``phi`` of the
paper). With a strong partition at most two sets per input are non-zero, so at most ``2^n``
rules fire: :meth:`GridFIS.fire` computes only those, in a fixed set of ``2^n`` *slots*
(slot ``s`` takes the upper of the two candidate sets of input ``j`` when bit ``j`` of ``s``
is set). Slots whose truth value is 0 (an input exactly on a peak, or clipped) are kept
with ``phi = 0`` so that the slot layout never changes; :meth:`GridFIS.active` drops them.

Two implementations give bit-identical results: :meth:`GridFIS.fire` in numpy (the
readable reference) and :func:`fire_kernel`, a numba function used by the fast FACL path.
Both multiply the memberships input by input and sum the truth values slot by slot, in the
same order.

The partitions of the three behaviours follow the paper's counts (section 4): goal seeking
3 x 2 = 6 rules, obstacle avoidance 3^4 = 81 rules, fusion 3, 2, 2, 3, 3, 2 = 216 rules.
The paper's figures 3 and 6 show their shapes but not their numbers; the peaks chosen here
are in :data:`BREAKPOINTS` with the reasons next to them. :func:`plot_partitions` draws them.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numba import njit


@dataclass(frozen=True)
class Partition:
    """A strong fuzzy partition of one input.

    Attributes:
        name: the input's name, as in ``Task.observation_names``.
        peaks: the sets' peaks, strictly increasing, in ``unit``.
        labels: one name per set (``near``, ``far``, ...).
        unit: the unit of the input and of the peaks (``m`` or ``rad``).
    """

    name: str
    peaks: tuple[float, ...]
    labels: tuple[str, ...]
    unit: str = ""

    def __post_init__(self) -> None:
        peaks = tuple(float(p) for p in self.peaks)
        object.__setattr__(self, "peaks", peaks)
        object.__setattr__(self, "labels", tuple(str(s) for s in self.labels))
        if len(peaks) < 2:
            raise ValueError(f"partition {self.name!r} needs at least 2 sets, got {len(peaks)}")
        if not all(math.isfinite(p) for p in peaks):
            raise ValueError(f"partition {self.name!r} has a non-finite peak: {peaks}")
        if any(b <= a for a, b in itertools.pairwise(peaks)):
            raise ValueError(f"partition {self.name!r}: peaks must strictly increase, got {peaks}")
        if len(self.labels) != len(peaks):
            raise ValueError(
                f"partition {self.name!r}: {len(self.labels)} labels for {len(peaks)} sets"
            )

    @property
    def size(self) -> int:
        """Number of fuzzy sets."""
        return len(self.peaks)

    def locate(self, x: float) -> tuple[int, float]:
        """The lower of the two candidate sets for ``x`` and its membership.

        Returns ``(k, w)`` with ``0 <= k <= m - 2``: set ``k`` has membership ``w`` and set
        ``k + 1`` has ``1 - w``; every other set is 0. ``x`` is clipped to the peaks' range.
        """
        c = self.peaks
        x = min(max(float(x), c[0]), c[-1])
        k = 0
        while k < len(c) - 2 and x >= c[k + 1]:
            k += 1
        return k, (c[k + 1] - x) / (c[k + 1] - c[k])

    def memberships(self, x: float) -> np.ndarray:
        """The membership of ``x`` in every set (shape ``(m,)``, sums to 1)."""
        k, w = self.locate(x)
        mu = np.zeros(self.size)
        mu[k] = w
        mu[k + 1] = 1.0 - w
        return mu

    def to_dict(self) -> dict[str, Any]:
        """Plain-data form (JSON)."""
        return {
            "name": self.name,
            "peaks": list(self.peaks),
            "labels": list(self.labels),
            "unit": self.unit,
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Partition:
        """Inverse of :meth:`to_dict`."""
        return cls(data["name"], tuple(data["peaks"]), tuple(data["labels"]), data.get("unit", ""))


class GridFIS:
    """A zero-order Takagi-Sugeno system over the grid of its inputs' partitions.

    Args:
        partitions: one :class:`Partition` per input, in input order.
    """

    def __init__(self, partitions: Sequence[Partition]) -> None:
        if not partitions:
            raise ValueError("a fuzzy system needs at least one input partition")
        self.partitions = tuple(partitions)
        names = [p.name for p in self.partitions]
        if len(set(names)) != len(names):
            raise ValueError(f"input names must be distinct, got {names}")
        self.n_inputs = len(self.partitions)
        self.sizes = np.array([p.size for p in self.partitions], dtype=np.int64)
        self.n_rules = int(np.prod(self.sizes))
        #: Rule-index stride of each input (row-major: the last input varies fastest).
        self.strides = np.ones(self.n_inputs, dtype=np.int64)
        for j in range(self.n_inputs - 2, -1, -1):
            self.strides[j] = self.strides[j + 1] * self.sizes[j + 1]
        #: Number of slots, the most rules that can fire at once: 2^n.
        self.n_slots = 2**self.n_inputs
        #: bits[s, j] is 1 when slot s takes the upper candidate set of input j.
        self.bits = (np.arange(self.n_slots)[:, None] >> np.arange(self.n_inputs)) & 1
        # Flat arrays for the numba kernel.
        self.peaks_flat = np.concatenate([np.asarray(p.peaks) for p in self.partitions])
        self.offsets = np.concatenate([[0], np.cumsum(self.sizes)]).astype(np.int64)

    @property
    def input_names(self) -> tuple[str, ...]:
        """The inputs' names, in order."""
        return tuple(p.name for p in self.partitions)

    def _check(self, x: Any) -> np.ndarray:
        arr = np.asarray(x, dtype=np.float64)
        if arr.shape != (self.n_inputs,):
            raise ValueError(
                f"the fuzzy system takes {self.n_inputs} inputs {self.input_names},"
                f" got shape {arr.shape}"
            )
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"fuzzy inputs must be finite, got {arr.tolist()}")
        return arr

    def fire(self, x: Any) -> tuple[np.ndarray, np.ndarray]:
        """The rules that may fire for input ``x`` and their normalised truth values.

        Returns ``(rules, phi)``, both of shape ``(2^n,)``: rule indices (distinct) and
        truth values (``phi >= 0``, summing to 1; some may be 0, see the module docstring).
        """
        x = self._check(x)
        rules = np.zeros(self.n_slots, dtype=np.int64)
        phi = np.ones(self.n_slots)
        for j, part in enumerate(self.partitions):
            k, w = part.locate(x[j])
            upper = self.bits[:, j]
            rules += (k + upper) * self.strides[j]
            phi = phi * np.where(upper == 1, 1.0 - w, w)
        total = 0.0
        for s in range(self.n_slots):  # slot by slot, the kernel's order
            total += phi[s]
        return rules, phi / total

    def active(self, x: Any) -> tuple[np.ndarray, np.ndarray]:
        """Only the rules that fire (``phi > 0``) for ``x``: ``(rules, phi)``."""
        rules, phi = self.fire(x)
        keep = phi > 0
        return rules[keep], phi[keep]

    def truth_values(self, x: Any) -> np.ndarray:
        """The normalised truth value of every rule (shape ``(n_rules,)``), mostly zeros."""
        rules, phi = self.fire(x)
        full = np.zeros(self.n_rules)
        full[rules] = phi
        return full

    def rule_sets(self, rule: int) -> tuple[int, ...]:
        """The set index of each input in a rule."""
        if not 0 <= rule < self.n_rules:
            raise ValueError(f"rule {rule} out of range 0..{self.n_rules - 1}")
        return tuple(int(rule // s % m) for s, m in zip(self.strides, self.sizes))

    def rule_label(self, rule: int) -> str:
        """A readable premise, e.g. ``theta_rb is left AND rho_b is far``."""
        sets = self.rule_sets(rule)
        return " AND ".join(f"{p.name} is {p.labels[k]}" for p, k in zip(self.partitions, sets))

    def to_dict(self) -> dict[str, Any]:
        """Plain-data form (JSON)."""
        return {"partitions": [p.to_dict() for p in self.partitions]}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> GridFIS:
        """Inverse of :meth:`to_dict`."""
        return cls([Partition.from_dict(p) for p in data["partitions"]])

    def __repr__(self) -> str:
        sizes = " x ".join(str(int(m)) for m in self.sizes)
        return f"GridFIS({sizes} = {self.n_rules} rules, inputs {self.input_names})"


@njit(cache=True)
def fire_kernel(
    x: np.ndarray,
    peaks: np.ndarray,
    offsets: np.ndarray,
    strides: np.ndarray,
    rules: np.ndarray,
    phi: np.ndarray,
) -> None:
    """numba twin of :meth:`GridFIS.fire`: writes the slots' rules and phi in place.

    ``x`` (n,) float64 inputs; ``peaks``/``offsets`` the flat peaks and each input's start;
    ``strides`` (n,); ``rules`` (2^n,) int64 and ``phi`` (2^n,) float64 are the outputs.
    """
    n = x.shape[0]
    n_slots = rules.shape[0]
    for s in range(n_slots):
        rules[s] = 0
        phi[s] = 1.0
    for j in range(n):
        lo = offsets[j]
        m = offsets[j + 1] - lo
        xj = min(max(x[j], peaks[lo]), peaks[lo + m - 1])
        k = 0
        while k < m - 2 and xj >= peaks[lo + k + 1]:
            k += 1
        w = (peaks[lo + k + 1] - xj) / (peaks[lo + k + 1] - peaks[lo + k])
        for s in range(n_slots):
            if (s >> j) & 1:
                rules[s] += (k + 1) * strides[j]
                phi[s] = phi[s] * (1.0 - w)
            else:
                rules[s] += k * strides[j]
                phi[s] = phi[s] * w
    total = 0.0
    for s in range(n_slots):
        total += phi[s]
    for s in range(n_slots):
        phi[s] = phi[s] / total


# --- the behaviours' partitions ----------------------------------------------------------

_DEG = math.pi / 180.0

#: The peaks of every input (m or rad), per set; the choices and their reasons:
#:
#: * ``theta_rb`` (goal bearing, rad, + on the left), right / ahead / left. Goal seeking:
#:   peaks at -1, 0, +1 deg, the reward's "aligned" band: outside it every step that moves
#:   is punished and turning on the spot towards the goal is paid, so the side rules (turn,
#:   do not move) own everything beyond 1 deg and the "ahead" rule (move) only the band
#:   where moving is paid. (Measured: with peaks at 10 deg the "ahead" rule learned to stop,
#:   since most of its support punishes moving.) Fusion: peaks at -45, 0, +45 deg. The
#:   frontal law never stops the robot, so the fused goal term pays only alignment within
#:   1 deg; a wide "ahead" set gives the critic a value that grows as the robot turns
#:   towards the goal, the only signal that rewards turning before the 1 deg band.
#: * ``rho_b`` (goal distance, m). Goal seeking: near / far at 0.2 and 0.4 m, around the
#:   goal radius (0.3 m), which is also where the reward switches from "far" to "close".
#:   Outside that radius the paper's reward does not depend on the distance, so rules that
#:   split the field by distance only split the data; worse, rules that know "near the
#:   goal" learn the paper's reward optimum there, which is not to arrive: creeping aligned
#:   earns +1 a step while the terminal goal is worth 0. (Measured, 10 seeds x 20,000
#:   steps, critic rates of 0.05-0.5: with peaks at 0.5 / 3 m or 0.3 / 0.8 m, 4-5 seeds
#:   slow down short of the goal, near rules electing no translation or a drift out of
#:   the 1-degree band, and never arrive; with 0.2 / 0.4 m, whose near rules fire only in
#:   the last 0.1 m, one seed.) Fusion: near / far at 0.5 and 3 m.
#: * avoidance side groups ``min_d90_d50``, ``min_g90_g50`` (m): near / medium / far at
#:   0.35, 0.8 and 1.6 m. A side sonar reads about 0.11 m at contact; at 0.35 m/s and
#:   20 deg/s the turning radius is 1 m, so reactions start near 1.6 m.
#: * avoidance front groups ``min_d30_d10``, ``min_g10_g30`` (m): near / medium / far at
#:   0.4, 1.0 and 2.0 m: the translation law stops at 0.25 m and is at full speed from
#:   1 m, and an obstacle ahead must be seen a turning radius before.
#: * fusion fronts (2 sets): near / far at 0.5 and 1.8 m; fusion sides (3 sets) as in
#:   avoidance. Beyond the far peaks both sides look alike to the rules, so there the
#:   goal term of the fused reward decides.
BREAKPOINTS: dict[str, dict[str, tuple[float, ...]]] = {
    "goal_seeking": {
        "theta_rb": (-1 * _DEG, 0.0, 1 * _DEG),
        "rho_b": (0.2, 0.4),
    },
    "obstacle_avoidance": {
        "min_d90_d50": (0.35, 0.8, 1.6),
        "min_d30_d10": (0.4, 1.0, 2.0),
        "min_g10_g30": (0.4, 1.0, 2.0),
        "min_g90_g50": (0.35, 0.8, 1.6),
    },
    "fused": {
        "min_d90_d50": (0.35, 0.8, 1.6),
        "min_d30_d10": (0.5, 1.8),
        "min_g10_g30": (0.5, 1.8),
        "min_g90_g50": (0.35, 0.8, 1.6),
        "theta_rb": (-45 * _DEG, 0.0, 45 * _DEG),
        "rho_b": (0.5, 3.0),
    },
}

#: Peaks of version 1 of a task that differ from :data:`BREAKPOINTS` (the FACL preset of the
#: ``-v1`` ids), each measured in benchmarks/RESULTS.md (issue-12 ablations). Fusion fronts
#: at 0.4 / 0.8 m: with the v1 avoidance range (0.8 m ahead) the two front sets change over
#: where the reward does; the project's hand-written rule projected on the 216 rules (each
#: rule electing the rule's action at its peaks) reaches 65 % on 100 maps with the
#: paper-shaped 0.5 / 1.8 m fronts and 88 % with 0.4 / 0.8 m. Fusion bearing sets at -25 /
#: 0 / 25 deg instead of 45: the turn towards the goal saturates at 25 deg of bearing.
#: Fusion side sets at 0.3 / 0.6 / 1.2 m instead of 0.35 / 0.8 / 1.6 m: the v1 avoidance
#: range (0.45 m aside) falls between near and medium, and the side rules split the 1.2 m
#: a robot needs to turn past an obstacle beside it (the rule projected: 88 % -> 91 % on 100
#: maps of seeds 200000-200099, benchmarks/screens/rule_projection.py; FACL, 10 seeds x 100
#: held-out maps: median 79.5 % -> 83.5 %, worst seed 71 -> 79 %).
VERSION_PEAKS: dict[tuple[str, int], dict[str, tuple[float, ...]]] = {
    ("fused", 1): {
        "min_d90_d50": (0.3, 0.6, 1.2),
        "min_d30_d10": (0.4, 0.8),
        "min_g10_g30": (0.4, 0.8),
        "min_g90_g50": (0.3, 0.6, 1.2),
        "theta_rb": (-25 * _DEG, 0.0, 25 * _DEG),
    },
}

#: The fusion's version 2 (the faster action) keeps v1's partitions.
VERSION_PEAKS[("fused", 2)] = dict(VERSION_PEAKS[("fused", 1)])

_LABELS = {2: ("near", "far"), 3: ("near", "medium", "far")}
_UNITS = {"theta_rb": "rad"}


def _labels(name: str, m: int) -> tuple[str, ...]:
    if name == "theta_rb":
        return ("right", "ahead", "left")
    return _LABELS[m]


def make_fis(
    task: str, overrides: dict[str, Sequence[float]] | None = None, version: int = 0
) -> GridFIS:
    """The fuzzy system of a behaviour (``goal_seeking``, ``obstacle_avoidance``, ``fused``)
    for a task version (:data:`VERSION_PEAKS` changes some peaks of version 1).

    ``overrides`` maps an input name to other peaks (same unit); the number of peaks may
    differ from the paper's (labels are then ``s0, s1, ...``).
    """
    if task not in BREAKPOINTS:
        raise ValueError(f"unknown task {task!r}; allowed: {', '.join(BREAKPOINTS)}")
    table = {**BREAKPOINTS[task], **VERSION_PEAKS.get((task, version), {})}
    for name, peaks in (overrides or {}).items():
        if name not in table:
            raise ValueError(f"task {task!r} has no input {name!r}; inputs: {', '.join(table)}")
        table[name] = tuple(float(p) for p in peaks)
    parts = []
    for name, peaks in table.items():
        default = BREAKPOINTS[task][name]
        labels = (
            _labels(name, len(peaks))
            if len(peaks) == len(default)
            else tuple(f"s{i}" for i in range(len(peaks)))
        )
        parts.append(Partition(name, peaks, labels, _UNITS.get(name, "m")))
    return GridFIS(parts)


def plot_partitions(fis: GridFIS, path: str | Path | None = None, title: str = "") -> Any:
    """Draw each input's memberships (one panel per input); save to ``path`` if given.

    Returns the matplotlib figure. Angles are drawn in degrees.
    """
    import matplotlib

    if path is not None:
        matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    n = fis.n_inputs
    cols = min(n, 3)
    rows = math.ceil(n / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 2.8 * rows), squeeze=False)
    for ax, part in zip(axes.flat, fis.partitions):
        c = np.asarray(part.peaks)
        span = c[-1] - c[0]
        xs = np.linspace(c[0] - 0.25 * span, c[-1] + 0.25 * span, 400)
        scale, unit = (180.0 / math.pi, "deg") if part.unit == "rad" else (1.0, part.unit)
        mus = np.array([part.memberships(x) for x in xs])
        for k, label in enumerate(part.labels):
            ax.plot(xs * scale, mus[:, k], label=label)
        ax.plot(xs * scale, mus.sum(axis=1), "k:", lw=1, label="sum")
        ax.set_xlabel(f"{part.name} ({unit})")
        ax.set_ylim(-0.05, 1.1)
        ax.set_ylabel("membership")
        ax.legend(fontsize=7, loc="center right")
    for ax in list(axes.flat)[n:]:
        ax.axis("off")
    fig.suptitle(title or f"{fis!r}", fontsize=9)
    fig.tight_layout()
    if path is not None:
        fig.savefig(path, dpi=110)
        plt.close(fig)
    return fig
