"""The link to a P2OS robot: transport, handshake, SIP reader, keepalive, guaranteed stop.

:class:`P2OSLink` opens any pyserial URL: a device path (``/dev/ttyUSB0``, a pseudo-terminal)
reaches a real robot, ``socket://host:port`` a simulator (the emulator of this package,
MobileSim). A device is opened with an exclusive lock (``flock``), so a second program that
opens it the same way is refused, as a robot has one serial port. Opening runs the
SYNC0/SYNC1/SYNC2 handshake (retried; a robot still open from an earlier client is closed
and synced again), OPEN, a CONFIG request (optional: old firmware never answers), ENABLE 1
and SONAR 1. A reader thread then drains every SIP, and a keepalive thread sends PULSE so
that the robot's 2 s watchdog never fires while the program runs; it also halts the robot
when the program stops sending velocity commands for ``setpoint_timeout`` seconds (a hung
control loop).

Safety: :meth:`P2OSLink.close` sends STOP, VEL 0, RVEL 0, ENABLE 0 and CLOSE (each one on
its own, so one failing write does not skip the others), then closes the port; it runs
once, however many times and from however many threads it is called, and no other packet
(keepalive, halt, command) goes out once it has begun. Its outcome is
:attr:`P2OSLink.stop_report`: whether the stop was delivered, or could not be (a broken
connection: the error is logged, and nothing claims a stop that was not made). It runs on
``with`` exit (exception or not), at interpreter exit, and on SIGINT, SIGTERM, SIGHUP and
SIGQUIT, whose handler (:mod:`facl_nav.p2os.interrupts`) stops every open link at once and
then raises ``KeyboardInterrupt`` (SIGINT) or ``SystemExit(128 + signum)``; further signals
during a stop are only recorded, so nothing cuts a stop short. If the cable itself is cut
the robot's own watchdog stops it within 2 s.
"""

from __future__ import annotations

import atexit
import logging
import math
import threading
import time
import weakref
from collections import deque
from dataclasses import dataclass
from types import TracebackType

import numpy as np
import serial

from facl_nav.envs import pioneer
from facl_nav.p2os import interrupts
from facl_nav.p2os.codec import Argument, Decoder, ProtocolError, encode_command
from facl_nav.p2os.params import ParamsOverride, RobotParams, params_for
from facl_nav.p2os.protocol import (
    CONFIG_PACKET,
    DEFAULT_BAUD,
    MAX_KEEPALIVE_S,
    SIP_CYCLE_S,
    STANDARD_SIP_TYPES,
    WATCHDOG_S,
    Command,
    command_name,
)
from facl_nav.p2os.sip import (
    ARCOS,
    ARCOS_CONFIG_FIELD,
    P2OS,
    ConfigPacket,
    Odometry,
    RobotIdentity,
    SonarBank,
    StandardSIP,
    parse_config,
    parse_standard_sip,
    parse_sync2,
)

log = logging.getLogger(__name__)


class P2OSError(RuntimeError):
    """Base class of the link's errors."""


class P2OSConnectionError(P2OSError, ConnectionError):
    """The port cannot be opened, or the connection broke."""


class P2OSTimeoutError(P2OSError, TimeoutError):
    """The robot did not answer in time."""


@dataclass(frozen=True)
class LinkState:
    """What the robot last reported.

    Attributes:
        seq: number of standard SIPs received since the link opened (1 for the first).
        stamp: ``time.monotonic()`` when that SIP arrived (s).
        sip: the last standard SIP.
        pose: (x m, y m, theta rad) in the odometry frame (zeroed by ``reset_odometry``).
        sonar: last range of each front sonar, clipped to [0.1, 5] m, shape (8,).
        sonar_age: seconds since each sonar was last read, shape (8,) (``inf``: never).
    """

    seq: int
    stamp: float
    sip: StandardSIP
    pose: tuple[float, float, float]
    sonar: np.ndarray
    sonar_age: np.ndarray

    @property
    def collision(self) -> bool:
        """A bumper pressed or a wheel stalled: the robot touches something."""
        return self.sip.bumped or self.sip.stalled


