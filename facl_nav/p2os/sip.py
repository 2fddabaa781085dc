"""Server information packets: the standard SIP, the CONFIG packet, the SYNC2 identity.

Offsets of the standard SIP, counted from the ``FA`` byte (body offset = offset - 3)::

    3      type: 0x32 stopped, 0x33 moving
    4-5    XPOS   (15 significant bits, wrapping; DistConv mm per unit)
    6-7    YPOS   (same)
    8-9    THPOS  int16, 4096 units a turn (AngleConv rad per unit)
    10-11  L VEL  int16 (VelConv mm/s per unit)
    12-13  R VEL  int16
    14     BATTERY, 0.1 V units
    15-16  STALL_AND_BUMPERS: bit 0 left stall, bits 1-7 rear bumpers;
           bit 8 right stall, bits 9-15 front bumpers
    17-18  CONTROL (heading servo setpoint, THPOS units)
    19-20  FLAGS: bit 0 motors enabled, bits 1-4 sonar arrays on
    21     COMPASS, 2 degree units
    22     SONAR COUNT n, then n x (index byte, uint16 range in RangeConv mm units)
    ...    gripper/analog port U2, analog U1, digital in U1, digital out U1 (P2OS ends here)
    ...    ARCOS tail: BATTERYX10 U2, CHARGESTATE U1, ROTVEL S2 (0.1 deg/s), FAULTFLAGS U2,
           LATVEL S2, TEMPERATURE S1, STATEOFCHARGE S1, uC time U4, FLAGS3 U4

Which firmware sent a SIP is read from its length (:func:`sip_firmware`), as ARIA does: it
reads each optional field only if bytes remain.

A SIP carries only the sonars read since the previous one: :class:`SonarBank` keeps the last
value of each sonar with its age. :class:`Odometry` unwraps the 15-bit positions.
"""

from __future__ import annotations

import math
import struct
import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np

from facl_nav.envs import pioneer
from facl_nav.envs.tasks import wrap_angle
from facl_nav.p2os.codec import ProtocolError
from facl_nav.p2os.params import RobotParams
from facl_nav.p2os.protocol import (
    CONFIG_PACKET,
    SIP_MOVING,
    SIP_STOPPED,
    STANDARD_SIP_TYPES,
    Command,
)

#: Positions have 15 significant bits and wrap.
POS_BITS = 15
POS_MASK = (1 << POS_BITS) - 1
_POS_HALF = 1 << (POS_BITS - 1)
#: THPOS units in one full turn.
HEADING_UNITS = 4096
#: Body bytes of a standard SIP before the sonar pairs (type .. sonar count).
_SIP_FIXED = 20
#: Bytes of one sonar reading: index byte and uint16 range.
_SONAR_PAIR = 3


def _int16(lo: int, hi: int) -> int:
    v = lo | (hi << 8)
    return v - 0x10000 if v & 0x8000 else v


#: Firmware family names.
P2OS = "p2os"
ARCOS = "arcos"
FIRMWARES = (P2OS, ARCOS)
#: Bytes of the P2OS IO block after the sonar readings (gripper/anport U2, analog,
#: digin, digout U1).
IO_BYTES = 5
#: Struct layout of the ARCOS tail after the IO block; each field is read only if its bytes
#: are there (as ARIA reads it), the shortest tail being BATTERYX10 alone.
_ARCOS_TAIL = "<HBhHhbbII"
ARCOS_TAIL_BYTES = struct.calcsize(_ARCOS_TAIL)
_ARCOS_TAIL_MIN = 2
#: Bytes of the tail through each field (its end offset), in order.
_TAIL_ENDS = (2, 3, 5, 7, 9, 10, 11, 15, 19)


@dataclass(frozen=True)
class SIPIO:
    """The IO block that ends a P2OS SIP (raw bytes as the robot sends them)."""

    gripper_anport: int
    analog: int
    digin: int
    digout: int


