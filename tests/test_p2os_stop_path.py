"""The stop path in one process: the handler called at chosen points, the stop report.

Python runs a signal handler between two bytecodes of the main thread, so calling the
handler (:func:`facl_nav.p2os.interrupts._on_signal`) from inside a write of the stop
sequence is exactly what a signal arriving at that moment does; these tests put it at each
such moment, deterministically. ``tests/test_p2os_signals.py`` sends real signals to real
processes.
"""

from __future__ import annotations

import logging
import signal
import threading
import time
from collections.abc import Callable
from pathlib import Path

import gymnasium as gym
import pytest
from helpers import STOP, packets_after_open, wait_until

import facl_nav  # noqa: F401 - registers the env ids
from facl_nav.agents.facl import FACL
from facl_nav.cli import main
from facl_nav.p2os import interrupts
from facl_nav.p2os import link as link_mod
from facl_nav.p2os.codec import encode_command
from facl_nav.p2os.emulator import Faults, P2OSEmulator
from facl_nav.p2os.link import P2OSConnectionError, P2OSLink, StopReport
from facl_nav.p2os.protocol import Command

pytestmark = pytest.mark.timeout(60)


def driving_link(emu: P2OSEmulator, **kwargs: object) -> P2OSLink:
    link = P2OSLink(emu.url, **kwargs).open()
    link.set_velocity(300, 10)
    assert wait_until(lambda: emu.model.setpoint[0] > 0)
    return link


def signal_at(link: P2OSLink, index: int, fire: Callable[[], None]) -> list[tuple[int, ...]]:
    """Call ``fire`` just before the ``index``-th stop command is written; returns the
    signals recorded right after each such call."""
    write = link._write
    count = {"stop": 0}
    seen: list[tuple[int, ...]] = []

    def hooked(command: int, arg: object = None, *, stopping: bool = False) -> None:
        if stopping:
            if count["stop"] == index:
                fire()
                seen.append(interrupts.received())
            count["stop"] += 1
        write(command, arg, stopping=stopping)

    link._write = hooked  # type: ignore[method-assign]
    return seen


def assert_one_stop(emu: P2OSEmulator) -> None:
    # The emulator logs a read's bytes before it acts on them, so once CLOSE has closed
    # the robot the whole stop is in the log (the stop can take up to HALT_CONFIRM_S).
    assert wait_until(lambda: not emu.model.is_open, timeout=15), packets_after_open(emu)
    sent = packets_after_open(emu)
    assert sent[-5:] == STOP, sent
    assert sent.count("CLOSE") == 1 and sent.count("ENABLE 0") == 1, sent
    assert emu.model.setpoint == (0.0, 0.0) and not emu.model.enabled


# ----------------------------------------------------------------------------- the handler


@pytest.mark.parametrize("index", range(5))
def test_a_signal_during_a_normal_close_acts_only_after_the_stop(
    emulator: P2OSEmulator, index: int
) -> None:
    link = driving_link(emulator)
    seen = signal_at(link, index, lambda: interrupts._on_signal(signal.SIGTERM, None))
    with pytest.raises(SystemExit) as exc:
        link.close(reason="test")
    assert exc.value.code == 143  # after the whole sequence: SIGTERM's 128 + 15
    assert seen == [(signal.SIGTERM,)]
    assert link.stop_report is not None and link.stop_report.delivered
    assert_one_stop(emulator)
    assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL  # handed back after the stop


@pytest.mark.parametrize("index", range(5))
def test_a_second_signal_during_the_handlers_stop_is_only_recorded(
    emulator: P2OSEmulator, index: int
) -> None:
    link = driving_link(emulator)
    seen = signal_at(link, index, lambda: interrupts._on_signal(signal.SIGINT, None))
    with pytest.raises(SystemExit) as exc:  # the first signal's interruption, not SIGINT's
        interrupts._on_signal(signal.SIGTERM, None)
    assert exc.value.code == 143
    assert seen == [(signal.SIGTERM, signal.SIGINT)]  # recorded, did not raise mid-stop
    assert link.stop_report.delivered and not link.is_open
    assert_one_stop(emulator)