# ----------------------------------------------------------------------------- stop report

#: The stop sequence of :meth:`P2OSLink.close`, in order: (command, argument).
STOP_SEQUENCE: tuple[tuple[Command, int | None], ...] = (
    (Command.STOP, None),
    (Command.VEL, 0),
    (Command.RVEL, 0),
    (Command.ENABLE, 0),
    (Command.CLOSE, None),
)
#: A stop command the report names: ``"STOP"``, ``"VEL 0"``...
STOP_NAMES: tuple[str, ...] = tuple(
    command_name(c) if a is None else f"{command_name(c)} {a}" for c, a in STOP_SEQUENCE
)


@dataclass(frozen=True)
class StopReport:
    """What the stop sequence of :meth:`P2OSLink.close` achieved.

    Attributes:
        reason: why the link was closed (``"signal SIGTERM"``, ``"env close"``...).
        due: the robot had been opened, so a stop was due (False: nothing was needed).
        sent: the stop commands written, in order (``"STOP"``, ``"VEL 0"``...).
        failed: ``(command, error)`` for every stop command whose write failed.
        link_error: the connection's failure found before or during the stop, if any.
        silent_s: time since the robot's last SIP when the stop began (s; ``inf``: none).
        silence_limit_s: the silence after which the robot counts as not answering (s).
        halted: a SIP after STOP showed both wheels at 0 before CLOSE went out (True), none
            did within :data:`HALT_CONFIRM_S` (False), or it was not awaited (None: the
            robot was silent, or a stop command failed).
    """

    reason: str
    due: bool
    sent: tuple[str, ...] = ()
    failed: tuple[tuple[str, str], ...] = ()
    link_error: str | None = None
    silent_s: float = 0.0
    silence_limit_s: float = 1.0
    halted: bool | None = None

    @property
    def status(self) -> str:
        """``"not_due"`` (the robot was never opened), ``"delivered"``, ``"unconfirmed"``
        (every write went out but the robot had stopped answering) or ``"failed"`` (a write
        failed or the connection was broken: the robot may still be moving)."""
        if not self.due:
            return "not_due"
        if self.failed or self.link_error is not None:
            return "failed"
        if self.silent_s > self.silence_limit_s or self.halted is False:
            return "unconfirmed"
        return "delivered"

    @property
    def delivered(self) -> bool:
        """The full stop sequence went out on a working connection."""
        return self.status == "delivered"

    def describe(self) -> str:
        """One plain sentence on what happened to the robot."""
        sequence = ", ".join(STOP_NAMES)
        status = self.status
        if status == "not_due":
            return "the robot was never opened, so nothing needed stopping"
        if status == "delivered":
            if self.halted:
                return f"the robot was stopped ({sequence} sent); it reported both wheels at 0"
            return f"the robot was stopped ({sequence} sent)"
        watchdog = f"its own watchdog halts it {WATCHDOG_S:.0f} s after the last packet it received"
        if status == "unconfirmed" and self.silent_s <= self.silence_limit_s:
            return (
                f"the stop sequence was sent ({sequence}) but no SIP showed both wheels at 0 "
                f"within {HALT_CONFIRM_S:.0f} s, so the stop is not confirmed; if it is still "
                f"moving, {watchdog}"
            )
        if status == "unconfirmed":
            return (
                f"the stop sequence was sent ({sequence}) but the robot had not answered for "
                f"{self.silent_s:.1f} s, so the stop is not confirmed; if it is still on, "
                f"{watchdog}"
            )
        why: list[str] = []
        for error in dict.fromkeys(e for _, e in self.failed):  # one clause per error
            names = ", ".join(n for n, e in self.failed if e == error)
            why.append(f"{names} failed: {error}")
        if self.link_error is not None:
            why.insert(0, f"the connection was broken ({self.link_error})")
        sent = ", ".join(self.sent) if self.sent else "nothing"
        return (
            "THE ROBOT MAY NOT HAVE STOPPED: the stop sequence could not be delivered ("
            + "; ".join(why)
            + f"; written: {sent}); {watchdog}: check it"
        )


# ----------------------------------------------------------------------------- safety registry

