"""The link to a P2OS robot: transport, handshake, SIP reader, keepalive, guaranteed stop.

:class:`P2OSLink` opens any pyserial URL: a device path (``/dev/ttyUSB0``, a pseudo-terminal)
reaches a real robot, ``socket://host:port`` a simulator (the emulator of this package,
MobileSim). Opening runs the SYNC0/SYNC1/SYNC2 handshake (retried; a robot still open from
an earlier client is closed and synced again), OPEN, a CONFIG request (optional: old
firmware never answers), ENABLE 1 and SONAR 1. A reader thread then drains every SIP, and a
keepalive thread sends PULSE so that the robot's 2 s watchdog never fires while the program
runs; it also halts the robot when the program stops sending velocity commands for
``setpoint_timeout`` seconds (a hung control loop).

Safety: :meth:`P2OSLink.close` always sends STOP, VEL 0, RVEL 0, ENABLE 0 and CLOSE (each
one on its own, so one failing write does not skip the others), then closes the port; it is
idempotent. It runs on ``with`` exit (exception or not), at interpreter exit, and on
SIGINT/SIGTERM (the previous handler is then called: KeyboardInterrupt for SIGINT,
``SystemExit(143)`` for SIGTERM). If the cable itself is cut the robot's own watchdog stops
it within 2 s.
"""

from __future__ import annotations

import atexit
import logging
import math
import signal
import threading
import time
import weakref
from collections import deque
from dataclasses import dataclass
from types import FrameType, TracebackType

import numpy as np
import serial

from facl_nav.envs import pioneer
from facl_nav.p2os.codec import Argument, Decoder, ProtocolError, encode_command
from facl_nav.p2os.params import ParamsOverride, RobotParams, params_for
from facl_nav.p2os.protocol import (
    CONFIG_PACKET,
    DEFAULT_BAUD,
    MAX_KEEPALIVE_S,
    SIP_CYCLE_S,
    STANDARD_SIP_TYPES,
    Command,
    command_name,
)
from facl_nav.p2os.sip import (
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


# ----------------------------------------------------------------------------- safety registry

_LIVE: weakref.WeakSet[P2OSLink] = weakref.WeakSet()
_LIVE_LOCK = threading.Lock()
_PREVIOUS_HANDLERS: dict[int, object] = {}
_SAFETY_SIGNALS = (signal.SIGINT, signal.SIGTERM)


def close_all_links(reason: str = "shutdown") -> None:
    """Stop and close every open link (used at exit and on SIGINT/SIGTERM)."""
    with _LIVE_LOCK:
        links = list(_LIVE)
    for link in links:
        try:
            link.close(reason=reason)
        except Exception:  # noqa: BLE001 - keep stopping the others
            log.exception("closing %s failed", link.port)


def _on_signal(signum: int, frame: FrameType | None) -> None:
    close_all_links(reason=f"signal {signal.Signals(signum).name}")
    previous = _PREVIOUS_HANDLERS.get(signum, signal.SIG_DFL)
    if callable(previous):
        previous(signum, frame)
    elif previous == signal.SIG_IGN:
        return
    elif signum == signal.SIGINT:
        raise KeyboardInterrupt
    else:
        raise SystemExit(128 + signum)


def _register(link: P2OSLink) -> None:
    with _LIVE_LOCK:
        _LIVE.add(link)
        if threading.current_thread() is not threading.main_thread():
            return
        for sig in _SAFETY_SIGNALS:
            if sig in _PREVIOUS_HANDLERS:
                continue
            try:
                _PREVIOUS_HANDLERS[sig] = signal.signal(sig, _on_signal)
            except (ValueError, OSError):  # not the main interpreter, or unsupported
                pass


def _unregister(link: P2OSLink) -> None:
    with _LIVE_LOCK:
        _LIVE.discard(link)
        if _LIVE or threading.current_thread() is not threading.main_thread():
            return
        for sig, previous in list(_PREVIOUS_HANDLERS.items()):
            try:
                if signal.getsignal(sig) is _on_signal:
                    signal.signal(sig, previous)  # type: ignore[arg-type]
            except (ValueError, OSError, TypeError):
                pass
            del _PREVIOUS_HANDLERS[sig]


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
        #: How many times the handshake found the robot still open and closed it.
        self.recoveries = 0
        #: The last packets written, as (monotonic time, bytes); for diagnostics.
        self.sent: deque[tuple[float, bytes]] = deque(maxlen=256)

        self._ser: serial.SerialBase | None = None
        self._decoder = Decoder()
        self._write_lock = threading.RLock()
        self._cond = threading.Condition()  # an RLock: safe to re-enter from a handler
        self._close_lock = threading.Lock()
        self._stop_evt = threading.Event()
        self._reader: threading.Thread | None = None
        self._keeper: threading.Thread | None = None
        self._robot_open = False
        self._closed = False
        self._closing = False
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
        try:
            self._ser = serial.serial_for_url(
                self.port, baudrate=self.baud, timeout=0.05, write_timeout=2.0
            )
        except (serial.SerialException, OSError, ValueError) as exc:
            self._closed = True
            raise P2OSConnectionError(f"cannot open robot port {self.port!r}: {exc}") from exc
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
                raise P2OSConnectionError(f"robot port {self.port!r} failed: {exc}") from exc
            raise
        log.info(
            "connected to %s: %s (%s %s)",
            self.port,
            self.identity.name,
            self.identity.robot_class,
            self.identity.subclass,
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
        while not self._stop_evt.is_set():
            try:
                data = ser.read(max(1, ser.in_waiting))
            except Exception as exc:  # noqa: BLE001 - any failure ends the stream
                if not self._stop_evt.is_set():
                    self._fail(P2OSConnectionError(f"reading from {self.port!r} failed: {exc}"))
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
            with self._cond:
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

    def _fail(self, exc: BaseException) -> None:
        log.error("%s", exc)
        with self._cond:
            if self._failure is None:
                self._failure = exc
            self._cond.notify_all()

    # ------------------------------------------------------------------ sending

    def _write(self, command: int, arg: Argument = None) -> None:
        packet = encode_command(command, arg)
        with self._write_lock:
            if self._ser is None:
                raise P2OSConnectionError("link is not open")
            self._ser.write(packet)  # one call per packet: never interleaved
            self._last_write = time.monotonic()
            self.sent.append((self._last_write, packet))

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

        Safe to call any number of times, from any thread or a signal handler.
        """
        with self._close_lock:
            if self._closing:
                return
            self._closing = True
            self._closed = True
        log.info("closing link to %s (%s)", self.port, reason)
        self._stop_evt.set()
        ser = self._ser
        if ser is not None and self._robot_open:
            for command, arg in (
                (Command.STOP, None),
                (Command.VEL, 0),
                (Command.RVEL, 0),
                (Command.ENABLE, 0),
                (Command.CLOSE, None),
            ):
                try:
                    self._write(command, arg)
                except Exception as exc:  # noqa: BLE001 - try every stop command
                    log.warning("could not send %s while closing: %s", command_name(command), exc)
            try:
                ser.flush()
            except Exception:  # noqa: BLE001
                pass
        current = threading.current_thread()
        for thread in (self._reader, self._keeper):
            if thread is not None and thread is not current and thread.is_alive():
                thread.join(timeout=1.0)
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
        _unregister(self)
