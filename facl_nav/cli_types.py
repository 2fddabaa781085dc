"""Parsers shared by the ``type=`` of the ``facl-nav`` subcommands' arguments."""

from __future__ import annotations

import argparse


def int_at_least(text: str, minimum: int, expected: str, expected_bound: str | None = None) -> int:
    """``text`` as an integer >= ``minimum``, for an argparse type.

    Anything else is an :class:`argparse.ArgumentTypeError`: "expected {expected}, got
    'text'" for a non-integer, "expected {expected_bound}, got value" (``expected_bound``
    defaults to ``expected``) for an integer below ``minimum``.
    """
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected {expected}, got {text!r}") from None
    if value < minimum:
        raise argparse.ArgumentTypeError(f"expected {expected_bound or expected}, got {value}")
    return value
