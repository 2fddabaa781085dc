"""Checks of the envs' numeric and flag options, with one error wording for all.

Each check returns the value normalised (a float, an int, a bool) or raises
:class:`OptionError` with a message that names the option, what was given and what is
allowed, e.g. ``sonar_noise_std must be a finite number >= 0 (m), got nan``.
"""

from __future__ import annotations

import math
import numbers
from typing import Any

import numpy as np


class OptionError(ValueError, TypeError):
    """An option of the wrong type or outside its range.

    Both a ValueError and a TypeError, so that callers catching either (a wrong value or
    a wrong type) catch it.
    """


def _range_text(low: float | None, high: float | None, low_open: bool, unit: str) -> str:
    if low is not None and high is not None and not low_open:
        return f" in [{low:g}, {high:g}]" + (f" ({unit})" if unit else "")
    parts = []
    if low is not None:
        parts.append(f"{'>' if low_open else '>='} {low:g}")
    if high is not None:
        parts.append(f"<= {high:g}")
    text = " and ".join(parts)
    if unit:
        text = f"{text} ({unit})" if text else f"({unit})"
    return f" {text}" if text else ""


def finite_number(
    value: Any,
    name: str,
    *,
    low: float | None = None,
    high: float | None = None,
    low_open: bool = False,
    unit: str = "",
) -> float:
    """``value`` as a float, if it is a real number (not a bool), finite and in range.

    Args:
        value: what was given.
        name: the option's name, for the message.
        low, high: the bounds (None: unbounded); ``high`` is inclusive.
        low_open: ``low`` itself is not allowed (``> low`` rather than ``>= low``).
        unit: the unit shown in the message (``m``, ``s``...).
    """
    allowed = "a finite number" + _range_text(low, high, low_open, unit)
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise OptionError(f"{name} must be {allowed}, got {value!r}")
    number = float(value)
    too_low = low is not None and (number <= low if low_open else number < low)
    too_high = high is not None and number > high
    if not math.isfinite(number) or too_low or too_high:
        raise OptionError(f"{name} must be {allowed}, got {number!r}")
    return number


def whole_number(value: Any, name: str, *, low: int | None = None, unit: str = "") -> int:
    """``value`` as an int, if it is an integer (an int, or a float with no fraction; not a
    bool), finite and ``>= low``."""
    allowed = "an integer" + _range_text(low, None, False, unit)
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise OptionError(f"{name} must be {allowed}, got {value!r}")
    if not isinstance(value, numbers.Integral):
        number = float(value)
        if not math.isfinite(number) or not number.is_integer():
            raise OptionError(f"{name} must be {allowed}, got {number!r}")
    whole = int(value)
    if low is not None and whole < low:
        raise OptionError(f"{name} must be {allowed}, got {whole}")
    return whole


def flag(value: Any, name: str, *, none: str | None = None) -> bool | None:
    """``value`` as a bool, if it is True or False (or None when ``none`` says what None
    means)."""
    if value is None and none is not None:
        return None
    if not isinstance(value, (bool, np.bool_)):
        allowed = "True or False" + (f" or None ({none})" if none is not None else "")
        raise OptionError(f"{name} must be {allowed}, got {value!r}")
    return bool(value)
