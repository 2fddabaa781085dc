"""Functions shared by the tests (``from helpers import ...``; pytest puts ``tests/`` on
``sys.path``, as it has no ``__init__.py``)."""

from __future__ import annotations

import time
from collections.abc import Callable


def wait_until(predicate: Callable[[], bool], timeout: float = 3.0, poll: float = 0.005) -> bool:
    """Call ``predicate`` every ``poll`` s until it is true (True) or ``timeout`` s have
    passed (False)."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(poll)
    return False