@dataclass(frozen=True)
class ArcosTail:
    """The fields ARCOS appends to the standard SIP (SI units; raw where no unit applies).

    Attributes:
        battery_v: BATTERYX10 / 10 (V).
        charge_state: CHARGESTATE (0 not charging, 1 bulk, 2 overcharge, 3 float, 4 balance),
            None if absent.
        rot_vel: ROTVEL (rad/s; the robot sends 0.1 deg/s), None if absent.
        fault_flags: FAULTFLAGS, None if absent.
        lat_vel: LATVEL (m/s), 0 if absent.
        temperature: TEMPERATURE (deg C; -128: no sensor), None if absent.
        state_of_charge: STATEOFCHARGE (%), None if absent.
        uc_time_us: microcontroller time (us), None if absent.
        flags3: FLAGS3, None if absent.
    """

    battery_v: float
    charge_state: int | None = None
    rot_vel: float | None = None
    fault_flags: int | None = None
    lat_vel: float = 0.0
    temperature: int | None = None
    state_of_charge: int | None = None
    uc_time_us: int | None = None
    flags3: int | None = None


def parse_arcos_tail(data: bytes) -> ArcosTail | None:
    """Decode the bytes after the IO block; None if too short to be an ARCOS tail."""
    if len(data) < _ARCOS_TAIL_MIN:
        return None
    raw = bytes(data[:ARCOS_TAIL_BYTES]).ljust(ARCOS_TAIL_BYTES, b"\x00")
    bx10, charge, rot, faults, lat, temp, soc, uc, f3 = struct.unpack(_ARCOS_TAIL, raw)
    has = [len(data) >= end for end in _TAIL_ENDS]
    return ArcosTail(
        battery_v=bx10 / 10.0,
        charge_state=charge if has[1] else None,
        rot_vel=math.radians(rot / 10.0) if has[2] else None,
        fault_flags=faults if has[3] else None,
        lat_vel=lat / 1000.0 if has[4] else 0.0,
        temperature=temp if has[5] else None,
        state_of_charge=soc if has[6] else None,
        uc_time_us=uc if has[7] else None,
        flags3=f3 if has[8] else None,
    )


def encode_arcos_tail(
    *,
    battery_decivolts: int,
    charge_state: int = 0,
    rot_vel_decideg: int = 0,
    fault_flags: int = 0,
    lat_vel_mm: int = 0,
    temperature: int = -128,
    state_of_charge: int = 0,
    uc_time_us: int = 0,
    flags3: int = 0,
) -> bytes:
    """The ARCOS tail bytes (raw units), to follow the IO block of a standard SIP.

    Raises:
        ProtocolError: if a value does not fit its field.
    """
    try:
        return struct.pack(
            _ARCOS_TAIL,
            battery_decivolts,
            charge_state,
            rot_vel_decideg,
            fault_flags,
            lat_vel_mm,
            temperature,
            state_of_charge,
            uc_time_us & 0xFFFFFFFF,
            flags3,
        )
    except struct.error as exc:
        raise ProtocolError(f"ARCOS SIP field out of range: {exc}") from exc


def sip_firmware(body: bytes) -> str:
    """The firmware family a standard SIP body comes from, read from its length."""
    if len(body) < _SIP_FIXED:
        return P2OS
    end = _SIP_FIXED + _SONAR_PAIR * body[19] + IO_BYTES
    return ARCOS if len(body) - end >= _ARCOS_TAIL_MIN else P2OS