def test_the_handler_cannot_deadlock_on_the_links_locks(emulator: P2OSEmulator) -> None:
    """The handler runs on the main thread, whatever that thread holds: the registry lock
    (opening or closing a link), the write lock (mid-command). Both are re-entrant."""
    link = driving_link(emulator)
    t0 = time.monotonic()
    with link_mod._LIVE_LOCK, link._write_lock, link._cond:
        with pytest.raises(KeyboardInterrupt):
            interrupts._on_signal(signal.SIGINT, None)
    # the stop waits (bounded) for the robot to report both wheels at 0 before CLOSE, and
    # sees it although the interrupted thread holds the lock the reader updates under
    assert time.monotonic() - t0 < link_mod.HALT_CONFIRM_S + 1.0
    assert link.stop_report.halted is True and link.stop_report.status == "delivered"
    assert_one_stop(emulator)


def test_a_close_on_another_thread_is_waited_for(emulator: P2OSEmulator) -> None:
    """The handler does not interrupt the program while another thread sends the stop."""
    link = driving_link(emulator)
    write = link._write
    started = threading.Event()

    def slow(command: int, arg: object = None, *, stopping: bool = False) -> None:
        if stopping and command == Command.STOP:
            started.set()
            time.sleep(0.3)
        write(command, arg, stopping=stopping)

    link._write = slow  # type: ignore[method-assign]
    closer = threading.Thread(target=link.close, kwargs={"reason": "worker"})
    closer.start()
    assert started.wait(2)
    with pytest.raises(SystemExit):
        interrupts._on_signal(signal.SIGTERM, None)
    assert link.stop_report is not None and link.stop_report.reason == "worker"
    closer.join(2)
    assert_one_stop(emulator)


def test_hold_interrupts_on_every_safety_signal_then_only_records() -> None:
    """``facl-nav run``'s mode: SIGHUP interrupts even where it was ignored (SIG_IGN);
    every later signal is only recorded, even after the hold, until ``reset``."""
    signal.signal(signal.SIGHUP, signal.SIG_IGN)
    with pytest.raises(SystemExit) as exc:
        with interrupts.hold():
            assert signal.getsignal(signal.SIGHUP) is interrupts._on_signal
            interrupts._on_signal(signal.SIGHUP, None)
    assert exc.value.code == 129
    for s in (signal.SIGINT, signal.SIGQUIT, signal.SIGTERM):
        interrupts._on_signal(s, None)  # recorded, no exception
    assert interrupts.first_signal() == signal.SIGHUP
    assert interrupts.received() == (signal.SIGHUP, signal.SIGINT, signal.SIGQUIT, signal.SIGTERM)
    assert signal.getsignal(signal.SIGINT) is interrupts._on_signal
    interrupts.reset()
    assert signal.getsignal(signal.SIGHUP) is signal.SIG_IGN
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


def test_a_hold_without_signals_gives_the_handlers_back() -> None:
    with interrupts.hold():
        assert signal.getsignal(signal.SIGTERM) is interrupts._on_signal
    assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


# ----------------------------------------------------------------------------- one stop, last


@pytest.mark.parametrize("guard", ["keepalive", "setpoint"])
def test_nothing_is_written_after_close(emulator: P2OSEmulator, guard: str) -> None:
    """The keepalive thread decided to write (a PULSE, or the setpoint guard's halt) just
    before the close began, and gets to write only once CLOSE is out: it is refused, and
    CLOSE stays the connection's last packet."""
    timeout = 0.05 if guard == "setpoint" else None
    link = P2OSLink(emulator.url, keepalive_period=0.05, setpoint_timeout=timeout).open()
    link.set_velocity(200, 0)
    write = link._write
    keeper_due, close_sent = threading.Event(), threading.Event()
    keeper_tried: list[int] = []

    def hooked(command: int, arg: object = None, *, stopping: bool = False) -> None:
        if threading.current_thread() is link._keeper and not stopping:
            keeper_tried.append(command)
            keeper_due.set()
            close_sent.wait(2)  # checked before the close; writes after it
        write(command, arg, stopping=stopping)
        if stopping and command == Command.CLOSE:
            close_sent.set()

    link._write = hooked  # type: ignore[method-assign]
    assert keeper_due.wait(2)
    link.close()
    assert keeper_tried[0] == (Command.STOP if guard == "setpoint" else Command.PULSE)
    assert not link._keeper.is_alive() and not link._reader.is_alive()
    time.sleep(0.3)  # anything written late would have arrived
    assert packets_after_open(emulator)[-5:] == STOP
    assert emulator.received_bytes(1).endswith(encode_command(Command.CLOSE))
    assert link.stop_report.delivered


