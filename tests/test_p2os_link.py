"""The link against the emulator over both transports: handshake, recovery, keepalive, stop."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time

import pytest
from helpers import abandon_open_robot, kill_if_running, wait_until

from facl_nav.p2os.codec import encode_command
from facl_nav.p2os.emulator import Faults, P2OSEmulator, RobotModel
from facl_nav.p2os.link import P2OSConnectionError, P2OSLink, P2OSTimeoutError
from facl_nav.p2os.protocol import Command

pytestmark = pytest.mark.timeout(60)

STOP_SEQUENCE = [("STOP", None), ("VEL", 0), ("RVEL", 0), ("ENABLE", 0), ("CLOSE", None)]


def non_pulse(model: RobotModel) -> list[tuple[str, object]]:
    return [c for c in model.commands() if c[0] != "PULSE"]


def test_open_sends_the_handshake_bytes_and_close_the_stop_sequence(
    emulator: P2OSEmulator,
) -> None:
    link = P2OSLink(emulator.url).open()
    assert link.identity is not None
    assert (link.identity.robot_class, link.identity.subclass) == ("Pioneer", "p2dx")
    assert link.params.dist_conv == 0.84 and link.config is not None
    sent = [p for _, p in link.sent]
    opening = sent[:1] + [p for p in sent[1:] if p != encode_command(Command.PULSE)]
    assert opening[:3] == [
        bytes.fromhex(h) for h in ("FAFB03000000", "FAFB03010001", "FAFB03020002")
    ]
    assert opening[3:] == [
        bytes.fromhex("FAFB03010001"),  # OPEN
        bytes.fromhex("FAFB06123B0100133B"),  # CONFIG 1
        bytes.fromhex("FAFB061C3B01001D3B"),  # SONAR 1
        bytes.fromhex("FAFB06043B0100053B"),  # ENABLE 1
    ]
    assert wait_until(lambda: emulator.model.enabled)
    link.set_velocity(200, 10)
    link.close()
    link.close()  # harmless
    assert wait_until(lambda: not emulator.model.is_open)
    cmds = non_pulse(emulator.model)
    assert cmds[-7:] == [("VEL", 200), ("RVEL", 10), *STOP_SEQUENCE]
    tail = [p for _, p in link.sent][-5:]
    assert tail == [
        bytes.fromhex(h)
        for h in ("FAFB031D001D", "FAFB060B3B00000B3B", "FAFB06153B0000153B",
                  "FAFB06043B0000043B", "FAFB03020002")
    ]  # fmt: skip
    with pytest.raises(P2OSConnectionError, match="closed"):
        link.set_velocity(100, 0)


def test_recovers_a_robot_left_open_by_a_dead_client(emulator: P2OSEmulator) -> None:
    # A first client opens the robot and vanishes without CLOSE (a crash).
    abandon_open_robot(emulator, pause=0.05)
    time.sleep(0.25)  # SIPs keep streaming into the next connection
    with P2OSLink(emulator.url) as link:
        assert link.recoveries == 1
        state = link.wait_sip()
        assert state.seq >= 1
    names = [n for n, _ in emulator.model.commands()]
    first_close = names.index("CLOSE")
    assert names[first_close + 1 : first_close + 5] == ["SYNC0", "SYNC1", "SYNC2", "OPEN"]


def test_handshake_retries_a_lost_sync() -> None:
    class Deaf(RobotModel):
        ignored = 0

        def receive(self, data: bytes, now: float | None = None) -> None:
            if self.ignored < 2 and data == encode_command(Command.SYNC0):
                self.ignored += 1
                return
            super().receive(data, now)

    emu = P2OSEmulator(Deaf("open_field"))
    emu.listen()
    with emu, P2OSLink(emu.url, sync_reply_timeout=0.2) as link:
        assert link.identity is not None and emu.model.ignored == 2


def test_silent_robot_and_missing_port_raise_clear_errors() -> None:
    emu = P2OSEmulator(RobotModel("open_field"))
    url = emu.listen()  # listening, but nobody answers
    try:
        t0 = time.monotonic()
        with pytest.raises(P2OSTimeoutError, match="no answer to SYNC0.*2 attempts"):
            P2OSLink(url, sync_attempts=2, sync_reply_timeout=0.1).open()
        assert time.monotonic() - t0 < 2.0
    finally:
        emu.stop()
    with pytest.raises(P2OSConnectionError, match="cannot open robot port"):
        P2OSLink(url).open()  # nothing listens there any more
    with pytest.raises(P2OSConnectionError, match="cannot open robot port"):
        P2OSLink("/dev/does-not-exist-p2os").open()
    with pytest.raises(ValueError, match="keepalive_period"):
        P2OSLink(url, keepalive_period=0.6)


def test_old_firmware_without_config_still_works() -> None:
    emu = P2OSEmulator(RobotModel("open_field", faults=Faults(no_config=True)))
    emu.listen()
    with emu, P2OSLink(emu.url, config_timeout=0.2) as link:
        assert link.config is None
        assert link.wait_sip().seq >= 1


def test_keepalive_holds_off_the_watchdog(emulator: P2OSEmulator) -> None:
    with P2OSLink(emulator.url, setpoint_timeout=None) as link:
        link.set_velocity(100, 0)
        time.sleep(2.6)  # longer than the 2 s watchdog, with no command from us
        assert not emulator.model.watchdog_tripped
        assert emulator.model.velocity[0] == pytest.approx(0.1)
        times = [t for t, name, _ in emulator.model.log if name == "PULSE"]
        gaps = [b - a for a, b in zip(times, times[1:])]
        assert len(times) >= 8 and max(gaps) < 0.5


def test_silence_from_the_program_halts_the_robot(emulator: P2OSEmulator) -> None:
    with P2OSLink(emulator.url, setpoint_timeout=0.3) as link:
        link.set_velocity(300, 0)
        assert wait_until(lambda: emulator.model.velocity[0] > 0.05)
        assert wait_until(lambda: emulator.model.setpoint == (0.0, 0.0), timeout=1.5)
        assert ("STOP", None) in emulator.model.commands()


def test_exception_inside_with_block_stops_the_robot(emulator: P2OSEmulator) -> None:
    with pytest.raises(RuntimeError, match="policy crashed"):
        with P2OSLink(emulator.url) as link:
            link.set_velocity(300, 15)
            link.wait_sip()
            raise RuntimeError("policy crashed")
    assert wait_until(lambda: not emulator.model.is_open)
    assert non_pulse(emulator.model)[-5:] == STOP_SEQUENCE


def test_broken_connection_raises_instead_of_hanging(emulator: P2OSEmulator) -> None:
    with P2OSLink(emulator.url, sip_timeout=0.5) as link:
        link.wait_sip()
        emulator.drop_client()
        with pytest.raises((P2OSConnectionError, P2OSTimeoutError)):
            for _ in range(20):
                link.wait_sip()


def test_faulty_line_still_delivers_sips() -> None:
    faults = Faults(drop_rate=0.2, corrupt_rate=0.2, split=True, seed=3)
    emu = P2OSEmulator(RobotModel("open_field", faults=faults))
    emu.listen()
    with emu, P2OSLink(emu.url) as link:
        seq = link.wait_sip().seq
        for _ in range(10):
            seq = link.wait_sip(after=seq).seq
        assert link._decoder.bad_checksums + link._decoder.bad_counts > 0


def test_pseudo_terminal_transport() -> None:
    emu = P2OSEmulator(RobotModel("open_field", start=(5.0, 5.0, 0.0), sonars_per_sip=8))
    path = emu.open_pty()
    assert path.startswith("/dev/")
    with emu, P2OSLink(path) as link:
        state = link.reset_odometry()
        assert state.pose == (0.0, 0.0, 0.0)
        for _ in range(10):
            link.set_velocity(300, 0)
            state = link.wait_sip(after=state.seq)
        assert 0.05 < state.pose[0] < 0.4
        assert abs(state.pose[1]) < 1e-3
        assert all(0.1 <= r <= 5.0 for r in state.sonar)


CHILD = textwrap.dedent(
    """
    import sys, time
    from facl_nav.p2os.link import P2OSLink
    link = P2OSLink(sys.argv[1]).open()
    link.set_velocity(250, 0)
    print("ready", flush=True)
    while True:
        link.set_velocity(250, 0)
        time.sleep(0.1)
    """
)


def test_unhandled_exception_at_exit_stops_the_robot(emulator: P2OSEmulator) -> None:
    child = textwrap.dedent(
        """
        import sys
        from facl_nav.p2os.link import P2OSLink
        link = P2OSLink(sys.argv[1]).open()
        link.set_velocity(250, 0)
        link.wait_sip()
        raise RuntimeError("bug in the user's program; link never closed")
        """
    )
    proc = subprocess.run(
        [sys.executable, "-c", child, emulator.url], capture_output=True, text=True, timeout=30
    )
    assert proc.returncode == 1 and "RuntimeError" in proc.stderr
    assert wait_until(lambda: not emulator.model.is_open)
    assert non_pulse(emulator.model)[-5:] == STOP_SEQUENCE


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_signal_stops_the_robot(emulator: P2OSEmulator, sig: int) -> None:
    proc = subprocess.Popen(
        [sys.executable, "-c", CHILD, emulator.url],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        assert proc.stdout.readline().strip() == "ready"
        assert wait_until(lambda: emulator.model.velocity[0] > 0.05)
        os.kill(proc.pid, sig)
        proc.wait(timeout=10)
    finally:
        kill_if_running(proc)
    assert proc.returncode != 0
    # The child's last bytes may still be on their way to the emulator's thread; it logs a
    # read before acting on it, so once CLOSE has closed the robot the whole stop is logged.
    assert wait_until(lambda: not emulator.model.is_open, timeout=15), non_pulse(emulator.model)
    assert non_pulse(emulator.model)[-5:] == STOP_SEQUENCE
    assert emulator.model.setpoint == (0.0, 0.0)