@dataclass(frozen=True)
class StandardSIP:
    """One standard SIP, raw fields and SI values (m, rad, s, V).

    ``sonar`` holds the readings in this SIP only, as ``(index, range m)`` pairs in order.
    """

    moving: bool
    x_raw: int
    y_raw: int
    th_raw: int
    theta: float
    left_vel: float
    right_vel: float
    battery_v: float
    stall_bumpers: int
    control_raw: int
    flags: int
    compass_deg: int
    sonar: tuple[tuple[int, float], ...]
    trans_vel: float
    rot_vel: float
    extra: bytes = b""
    io: SIPIO | None = None
    arcos: ArcosTail | None = None

    @property
    def firmware(self) -> str:
        """``"arcos"`` if the SIP carries the ARCOS tail, else ``"p2os"``."""
        return ARCOS if self.arcos is not None else P2OS

    @property
    def left_stalled(self) -> bool:
        """Left wheel stall bit (bit 0)."""
        return bool(self.stall_bumpers & 0x0001)

    @property
    def right_stalled(self) -> bool:
        """Right wheel stall bit (bit 8)."""
        return bool(self.stall_bumpers & 0x0100)

    @property
    def rear_bumpers(self) -> int:
        """Rear bumper bits (bits 1-7 of the stall word, shifted down to bits 0-6)."""
        return (self.stall_bumpers >> 1) & 0x7F

    @property
    def front_bumpers(self) -> int:
        """Front bumper bits (bits 9-15 of the stall word, shifted down to bits 0-6)."""
        return (self.stall_bumpers >> 9) & 0x7F

    @property
    def stalled(self) -> bool:
        """Either wheel stalled."""
        return self.left_stalled or self.right_stalled

    @property
    def bumped(self) -> bool:
        """Any bumper pressed."""
        return bool(self.front_bumpers or self.rear_bumpers)

    @property
    def motors_enabled(self) -> bool:
        """FLAGS bit 0: the motors are enabled."""
        return bool(self.flags & 0x0001)

    @property
    def sonar_enabled(self) -> bool:
        """FLAGS bits 1-4: at least one sonar array is on."""
        return bool(self.flags & 0x001E)


def parse_standard_sip(body: bytes, params: RobotParams) -> StandardSIP:
    """Decode a standard SIP body (type byte first) with a robot's conversion factors.

    Raises:
        ProtocolError: if the type is not 0x32/0x33 or the body is shorter than its fields
            and sonar count say.
    """
    if not body or body[0] not in STANDARD_SIP_TYPES:
        kind = f"0x{body[0]:02X}" if body else "empty"
        raise ProtocolError(f"not a standard SIP (type {kind}; expected 0x32 or 0x33)")
    if len(body) < _SIP_FIXED:
        raise ProtocolError(f"standard SIP too short: {len(body)} body bytes, need {_SIP_FIXED}")
    b = body
    x_raw = (b[1] | (b[2] << 8)) & POS_MASK
    y_raw = (b[3] | (b[4] << 8)) & POS_MASK
    th_raw = _int16(b[5], b[6])
    left_mm = _int16(b[7], b[8]) * params.vel_conv
    right_mm = _int16(b[9], b[10]) * params.vel_conv
    battery_v = b[11] * 0.1
    stall = b[12] | (b[13] << 8)
    control = _int16(b[14], b[15])
    flags = b[16] | (b[17] << 8)
    compass = b[18] * 2
    n = b[19]
    end = _SIP_FIXED + _SONAR_PAIR * n
    if len(b) < end:
        raise ProtocolError(
            f"standard SIP announces {n} sonar readings but has room for "
            f"{(len(b) - _SIP_FIXED) // _SONAR_PAIR}"
        )
    sonar = []
    for i in range(n):
        k = _SIP_FIXED + _SONAR_PAIR * i
        sonar.append((b[k], (b[k + 1] | (b[k + 2] << 8)) * params.range_conv / 1000.0))
    io = None
    arcos = None
    if len(b) >= end + IO_BYTES:
        ga, analog, digin, digout = struct.unpack_from("<HBBB", b, end)
        io = SIPIO(ga, analog, digin, digout)
        arcos = parse_arcos_tail(b[end + IO_BYTES :])
    rot_vel = (right_mm - left_mm) / 2.0 * params.diff_conv
    if arcos is not None:
        battery_v = arcos.battery_v
        if arcos.rot_vel is not None:
            rot_vel = arcos.rot_vel
    return StandardSIP(
        moving=b[0] == SIP_MOVING,
        x_raw=x_raw,
        y_raw=y_raw,
        th_raw=th_raw,
        theta=wrap_angle(th_raw * params.angle_conv),
        left_vel=left_mm / 1000.0,
        right_vel=right_mm / 1000.0,
        battery_v=battery_v,
        stall_bumpers=stall,
        control_raw=control,
        flags=flags,
        compass_deg=compass,
        sonar=tuple(sonar),
        trans_vel=(left_mm + right_mm) / 2000.0,
        rot_vel=rot_vel,
        extra=bytes(b[end:]),
        io=io,
        arcos=arcos,
    )