def test_a_stop_landing_in_the_middle_of_a_write_leaves_a_connection_error(
    emulator: P2OSEmulator,
) -> None:
    """A signal handler's stop runs on the main thread between two bytecodes, here inside
    the port's write of a VEL the program was sending (pyserial's socket write, past its own
    is-open check). The stop goes out whole; the interrupted VEL is not written after CLOSE,
    and the program sees a P2OSConnectionError (a program that ignores the signal carries on
    to it), not the TypeError pyserial raises on the socket closed under it (seen in CI)."""
    link = driving_link(emulator)
    port = link._ser
    real_write = port.write
    fired = {"stop": False}

    def write_with_a_stop_landing(packet: bytes) -> int | None:
        if not fired["stop"] and packet == encode_command(Command.VEL, 111):
            fired["stop"] = True
            link.close("signal")  # what the handler's stopper does, on this same thread
            # pyserial's socket write goes on with select() on the socket it no longer has
            raise TypeError("argument must be an int, or have a fileno() method.")
        return real_write(packet)

    port.write = write_with_a_stop_landing  # type: ignore[method-assign]
    with pytest.raises(P2OSConnectionError, match="closed by a stop during this write"):
        link.send(Command.VEL, 111)
    assert fired["stop"]
    assert_one_stop(emulator)
    assert "VEL 111" not in packets_after_open(emulator)
    assert link.stop_report.delivered


def test_emulator_logs_exactly_the_bytes_the_link_wrote(emulator: P2OSEmulator) -> None:
    link = driving_link(emulator)
    link.close()
    written = b"".join(p for _, p in link.sent)
    # the emulator reads on its own thread: wait until it has all of it (or 15 s)
    wait_until(lambda: emulator.received_bytes(1) == written, timeout=15)
    assert emulator.received_bytes(1) == written


# ----------------------------------------------------------------------------- the report


def test_stop_report_statuses_and_sentences() -> None:
    ok = StopReport("env close", due=True, sent=tuple(STOP), silent_s=0.05)
    assert ok.status == "delivered" and ok.delivered
    assert ok.describe() == "the robot was stopped (STOP, VEL 0, RVEL 0, ENABLE 0, CLOSE sent)"
    never = StopReport("open failed", due=False)
    assert never.status == "not_due" and "never opened" in never.describe()
    silent = StopReport("x", due=True, sent=tuple(STOP), silent_s=1.6, silence_limit_s=1.0)
    assert silent.status == "unconfirmed" and "not confirmed" in silent.describe()
    assert "the robot was stopped" not in silent.describe()
    broken = StopReport("x", due=True, sent=tuple(STOP), link_error="reading failed: EOF")
    dead = StopReport("x", due=True, failed=tuple((n, "Broken pipe") for n in STOP))
    for report in (broken, dead):
        assert report.status == "failed" and not report.delivered
        text = report.describe()
        assert text.startswith("THE ROBOT MAY NOT HAVE STOPPED") and "watchdog" in text
        assert "the robot was stopped" not in text
    assert "(STOP, VEL 0, RVEL 0, ENABLE 0, CLOSE failed: Broken pipe; written: nothing)" in (
        dead.describe()
    )
    partly = StopReport("x", due=True, sent=("STOP",), failed=(("VEL 0", "EIO"), ("RVEL 0", "EIO")))
    assert "(VEL 0, RVEL 0 failed: EIO; written: STOP)" in partly.describe()
    assert "the connection was broken (reading failed: EOF)" in broken.describe()


def test_a_dead_robot_end_is_reported_as_not_stopped(
    emulator: P2OSEmulator, caplog: pytest.LogCaptureFixture
) -> None:
    link = driving_link(emulator)
    emulator.stop()  # the robot's end dies
    assert wait_until(lambda: link._failure is not None)
    with caplog.at_level(logging.ERROR, logger="facl_nav.p2os.link"):
        link.close()
    assert link.stop_report.status == "failed"
    assert "THE ROBOT MAY NOT HAVE STOPPED" in caplog.text
    with pytest.raises(P2OSConnectionError):
        link.set_velocity(100, 0)