_LIVE: weakref.WeakSet[P2OSLink] = weakref.WeakSet()
#: Re-entrant: the signal handler may run on the main thread while it holds this lock.
_LIVE_LOCK = threading.RLock()
#: How long the stop waits, before CLOSE, for a SIP with both wheels at 0 (s): the P2-DX
#: brakes from its top speed in well under a second, and SIPs come every 100 ms.
HALT_CONFIRM_S = 2.0
#: How long a close waits for a stop that another thread is sending (s).
CLOSE_WAIT_S = 15.0


def close_all_links(reason: str = "shutdown") -> None:
    """Stop and close every open link (at exit, and from the signal handler).

    Takes only re-entrant locks, so the signal handler may call it whatever the main thread
    was doing; a link whose stop another thread is sending is waited for.
    """
    with interrupts.stop_section():
        with _LIVE_LOCK:
            links = list(_LIVE)
        for link in links:
            try:
                link.close(reason=reason)
            except Exception:  # noqa: BLE001 - keep stopping the others
                log.exception("closing %s failed", link.port)


def _live() -> bool:
    return len(_LIVE) > 0


interrupts.configure(close_all_links, _live)


def _register(link: P2OSLink) -> None:
    with _LIVE_LOCK:
        _LIVE.add(link)
    interrupts.install()


def _unregister(link: P2OSLink) -> None:
    with _LIVE_LOCK:
        _LIVE.discard(link)
    interrupts.release()


atexit.register(close_all_links, "interpreter exit")


# ----------------------------------------------------------------------------- the link