def encode_standard_sip(
    *,
    moving: bool,
    x_raw: int,
    y_raw: int,
    th_raw: int,
    left_vel_raw: int,
    right_vel_raw: int,
    battery_decivolts: int,
    stall_bumpers: int = 0,
    control_raw: int = 0,
    flags: int = 0,
    compass_raw: int = 0,
    sonar: Sequence[tuple[int, int]] = (),
    extra: bytes = b"\x00\x00\x00\x00\x00",
) -> bytes:
    """Build a standard SIP body from raw robot units (used by the emulator and tests).

    Positions are masked to 15 bits; ``th_raw``, the velocities and ``control_raw`` are
    int16; ``sonar`` is a sequence of ``(index, raw range)`` with raw range in 0..65535.

    Raises:
        ProtocolError: if a value does not fit its field.
    """
    if len(sonar) > 255:
        raise ProtocolError("at most 255 sonar readings fit one SIP")
    try:
        head = struct.pack(
            "<BHHhhhBHhHBB",
            SIP_MOVING if moving else SIP_STOPPED,
            x_raw & POS_MASK,
            y_raw & POS_MASK,
            th_raw,
            left_vel_raw,
            right_vel_raw,
            battery_decivolts,
            stall_bumpers,
            control_raw,
            flags,
            compass_raw,
            len(sonar),
        )
        pairs = b"".join(struct.pack("<BH", i, r) for i, r in sonar)
    except struct.error as exc:
        raise ProtocolError(f"SIP field out of range: {exc}") from exc
    return head + pairs + bytes(extra)


# ----------------------------------------------------------------------------- SYNC2 identity


@dataclass(frozen=True)
class RobotIdentity:
    """The three strings of the SYNC2 echo."""

    name: str
    robot_class: str
    subclass: str


def parse_sync2(body: bytes) -> RobotIdentity:
    """Decode a SYNC2 echo body: ``02`` then name, class, subclass, each NUL-terminated.

    Missing strings (some robots send fewer) decode as ``""``.

    Raises:
        ProtocolError: if the body is not a SYNC2 echo.
    """
    if not body or body[0] != Command.SYNC2:
        raise ProtocolError("not a SYNC2 echo")
    parts = bytes(body[1:]).split(b"\x00")
    strings = [p.decode("latin-1") for p in parts[:3]]
    strings += [""] * (3 - len(strings))
    return RobotIdentity(*strings)


def encode_sync2(identity: RobotIdentity) -> bytes:
    """The SYNC2 echo body a robot sends."""
    parts = (identity.name, identity.robot_class, identity.subclass)
    return bytes([Command.SYNC2]) + b"".join(p.encode("latin-1") + b"\x00" for p in parts)


# ----------------------------------------------------------------------------- CONFIG packet