def test_a_robot_that_went_silent_gets_an_unconfirmed_stop(emulator: P2OSEmulator) -> None:
    link = driving_link(emulator, sip_timeout=0.4)
    emulator.model.faults = Faults(drop_rate=1.0)  # no more SIPs; the line still works
    time.sleep(0.6)
    link.close()
    assert link.stop_report.status == "unconfirmed"
    assert link.stop_report.silent_s > 0.4
    assert_one_stop(emulator)  # it did go out, but the program could not know


@pytest.fixture(scope="module")
def model_path(tmp_path_factory: pytest.TempPathFactory) -> Path:
    agent = FACL(gym.make("facl_nav/GoalSeeking-v0"), seed=0).learn(1000)
    return agent.save(tmp_path_factory.mktemp("model") / "goal.npz")


def test_run_says_the_stop_is_unconfirmed_when_the_robot_went_silent(
    emulator: P2OSEmulator, model_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    def silence() -> None:
        if wait_until(lambda: emulator.model.setpoint[0] > 0, timeout=10):
            emulator.model.faults = Faults(drop_rate=1.0)

    threading.Thread(target=silence, daemon=True).start()
    argv = ["run", "--model", str(model_path), "--port", emulator.url, "--goal", "5", "0"]
    code = main([*argv, "--quiet"])
    err = capsys.readouterr().err
    assert code == 1, err
    assert "no SIP from the robot" in err and "not confirmed" in err, err
    assert "the robot was stopped" not in err
    assert_one_stop(emulator)


def test_run_says_nothing_needed_stopping_when_the_port_never_opened(
    model_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = ["run", "--model", str(model_path), "--port", "socket://127.0.0.1:1"]
    assert main([*argv, "--goal", "1", "0"]) == 1
    err = capsys.readouterr().err
    assert "cannot open robot port" in err and "never opened" in err, err
    assert "the robot was stopped" not in err


# ----------------------------------------------------------------------------- a hang-up


def test_a_robot_that_hangs_up_on_close_was_stopped(emulator: P2OSEmulator) -> None:
    """A TCP simulator drops the connection when it receives CLOSE: the stop was confirmed
    before CLOSE (a SIP with both wheels at 0) and the hang-up is the normal end."""
    emulator.hang_up_on_close = True
    link = driving_link(emulator)
    link.close()
    report = link.stop_report
    assert report.halted is True and report.link_error is None, report
    assert report.status == "delivered" and "both wheels at 0" in report.describe()
    assert_one_stop(emulator)
    assert wait_until(lambda: emulator._client is None)  # it did hang up


def test_a_hang_up_before_close_is_still_a_broken_connection(emulator: P2OSEmulator) -> None:
    link = driving_link(emulator)
    emulator.drop_client()  # gone while driving, before any stop
    assert wait_until(lambda: link._failure is not None)
    link.close()
    assert link.stop_report.status == "failed"
    assert link.stop_report.describe().startswith("THE ROBOT MAY NOT HAVE STOPPED")


def test_a_robot_that_never_reports_its_wheels_at_0_is_not_confirmed(
    emulator: P2OSEmulator, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(link_mod, "HALT_CONFIRM_S", 0.3)  # less than the braking takes
    link = driving_link(emulator)
    assert wait_until(lambda: abs(link.latest().sip.left_vel) > 0.1)  # m/s
    link.close()
    report = link.stop_report
    assert report.halted is False and report.status == "unconfirmed", report
    assert "no SIP showed both wheels at 0 within" in report.describe()
    assert_one_stop(emulator)  # the stop did go out


def test_run_ends_normally_when_the_robot_hangs_up_on_close(
    emulator: P2OSEmulator, model_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    emulator.hang_up_on_close = True
    argv = ["run", "--model", str(model_path), "--port", emulator.url, "--goal", "0.5", "0"]
    code = main([*argv, "--steps", "30", "--quiet"])
    err = capsys.readouterr().err
    assert code in (0, 3), err  # the goal reached or not: never 4, the stop was delivered
    assert "MAY NOT HAVE STOPPED" not in err and "not confirmed" not in err, err
    assert_one_stop(emulator)