class P2OSLink:
    """A connection to one P2OS robot (see the module docstring for the safety rules).

    Args:
        port: a pyserial URL: a device path (``/dev/ttyUSB0``) or ``socket://host:port``.
        baud: serial speed (bits/s); 9600 is the P2-DX default. Ignored by sockets.
        params: override of the conversion factors (see :func:`params.params_for`);
            by default they follow the SYNC2 subclass.
        sync_attempts: full SYNC0..SYNC2 sequences tried before giving up.
        sync_reply_timeout: wait for each SYNC echo (s).
        sip_timeout: longest silence of the SIP stream before waits raise (s).
        config_timeout: wait for the CONFIG answer at open (s); none is fine.
        keepalive_period: send PULSE when nothing was sent for this long (s); < 0.5 s.
        setpoint_timeout: halt the robot if no velocity command came for this long while a
            non-zero one is set (s); ``None`` disables this guard.
        max_trans_mm_s, max_rot_deg_s: velocity clamp (mm/s, deg/s), at most the
            ``pioneer`` safe limits.
        enable_motors: send ENABLE 1 at open (motors move only when enabled).
        sonar: send SONAR 1 at open (else SONAR 0).
    """

    def __init__(
        self,
        port: str,
        *,
        baud: int = DEFAULT_BAUD,
        params: ParamsOverride = None,
        sync_attempts: int = 5,
        sync_reply_timeout: float = 0.5,
        sip_timeout: float = 1.0,
        config_timeout: float = 0.5,
        keepalive_period: float = 0.2,
        setpoint_timeout: float | None = 1.0,
        max_trans_mm_s: float = pioneer.MAX_TRANS_VEL_MM_S,
        max_rot_deg_s: float = pioneer.MAX_ROT_VEL_DEG_S,
        enable_motors: bool = True,
        sonar: bool = True,
    ) -> None:
        if not isinstance(port, str) or not port:
            raise ValueError("port must be a device path or a pyserial URL such as socket://h:p")
        if not 0 < keepalive_period < MAX_KEEPALIVE_S:
            raise ValueError(
                f"keepalive_period must be in (0, {MAX_KEEPALIVE_S}) s, got {keepalive_period}"
            )
        if sync_attempts < 1:
            raise ValueError(f"sync_attempts must be >= 1, got {sync_attempts}")
        for name, value in (
            ("sync_reply_timeout", sync_reply_timeout),
            ("sip_timeout", sip_timeout),
            ("config_timeout", config_timeout),
        ):
            if not value >= 0:
                raise ValueError(f"{name} must be >= 0 s, got {value}")
        if not 0 <= max_trans_mm_s <= pioneer.MAX_TRANS_VEL_MM_S:
            raise ValueError(f"max_trans_mm_s must be in [0, {pioneer.MAX_TRANS_VEL_MM_S}]")
        if not 0 <= max_rot_deg_s <= pioneer.MAX_ROT_VEL_DEG_S:
            raise ValueError(f"max_rot_deg_s must be in [0, {pioneer.MAX_ROT_VEL_DEG_S}]")
        self.port = port
        self.baud = int(baud)
        self.sync_attempts = int(sync_attempts)
        self.sync_reply_timeout = float(sync_reply_timeout)
        self.sip_timeout = float(sip_timeout)
        self.config_timeout = float(config_timeout)
        self.keepalive_period = float(keepalive_period)
        self.setpoint_timeout = setpoint_timeout
        self.max_trans_mm_s = float(max_trans_mm_s)
        self.max_rot_deg_s = float(max_rot_deg_s)
        self.enable_motors = enable_motors
        self.sonar_on = sonar
        self._params_override = params

        self.identity: RobotIdentity | None = None
        self.params: RobotParams = params_for(None, params)
        self.config: ConfigPacket | None = None
        #: The firmware family the robot speaks, ``"p2os"`` or ``"arcos"``, read from what
        #: it sends (the SIP's ARCOS tail, CONFIG's ARCOS fields); None before the first SIP.
        self.firmware: str | None = None
        #: How many times the handshake found the robot still open and closed it.
        self.recoveries = 0
        #: The last packets written, as (monotonic time, bytes); for diagnostics.
        self.sent: deque[tuple[float, bytes]] = deque(maxlen=256)
        #: What the stop sequence of :meth:`close` achieved (None until it ran).
        self.stop_report: StopReport | None = None

        self._ser: serial.SerialBase | None = None
        self._decoder = Decoder()
        # Re-entrant locks only: the signal handler may run on a thread that holds one.
        self._write_lock = threading.RLock()
        self._cond = threading.Condition()  # an RLock
        # Claimed (never released) by the one close that sends the stop; a non-blocking
        # acquire is atomic, so two closes, or a close and a signal, cannot both win.
        self._close_claim = threading.Lock()
        self._closer: int | None = None
        self._close_done = threading.Event()
        self._stop_evt = threading.Event()
        # The reader goes on through the stop, to see the robot halt, until CLOSE is due.
        self._reader_stop = threading.Event()
        self._last_sip: tuple[float, StandardSIP | None] = (-math.inf, None)
        self._reader: threading.Thread | None = None
        self._keeper: threading.Thread | None = None
        self._robot_open = False
        self._closed = False
        self._failure: BaseException | None = None
        self._odometry = Odometry(self.params)
        self._sonar = SonarBank()
        self._state: LinkState | None = None
        self._seq = 0
        self._last_write = 0.0
        self._setpoint = (0, 0)
        self._last_setpoint = 0.0

    # ------------------------------------------------------------------ context manager

    def __enter__(self) -> P2OSLink:
        if self._ser is None:
            self.open()
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close(reason="context exit" if exc is None else f"exception {exc_type.__name__}")

    @property
    def is_open(self) -> bool:
        """True between a successful :meth:`open` and :meth:`close`."""
        return self._ser is not None and self._robot_open and not self._closed

    # ------------------------------------------------------------------ open

    def open(self) -> P2OSLink:
        """Connect, handshake, OPEN, enable; returns self. On any failure the link is closed.

        Raises:
            P2OSConnectionError: the port cannot be opened or broke during the handshake.
            P2OSTimeoutError: no SYNC echo or no SIP after OPEN.
        """
        if self._closed:
            raise P2OSError("this link was closed; make a new P2OSLink")
        if self._ser is not None:
            raise P2OSError("link already open")
        extra = {} if "://" in self.port else {"exclusive": True}  # one program per device
        try:
            self._ser = serial.serial_for_url(
                self.port, baudrate=self.baud, timeout=0.05, write_timeout=2.0, **extra
            )
        except (serial.SerialException, OSError, ValueError) as exc:
            self._closed = True
            hint = ""
            if "exclusively lock" in str(exc):
                hint = " (another program has it open: a robot has one serial port)"
            raise P2OSConnectionError(f"cannot open robot port {self.port!r}: {exc}{hint}") from exc
        _register(self)
        try:
            self._ser.reset_input_buffer()
            self.identity = self._handshake()
            self.params = params_for(self.identity.subclass, self._params_override)
            self._odometry = Odometry(self.params)
            self._robot_open = True  # from here on, close() stops the robot
            self._write(Command.OPEN)
            self._reader = threading.Thread(target=self._read_loop, name="p2os-reader", daemon=True)
            self._reader.start()
            self._keeper = threading.Thread(
                target=self._keepalive_loop, name="p2os-keepalive", daemon=True
            )
            self._keeper.start()
            self._write(Command.CONFIG, 1)
            self.wait_sip(timeout=max(self.sip_timeout, 3 * SIP_CYCLE_S))
            if self.config_timeout > 0:
                with self._cond:
                    self._cond.wait_for(lambda: self.config is not None, self.config_timeout)
            if self.config is None:
                log.info("robot at %s sent no CONFIG packet (old firmware?)", self.port)
            self._write(Command.SONAR, 1 if self.sonar_on else 0)
            if self.enable_motors:
                self._write(Command.ENABLE, 1)
        except BaseException as exc:
            self.close(reason=f"open failed: {exc!r}")
            if isinstance(exc, P2OSError):
                raise
            if isinstance(exc, serial.SerialException | OSError):
                stage = "during the handshake" if self.identity is None else "while opening"
                raise P2OSConnectionError(
                    f"robot port {self.port!r} failed {stage}: {exc} (a simulator closes a "
                    "second connection while a client is connected)"
                ) from exc
            raise
        log.info(
            "connected to %s: %s (%s %s, %s)",
            self.port,
            self.identity.name,
            self.identity.robot_class,
            self.identity.subclass,
            self.firmware or "firmware unknown",
        )
        return self

    def _read_packets(self, deadline: float) -> list[bytes]:
        """Handshake-time read: packets that arrive before ``deadline`` (at least one read)."""
        assert self._ser is not None
        while True:
            data = self._ser.read(max(1, self._ser.in_waiting))
            packets = self._decoder.feed(data) if data else []
            if packets or time.monotonic() >= deadline:
                return packets

    def _handshake(self) -> RobotIdentity:
        """SYNC0, SYNC1, SYNC2 with retries; closes and restarts a robot left open."""
        stage_failed = 0
        attempt = 0
        while attempt < self.sync_attempts:
            attempt += 1
            stage = 0
            restart = False
            while stage < 3 and not restart:
                self._write(stage)
                deadline = time.monotonic() + self.sync_reply_timeout
                answered = False
                while not answered and not restart:
                    packets = self._read_packets(deadline)
                    if not packets and time.monotonic() >= deadline:
                        break
                    for body in packets:
                        if body[0] in STANDARD_SIP_TYPES:
                            restart = True  # still open from an earlier client
                            break
                        if stage < 2 and body == bytes([stage]):
                            answered = True
                            break
                        if stage == 2 and body[0] == Command.SYNC2:
                            return parse_sync2(body)
                if restart:
                    self.recoveries += 1
                    log.warning(
                        "robot at %s is still open from an earlier client: closing it", self.port
                    )
                    self._write(Command.CLOSE)
                    self._drain(0.3)
                elif answered:
                    stage += 1
                else:
                    stage_failed = stage
                    restart = True
                    self._drain(0.05)
        raise P2OSTimeoutError(
            f"no answer to SYNC{stage_failed} from the robot at {self.port!r} after "
            f"{self.sync_attempts} attempts ({self.sync_reply_timeout:.2f} s each): check that "
            f"the robot is on, the cable, and the baud rate ({self.baud})"
        )

    def _drain(self, seconds: float) -> None:
        """Discard whatever arrives during ``seconds`` (s) and forget partial packets."""
        assert self._ser is not None
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self._ser.read(max(1, self._ser.in_waiting))
        self._ser.reset_input_buffer()
        self._decoder.reset()

    # ------------------------------------------------------------------ threads

    def _read_loop(self) -> None:
        assert self._ser is not None
        ser = self._ser
        while not self._reader_stop.is_set():
            try:
                data = ser.read(max(1, ser.in_waiting))
            except Exception as exc:  # noqa: BLE001 - any failure ends the stream
                # Recorded during a close too: the port is still ours until the threads
                # ended, so a failure here means the robot's end is gone (the stop report).
                self._fail(
                    P2OSConnectionError(f"reading from {self.port!r} failed: {exc}"),
                    quiet=self._stop_evt.is_set(),
                )
                return
            if not data:
                continue
            for body in self._decoder.feed(data):
                try:
                    self._handle(body)
                except ProtocolError as exc:
                    log.debug("ignoring a malformed packet: %s", exc)

    def _handle(self, body: bytes) -> None:
        kind = body[0]
        if kind in STANDARD_SIP_TYPES:
            sip = parse_standard_sip(body, self.params)
            now = time.monotonic()
            self._last_sip = (now, sip)  # lock-free, for the stop's halt check
            with self._cond:
                if sip.arcos is not None:
                    self.firmware = ARCOS
                elif self.firmware is None:
                    self.firmware = P2OS
                pose = self._odometry.update(sip)
                self._sonar.update(sip.sonar, now)
                self._seq += 1
                self._state = LinkState(
                    seq=self._seq,
                    stamp=now,
                    sip=sip,
                    pose=pose,
                    sonar=self._sonar.clipped(),
                    sonar_age=self._sonar.ages(now),
                )
                self._cond.notify_all()
        elif kind == CONFIG_PACKET:
            config = parse_config(body)
            with self._cond:
                self.config = config
                if config.get(ARCOS_CONFIG_FIELD) is not None:
                    self.firmware = ARCOS
                self._cond.notify_all()

    def _keepalive_loop(self) -> None:
        tick = min(self.keepalive_period / 2, 0.05)
        while not self._stop_evt.wait(tick):
            now = time.monotonic()
            try:
                if (
                    self.setpoint_timeout is not None
                    and self._setpoint != (0, 0)
                    and now - self._last_setpoint > self.setpoint_timeout
                ):
                    log.warning(
                        "no velocity command for %.2f s: halting the robot", self.setpoint_timeout
                    )
                    self.halt()
                elif now - self._last_write >= self.keepalive_period:
                    self._write(Command.PULSE)
            except Exception as exc:  # noqa: BLE001
                if not self._stop_evt.is_set():
                    self._fail(P2OSConnectionError(f"writing to {self.port!r} failed: {exc}"))
                return

    def _fail(self, exc: BaseException, quiet: bool = False) -> None:
        if self._failure is None:  # first, before anything a signal could interrupt
            self._failure = exc
        with self._cond:
            self._cond.notify_all()
        (log.debug if quiet else log.error)("%s", exc)

    # ------------------------------------------------------------------ sending

    def _write(self, command: int, arg: Argument = None, *, stopping: bool = False) -> None:
        """Write one packet; once a close has begun, only its stop sequence (``stopping``).

        A writer other than the stop waits for the lock in short slices, giving up when a
        close begins: the stop never queues behind it, and nothing follows CLOSE. A signal
        handler's stop can also land on the main thread in the middle of this write (the
        lock is re-entrant, so that the stop never waits); the port is then closed under
        the write, which fails in the port's own way (pyserial raises TypeError or
        AttributeError on a closed socket or fd) and is raised as P2OSConnectionError.
        """
        packet = encode_command(command, arg)
        if not stopping:
            while not self._write_lock.acquire(timeout=0.05):
                if self._stop_evt.is_set():
                    raise P2OSConnectionError(f"link to {self.port!r} is closing")
        else:
            self._write_lock.acquire()
        try:
            if self._ser is None:
                raise P2OSConnectionError("link is not open")
            if self._stop_evt.is_set() and not stopping:
                raise P2OSConnectionError(f"link to {self.port!r} is closing")
            try:
                self._ser.write(packet)  # one call per packet: never interleaved
            except Exception as exc:
                if stopping or not self._stop_evt.is_set():
                    raise
                raise P2OSConnectionError(
                    f"link to {self.port!r} was closed by a stop during this write"
                ) from exc
            self._last_write = time.monotonic()
            self.sent.append((self._last_write, packet))
        finally:
            self._write_lock.release()

    def send(self, command: int, arg: Argument = None) -> None:
        """Send one command (see ``protocol.Command``) to the open robot.

        Raises:
            P2OSError: if the link is closed or has failed.
        """
        self._check()
        try:
            self._write(command, arg)
        except (serial.SerialException, OSError) as exc:
            self._fail(P2OSConnectionError(f"writing {command_name(command)} failed: {exc}"))
            self._check()

    def set_velocity(self, trans_mm_s: float, rot_deg_s: float) -> tuple[int, int]:
        """Command VEL (mm/s) and RVEL (deg/s, + is counter-clockwise), clamped.

        Returns:
            the (trans mm/s, rot deg/s) integers actually sent.

        Raises:
            ValueError: for a non-finite velocity (the robot is halted first).
        """
        if not (math.isfinite(trans_mm_s) and math.isfinite(rot_deg_s)):
            self.halt()
            raise ValueError(f"non-finite velocity command ({trans_mm_s}, {rot_deg_s})")
        v = int(round(min(max(trans_mm_s, -self.max_trans_mm_s), self.max_trans_mm_s)))
        w = int(round(min(max(rot_deg_s, -self.max_rot_deg_s), self.max_rot_deg_s)))
        self._last_setpoint = time.monotonic()  # before the setpoint: the guard reads both
        self.send(Command.VEL, v)
        self.send(Command.RVEL, w)
        self._setpoint = (v, w)
        return v, w

    def halt(self) -> None:
        """Stop the wheels: STOP, VEL 0, RVEL 0 (motors stay enabled)."""
        self._write(Command.STOP)
        self._write(Command.VEL, 0)
        self._write(Command.RVEL, 0)
        self._setpoint = (0, 0)

    def reset_odometry(self, timeout: float | None = None) -> LinkState:
        """SETO, then make the next fresh SIP the origin; returns the state in the new frame.

        Raises:
            P2OSTimeoutError: if the SIPs stop.
        """
        self.send(Command.SETO)
        seq = self.wait_sip(timeout=timeout).seq
        seq = self.wait_sip(after=seq, timeout=timeout).seq  # surely generated after SETO
        with self._cond:
            self._odometry.reset()
        return self.wait_sip(after=seq, timeout=timeout)

    # ------------------------------------------------------------------ receiving

    def _check(self) -> None:
        if self._failure is not None:
            raise self._failure
        if not self.is_open:
            raise P2OSConnectionError(f"link to {self.port!r} is closed")

    def wait_sip(self, after: int | None = None, timeout: float | None = None) -> LinkState:
        """Wait for a SIP newer than sequence number ``after`` (default: any new one).

        Raises:
            P2OSTimeoutError: if none arrives within ``timeout`` (default ``sip_timeout``) s.
            P2OSConnectionError: if the connection broke or the link is closed.
        """
        limit = self.sip_timeout if timeout is None else timeout
        with self._cond:
            target = self._seq if after is None else after
            ok = self._cond.wait_for(
                lambda: self._seq > target or self._failure is not None or self._closed,
                limit,
            )
            if self._failure is not None:
                raise self._failure
            if self._closed:
                raise P2OSConnectionError(f"link to {self.port!r} is closed")
            if not ok or self._state is None:
                raise P2OSTimeoutError(
                    f"no SIP from the robot at {self.port!r} for {limit:.2f} s "
                    f"(expected one every {SIP_CYCLE_S * 1000:.0f} ms): is it still on and "
                    "connected?"
                )
            return self._state

    def latest(self) -> LinkState:
        """The last state received (waits for the first SIP if none came yet)."""
        with self._cond:
            if self._state is not None:
                return self._state
        return self.wait_sip()

    # ------------------------------------------------------------------ close

    def close(self, reason: str = "close") -> None:
        """Stop the robot (STOP, VEL 0, RVEL 0, ENABLE 0, CLOSE) and close the port.

        The stop goes out once, whoever calls and however often: any thread, the signal
        handler, ``atexit``. A second call returns at once on the thread sending the stop,
        and waits for it (up to :data:`CLOSE_WAIT_S`) on another. A signal that arrives
        meanwhile on the main thread acts only when the stop has completed (it may then
        raise from here: see :mod:`facl_nav.p2os.interrupts`). The outcome is
        :attr:`stop_report`; a stop that could not be delivered is logged as an error.
        """
        with interrupts.stop_section():
            if not self._close_claim.acquire(blocking=False):
                owner = self._closer
                if owner != threading.get_ident() and not self._close_done.wait(CLOSE_WAIT_S):
                    log.error("the stop of %s did not finish in %.0f s", self.port, CLOSE_WAIT_S)
                return
            self._closer = threading.get_ident()
            try:
                self._close(reason)
            finally:
                self._close_done.set()

    def _await_halt(self, since: float) -> bool:
        """Wait up to :data:`HALT_CONFIRM_S` for a SIP sent after ``since``
        (``time.monotonic()``) with both wheel velocities at 0: the robot has stopped.
        Lock-free (it polls the reader's last SIP, set before the reader takes any lock),
        as it may run in a signal handler on a thread that holds the link's locks."""
        deadline = since + HALT_CONFIRM_S
        while True:
            stamp, sip = self._last_sip
            if stamp > since and sip is not None and sip.left_vel == 0 and sip.right_vel == 0:
                return True
            if time.monotonic() >= deadline or self._failure is not None:
                return False
            time.sleep(SIP_CYCLE_S / 10)

    def _close(self, reason: str) -> None:
        """The body of :meth:`close`, run by the one caller that claimed it."""
        self._closed = True
        log.info("closing link to %s (%s)", self.port, reason)
        self._stop_evt.set()  # from here on only the stop sequence is written
        ser = self._ser
        due = ser is not None and self._robot_open
        silent = math.inf if self._state is None else time.monotonic() - self._state.stamp
        sent: list[str] = []
        failed: list[tuple[str, str]] = []
        halted: bool | None = None
        failure = self._failure
        stop_written = time.monotonic()
        if due:
            for (command, arg), name in zip(STOP_SEQUENCE, STOP_NAMES):
                if command == Command.CLOSE:
                    if not failed and silent <= self.sip_timeout:
                        halted = self._await_halt(stop_written)
                    # Read before CLOSE: a robot may hang up on CLOSE (a TCP simulator
                    # does), which is then the normal end, not a broken connection.
                    failure = self._failure
                    self._reader_stop.set()
                try:
                    self._write(command, arg, stopping=True)
                    sent.append(name)
                except Exception as exc:  # noqa: BLE001 - try every stop command
                    failed.append((name, str(exc) or type(exc).__name__))
                if command == Command.STOP:
                    stop_written = time.monotonic()
            if not failed:
                try:
                    ser.flush()
                except Exception as exc:  # noqa: BLE001
                    failed.append(("flush", str(exc) or type(exc).__name__))
        else:
            failure = self._failure  # read before the port closes: our close is no failure
        self._reader_stop.set()
        current = threading.current_thread()
        for thread in (self._reader, self._keeper):
            if thread is not None and thread is not current and thread.is_alive():
                thread.join(timeout=1.0)
        self.stop_report = StopReport(
            reason=reason,
            due=due,
            sent=tuple(sent),
            failed=tuple(failed),
            link_error=None if failure is None else str(failure),
            silent_s=silent,
            silence_limit_s=self.sip_timeout,
            halted=halted,
        )
        with self._write_lock:
            self._ser = None
        if ser is not None:
            try:
                ser.close()
            except Exception:  # noqa: BLE001
                pass
        self._robot_open = False
        with self._cond:
            self._cond.notify_all()
        if self.stop_report.status in ("failed", "unconfirmed"):
            log.error("closing %s: %s", self.port, self.stop_report.describe())
        _unregister(self)