#: Fields of the CONFIG packet in order: (name, kind) with kind ``s`` a NUL-terminated
#: string, ``B`` / ``b`` an unsigned / signed byte, ``H`` / ``h`` an unsigned / signed
#: 16-bit int, ``I`` an unsigned 32-bit int (all little-endian). The order and types are
#: those ARIA's ``ArRobotConfigPacketReader`` reads. P2OS stops at ``watchdog_ms``; ARCOS
#: versions stop at different places (MobileSim after ``powerbot_charge_threshold``);
#: the parser keeps what is there.
CONFIG_FIELDS: tuple[tuple[str, str], ...] = (
    ("robot_type", "s"),
    ("subtype", "s"),
    ("serial_number", "s"),
    ("four_motors", "B"),
    ("rot_vel_top", "H"),  # deg/s
    ("trans_vel_top", "H"),  # mm/s
    ("rot_accel_top", "H"),  # deg/s^2
    ("trans_accel_top", "H"),  # mm/s^2
    ("pwm_max", "H"),
    ("name", "s"),
    ("sip_cycle_ms", "B"),
    ("host_baud", "B"),  # 0 9600, 1 19200, 2 38400, 3 57600, 4 115200
    ("aux_baud", "B"),
    ("gripper", "H"),
    ("front_sonar", "H"),
    ("rear_sonar", "B"),
    ("low_battery_decivolts", "H"),
    ("rev_count", "H"),
    ("watchdog_ms", "H"),
    # P2OS ends here; ARCOS goes on.
    ("normal_motor_packets", "B"),
    ("stall_val", "H"),
    ("stall_count", "H"),
    ("joy_vel", "H"),
    ("joy_rot_vel", "H"),
    ("rot_vel_max", "H"),  # deg/s
    ("trans_vel_max", "H"),  # mm/s
    ("rot_accel", "H"),
    ("rot_decel", "H"),
    ("rot_kp", "H"),
    ("rot_kv", "H"),
    ("rot_ki", "H"),
    ("trans_accel", "H"),
    ("trans_decel", "H"),
    ("trans_kp", "H"),
    ("trans_kv", "H"),
    ("trans_ki", "H"),
    ("front_bumps", "B"),
    ("rear_bumps", "B"),
    ("charger", "B"),
    ("sonar_cycle", "B"),  # ms
    ("reset_baud", "B"),
    ("gyro_type", "B"),
    ("drift_factor", "h"),
    ("aux2_baud", "B"),
    ("aux3_baud", "B"),
    ("ticks_mm", "H"),  # encoder ticks per mm of tire travel
    ("shutdown_decivolts", "H"),
    ("firmware_version", "s"),
    ("gyro_cw", "H"),
    ("gyro_ccw", "H"),
    ("kinematics_delay", "B"),  # ms
    ("lat_vel_top", "H"),  # mm/s
    ("lat_accel_top", "H"),  # mm/s^2
    ("lat_vel_max", "H"),
    ("lat_accel", "H"),
    ("lat_decel", "H"),
    ("powerbot_charge_threshold", "H"),  # MobileSim's CONFIG ends here
    ("pdb_port", "B"),
    ("gyro_rate_limit", "H"),
    ("high_temperature_shutdown", "b"),  # deg C
    ("power_bits", "H"),
    ("battery_type", "B"),
    ("state_of_charge_low", "H"),
    ("state_of_charge_shutdown", "H"),
    ("bootloader_version", "s"),
    ("config_flags", "I"),
    ("gyro_fw_version", "h"),
)


#: The first CONFIG field P2OS does not send: its presence says ARCOS.
ARCOS_CONFIG_FIELD = "normal_motor_packets"


@dataclass(frozen=True)
class ConfigPacket:
    """A decoded CONFIG packet: every field present, by name (see :data:`CONFIG_FIELDS`)."""

    fields: dict[str, int | str]

    @property
    def firmware(self) -> str:
        """``"arcos"`` if the packet carries fields past WATCHDOG, else ``"p2os"``."""
        return ARCOS if ARCOS_CONFIG_FIELD in self.fields else P2OS

    def get(self, name: str, default: int | str | None = None) -> int | str | None:
        """A field's value, or ``default`` if this firmware did not send it."""
        return self.fields.get(name, default)


def parse_config(body: bytes) -> ConfigPacket:
    """Decode a CONFIG packet body (type 0x20 first); a short (old firmware) packet is fine.

    Raises:
        ProtocolError: if the body is not a CONFIG packet.
    """
    if not body or body[0] != CONFIG_PACKET:
        raise ProtocolError("not a CONFIG packet (type 0x20)")
    values: dict[str, int | str] = {}
    i = 1
    n = len(body)
    for name, kind in CONFIG_FIELDS:
        if kind == "s":
            end = body.find(b"\x00", i)
            if end < 0:
                break
            values[name] = bytes(body[i:end]).decode("latin-1")
            i = end + 1
        else:
            size = struct.calcsize("<" + kind)
            if i + size > n:
                break
            values[name] = struct.unpack_from("<" + kind, body, i)[0]
            i += size
    return ConfigPacket(values)


