"""Signals that stop the robot: one handler for SIGINT, SIGTERM, SIGHUP and SIGQUIT.

A link that opens on the main thread installs :func:`_on_signal` for the four
:data:`SAFETY_SIGNALS` (see :mod:`facl_nav.p2os.link`); ``facl-nav run`` installs it for
its whole run with :func:`hold`. The rules, which make the stop sequence (STOP, VEL 0,
RVEL 0, ENABLE 0, CLOSE) go out exactly once whatever signals come, in any order and at
any spacing:

1. **The first signal stops every open link at once**, from the handler (the registered
   *stopper*, :func:`facl_nav.p2os.link.close_all_links`), then interrupts the program:
   ``KeyboardInterrupt`` for SIGINT, ``SystemExit(128 + signum)`` for the others
   (:func:`exit_code`). Outside :func:`hold`, a Python handler that was installed before is
   called instead, and a signal that was ignored before (``SIG_IGN``, e.g. ``nohup``) still
   stops the robot but interrupts nothing: the program's next use of the link raises.
2. **Nothing raises inside a stop sequence.** A signal that arrives while the handler's stop
   runs is only recorded. One that arrives while the main thread runs a stop sequence of
   its own (:func:`stop_section`: ``close()``, ``close_all_links()``) is deferred: it acts
   (rule 1) when that sequence has completed.
3. **No lock to deadlock on.** The handler takes no lock, only reads and appends; the state
   it shares with the main thread is plain attributes and a list.
4. **Under** :func:`hold` (``facl-nav run``) every signal after the first is only recorded
   until the process ends: the program reports and exits with the first signal's code.

Signals are only ever handled on the main thread (Python runs handlers there), so only the
main thread's stop sections count for rule 2; a link closed on another thread is waited
for by the handler's stop (see ``P2OSLink.close``).
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from types import FrameType
from typing import Any

#: The signals that stop the robot (a closed terminal or ssh session sends SIGHUP); those
#: of the four that the platform has.
SAFETY_SIGNALS: tuple[int, ...] = tuple(
    getattr(signal, name)
    for name in ("SIGINT", "SIGTERM", "SIGHUP", "SIGQUIT")
    if hasattr(signal, name)
)


def exit_code(signum: int) -> int:
    """The exit code of a program interrupted by ``signum``: 128 + its number.

    SIGHUP 129, SIGINT 130, SIGQUIT 131, SIGTERM 143 (the shell's convention).
    """
    return 128 + int(signum)


def signal_name(signum: int) -> str:
    """``"SIGTERM"`` for 15, ``"signal 99"`` for a number with no name."""
    try:
        return signal.Signals(signum).name
    except ValueError:
        return f"signal {signum}"


@dataclass
class _State:
    """What the handler and the main thread share (no locks: see rule 3)."""

    stopper: Callable[[str], None] | None = None
    live: Callable[[], bool] = lambda: False
    previous: dict[int, Any] = field(default_factory=dict)
    received: list[int] = field(default_factory=list)
    first: int | None = None
    deferred: int | None = None
    acting: int = 0
    stop_depth: int = 0
    holds: int = 0
    muted: bool = False


_STATE = _State()


def configure(stopper: Callable[[str], None], live: Callable[[], bool]) -> None:
    """Register what a signal stops (``stopper(reason)``) and whether anything is open."""
    _STATE.stopper = stopper
    _STATE.live = live


def _on_main_thread() -> bool:
    return threading.get_ident() == threading.main_thread().ident


# ----------------------------------------------------------------------------- the handler


def _on_signal(signum: int, frame: FrameType | None) -> None:
    """The signal handler: record; act on the first (rules 1-4 of the module docstring)."""
    s = _STATE
    s.received.append(signum)
    if s.muted or s.acting or (s.holds and s.first is not None):
        return  # only recorded: a stop is running, or the first signal already acted
    if s.first is None:
        s.first = signum
    if s.stop_depth:
        if s.deferred is None:
            s.deferred = signum  # the main thread is inside a stop sequence: act after it
        return
    _act(signum, frame)


def _act(signum: int, frame: FrameType | None) -> None:
    """Stop every link (nothing can raise meanwhile), then interrupt the program."""
    s = _STATE
    s.deferred = None
    previous = s.previous.get(signum, signal.SIG_DFL)
    holding = bool(s.holds)
    s.acting += 1
    try:
        if s.stopper is not None:
            s.stopper(f"signal {signal_name(signum)}")
    finally:
        s.acting -= 1
    _restore_if_unused()
    _interrupt(signum, frame, previous, holding)


def _interrupt(signum: int, frame: FrameType | None, previous: Any, holding: bool) -> None:
    if not holding:
        if callable(previous) and previous is not signal.default_int_handler:
            previous(signum, frame)
            return
        if previous == signal.SIG_IGN:
            return  # the program ignores it: the robot is stopped, the program goes on
    if signum == signal.SIGINT:
        raise KeyboardInterrupt
    raise SystemExit(exit_code(signum))


# ----------------------------------------------------------------------------- stop sections


def enter_stop() -> None:
    """Mark the start of a stop sequence on this thread (pair with :func:`exit_stop`)."""
    if _on_main_thread():
        _STATE.stop_depth += 1


def exit_stop() -> None:
    """Mark its end; the outermost end acts on a signal deferred meanwhile (may raise)."""
    if not _on_main_thread():
        return
    s = _STATE
    s.stop_depth -= 1
    if s.stop_depth or s.acting:
        return
    if s.deferred is not None and not s.muted:
        _act(s.deferred, None)
    else:
        _restore_if_unused()


@contextmanager
def stop_section() -> Iterator[None]:
    """A stop sequence: signals wait until it has completed (rule 2)."""
    enter_stop()
    try:
        yield
    finally:
        exit_stop()


# ----------------------------------------------------------------------------- installing


def install(*, fresh: bool = False) -> bool:
    """Install the handler for every safety signal (main thread only; idempotent).

    Args:
        fresh: forget signals recorded by an earlier, finished use.

    Returns:
        whether the handler is installed (False off the main thread).
    """
    if not _on_main_thread():
        return False
    s = _STATE
    if fresh and not (s.acting or s.stop_depth or s.live()):
        s.received.clear()
        s.first = s.deferred = None
        s.muted = False
    for sig in SAFETY_SIGNALS:
        try:
            if signal.getsignal(sig) is _on_signal:
                continue
            previous = signal.signal(sig, _on_signal)
        except (ValueError, OSError):  # not the main interpreter, or unsupported
            continue
        s.previous[sig] = previous
    return True


def _restore_if_unused() -> None:
    """Give the signals back to their previous handlers once nothing needs ours."""
    s = _STATE
    if not _on_main_thread() or s.holds or s.acting or s.stop_depth or s.live():
        return
    if s.muted:
        return  # an interrupted ``hold``: keep recording until the process ends
    items = list(s.previous.items())
    s.previous.clear()
    for sig, previous in items:
        try:
            if signal.getsignal(sig) is _on_signal:
                signal.signal(sig, previous)
        except (ValueError, OSError, TypeError):
            pass
    s.received.clear()
    s.first = s.deferred = None


def release() -> None:
    """A link closed: restore the handlers if nothing needs them (see ``install``)."""
    _restore_if_unused()


@contextmanager
def hold() -> Iterator[None]:
    """For a command that owns the process (``facl-nav run``): rule 4 from here on.

    Installs the handler (whatever the previous dispositions, ``SIG_IGN`` included). On
    exit the previous handlers come back, unless a signal arrived: then every later
    signal stays only recorded (the process is about to exit with :func:`exit_code`);
    :func:`reset` undoes that for a program that goes on.
    """
    s = _STATE
    install(fresh=not s.holds)
    s.holds += 1
    try:
        yield
    finally:
        s.holds -= 1
        if not s.holds:
            s.muted = s.first is not None  # interrupted: stay recording (rule 4)
        _restore_if_unused()


def mute() -> None:
    """From now on every signal is only recorded (the program is reporting and exiting)."""
    _STATE.muted = True


def reset() -> None:
    """Forget every recorded signal and give the signals back to their previous handlers."""
    _STATE.muted = False
    _restore_if_unused()


def first_signal() -> int | None:
    """The first safety signal received since the handler was installed, or None."""
    return _STATE.first


def received() -> tuple[int, ...]:
    """Every safety signal received since the handler was installed, in order."""
    return tuple(_STATE.received)
