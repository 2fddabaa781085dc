"""The package's one angle wrapper, and that no module wraps angles its own way."""

from __future__ import annotations

import inspect
import math
import re
from pathlib import Path

import numpy as np
import pytest

import facl_nav
from facl_nav.envs import tasks
from facl_nav.envs.tasks import wrap_angle
from facl_nav.p2os import sip

#: Ways of wrapping an angle that belong in wrap_angle only.
OWN_WRAP = re.compile(
    r"atan2\((math|np)\.sin\(|remainder\(.*pi|%\s*\(?2(\.0)?\s*\*\s*(math|np)\.pi|%\s*(math|np)\.tau"
)


def test_wrap_angle_lands_in_minus_pi_pi_in_the_same_direction() -> None:
    angles = [*np.random.default_rng(0).uniform(-1e4, 1e4, 2000), 0.0, 1e-300, 3 * math.pi]
    for a in angles:
        w = wrap_angle(float(a))
        assert -math.pi < w <= math.pi
        assert math.cos(w - a) == pytest.approx(1.0, abs=1e-9)  # the same direction
    assert wrap_angle(-math.pi) == math.pi == wrap_angle(math.pi)
    assert wrap_angle(0.5) == 0.5 and wrap_angle(1e-300) == 1e-300
    assert wrap_angle(4 * math.pi + 0.25) == pytest.approx(0.25, abs=1e-14)
    assert wrap_angle(-0.25 - 2 * math.pi) == pytest.approx(-0.25, abs=1e-14)


def test_there_is_one_angle_wrapper() -> None:
    assert sip.wrap_angle is wrap_angle  # the P2OS decoder uses the same function
    root = Path(facl_nav.__file__).parent
    found = [
        (path.relative_to(root).as_posix(), line.strip())
        for path in sorted(root.rglob("*.py"))
        for line in path.read_text().splitlines()
        if OWN_WRAP.search(line)
    ]
    body = inspect.getsource(tasks.wrap_angle)
    assert len(found) == 1 and found[0][0] == "envs/tasks.py" and found[0][1] in body, found