def encode_config(values: dict[str, int | str]) -> bytes:
    """Build a CONFIG packet body; fields are written in order up to the first one missing."""
    out = bytearray([CONFIG_PACKET])
    for name, kind in CONFIG_FIELDS:
        if name not in values:
            break
        v = values[name]
        if kind == "s":
            out += str(v).encode("latin-1") + b"\x00"
        else:
            out += struct.pack("<" + kind, int(v))
    return bytes(out)


# ----------------------------------------------------------------------------- odometry, sonar


class Odometry:
    """Unwraps the 15-bit SIP positions into a continuous pose (m, m, rad).

    The first SIP after :meth:`reset` (or after creation) defines the frame origin: the pose
    is then expressed relative to the robot's pose in that SIP. After a SETO that SIP reads
    (0, 0, 0) anyway; the relative frame also covers firmware that ignores SETO.
    """

    def __init__(self, params: RobotParams) -> None:
        self.params = params
        self.reset()

    def reset(self) -> None:
        """Make the next SIP the origin of the odometry frame."""
        self._last: tuple[int, int] | None = None
        self._ux = 0  # unwrapped position units since the origin SIP
        self._uy = 0
        self._origin: tuple[float, float, float] | None = None
        self._pose = (0.0, 0.0, 0.0)

    @staticmethod
    def wrap_delta(new: int, old: int) -> int:
        """Signed change between two 15-bit positions, taking the shorter way round."""
        return ((new - old + _POS_HALF) & POS_MASK) - _POS_HALF

    def update(self, sip: StandardSIP) -> tuple[float, float, float]:
        """Fold in one SIP; return the pose (x m, y m, theta rad) in the odometry frame."""
        if self._last is None:
            self._ux, self._uy = sip.x_raw, sip.y_raw
        else:
            self._ux += self.wrap_delta(sip.x_raw, self._last[0])
            self._uy += self.wrap_delta(sip.y_raw, self._last[1])
        self._last = (sip.x_raw, sip.y_raw)
        conv = self.params.dist_conv / 1000.0
        x, y, th = self._ux * conv, self._uy * conv, sip.theta
        if self._origin is None:
            self._origin = (x, y, th)
        ox, oy, oth = self._origin
        c, s = math.cos(oth), math.sin(oth)
        dx, dy = x - ox, y - oy
        self._pose = (c * dx + s * dy, -s * dx + c * dy, wrap_angle(th - oth))
        return self._pose

    @property
    def pose(self) -> tuple[float, float, float]:
        """The last pose (x m, y m, theta rad) in the odometry frame."""
        return self._pose


@dataclass
class SonarBank:
    """The last range of each sonar and the time it arrived.

    Attributes:
        count: number of sonars kept (the front ring: 8).
        ranges: last range of each sonar (m); ``pioneer.SONAR_MAX_RANGE`` until first read.
        stamps: ``time.monotonic()`` of each sonar's last reading; ``-inf`` if never read.
    """

    count: int = pioneer.NUM_SONARS
    ranges: np.ndarray = field(init=False)
    stamps: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        self.clear()

    def clear(self) -> None:
        """Forget every reading."""
        self.ranges = np.full(self.count, pioneer.SONAR_MAX_RANGE, dtype=np.float64)
        self.stamps = np.full(self.count, -np.inf, dtype=np.float64)

    def update(self, readings: Iterable[tuple[int, float]], stamp: float | None = None) -> None:
        """Store ``(index, range m)`` readings; indices beyond ``count`` are ignored."""
        t = time.monotonic() if stamp is None else stamp
        for index, rng in readings:
            if 0 <= index < self.count:
                self.ranges[index] = rng
                self.stamps[index] = t

    def ages(self, now: float | None = None) -> np.ndarray:
        """Seconds since each sonar was last read (``inf`` if never)."""
        t = time.monotonic() if now is None else now
        return t - self.stamps

    def clipped(self) -> np.ndarray:
        """The ranges clipped to the sonar's span [0.1 m, 5 m] (a copy)."""
        return np.clip(self.ranges, pioneer.SONAR_MIN_RANGE, pioneer.SONAR_MAX_RANGE)
