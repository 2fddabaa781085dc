"""Shared test set-up: headless rendering, a non-interactive matplotlib backend,
reproducible property-based tests (hypothesis draws the same examples on every run), and
signal handlers left as each test found them."""

from __future__ import annotations

import os
import signal
from collections.abc import Iterator
from typing import TYPE_CHECKING

import pytest

from facl_nav.p2os import interrupts

if TYPE_CHECKING:
    from facl_nav.p2os.emulator import P2OSEmulator

pytest.register_assert_rewrite("helpers")  # its asserts explain themselves as the tests' do

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("MPLBACKEND", "Agg")

try:
    from hypothesis import settings
except ImportError:  # pragma: no cover - hypothesis is in the dev extra
    pass
else:
    settings.register_profile("facl_nav", derandomize=True, deadline=None)
    settings.load_profile("facl_nav")


@pytest.fixture(autouse=True)
def signal_dispositions() -> Iterator[None]:
    """Every test starts from Python's own SIGINT, SIGQUIT and SIGTERM handlers, whatever
    the runner inherited (a shell's background job starts with SIGINT and SIGQUIT ignored),
    and leaves the process's handlers and the interrupt state as found."""
    before = {s: signal.getsignal(s) for s in interrupts.SAFETY_SIGNALS}
    signal.signal(signal.SIGINT, signal.default_int_handler)
    signal.signal(signal.SIGQUIT, signal.SIG_DFL)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    yield
    interrupts.reset()
    for s, h in before.items():
        signal.signal(s, h)


@pytest.fixture
def emulator() -> Iterator[P2OSEmulator]:
    """A P2OS emulator of the open field, the robot at (5, 5) facing +x, listening on a free
    TCP port of 127.0.0.1 (a test module may define its own ``emulator`` instead)."""
    from facl_nav.p2os.emulator import P2OSEmulator, RobotModel

    emu = P2OSEmulator(RobotModel("open_field", start=(5.0, 5.0, 0.0)))
    emu.listen("127.0.0.1", 0)
    with emu:
        yield emu
