"""P2OS protocol constants: packet framing, command numbers, argument and packet types.

These are the numbers of the Pioneer's P2OS/ARCOS serial protocol (see ``docs/p2os.md``
and docs/design.md section 5). Client -> robot packets carry a command number in ``body[0]``;
robot -> client packets carry a packet type there.
"""

from __future__ import annotations

from enum import IntEnum

#: The two header bytes that start every packet.
HEADER = b"\xfa\xfb"
HEADER0 = 0xFA
HEADER1 = 0xFB

#: The count byte is the number of body bytes plus the 2 checksum bytes.
#: The shortest packet has a 1-byte body (count 3).
MIN_COUNT = 3
#: The manuals limit a packet to 200 bytes after the count byte (body + checksum).
MAX_COUNT = 200
#: Largest body a packet can carry (bytes).
MAX_BODY = MAX_COUNT - 2

#: Argument type bytes that follow the command byte.
ARG_INT = 0x3B  # positive integer: 2 bytes, little-endian
ARG_NINT = 0x1B  # negative integer: 2 bytes of magnitude, little-endian
ARG_STR = 0x2B  # string: a length byte, then the bytes
#: Largest magnitude an integer argument carries (2 bytes).
MAX_INT_MAGNITUDE = 0xFFFF


class Command(IntEnum):
    """Client command numbers (the first body byte of a client packet)."""

    SYNC0 = 0
    SYNC1 = 1
    SYNC2 = 2
    PULSE = 0
    OPEN = 1
    CLOSE = 2
    ENABLE = 4
    SETA = 5
    SETV = 6
    SETO = 7
    MOVE = 8
    ROTATE = 9
    SETRV = 10
    VEL = 11
    HEAD = 12
    DHEAD = 13
    CONFIG = 18
    ENCODER = 19
    RVEL = 21
    DCHEAD = 22
    SETRA = 23
    SONAR = 28
    STOP = 29
    DIGOUT = 30
    VEL2 = 32
    IOREQUEST = 40
    BUMPSTALL = 44
    E_STOP = 55


#: Commands P2OS's command table does not have (the Pioneer 2 manuals list no number 9):
#: a P2OS robot ignores them without an answer. ARCOS takes ROTATE as RVEL.
ARCOS_ONLY_COMMANDS = frozenset({Command.ROTATE})

#: Human-readable command names by number; SYNC0/1/2 share numbers with PULSE/OPEN/CLOSE,
#: and the name used here is the one that applies once the connection is open.
COMMAND_NAMES: dict[int, str] = {
    0: "PULSE",
    1: "OPEN",
    2: "CLOSE",
    4: "ENABLE",
    5: "SETA",
    6: "SETV",
    7: "SETO",
    8: "MOVE",
    9: "ROTATE",
    10: "SETRV",
    11: "VEL",
    12: "HEAD",
    13: "DHEAD",
    18: "CONFIG",
    19: "ENCODER",
    21: "RVEL",
    22: "DCHEAD",
    23: "SETRA",
    28: "SONAR",
    29: "STOP",
    30: "DIGOUT",
    32: "VEL2",
    40: "IOREQUEST",
    44: "BUMPSTALL",
    55: "E_STOP",
}

#: Standard SIP packet types: 0x32 when the motors are stopped, 0x33 when moving.
SIP_STOPPED = 0x32
SIP_MOVING = 0x33
STANDARD_SIP_TYPES = frozenset({SIP_STOPPED, SIP_MOVING})
#: Configuration packet type (the answer to CONFIG).
CONFIG_PACKET = 0x20
#: Encoder packet type (the answer to ENCODER): left S4, right S4 ticks.
ENCODER_PACKET = 0x90
#: IO packet type (the answer to IOREQUEST): digital in, digital out, analog in.
IO_PACKET = 0xF0
#: VEL2's default divisor: each wheel's signed byte is this many mm/s.
VEL2_DIVISOR_MM_S = 20

#: The robot's SIP cycle (s); equal to ``pioneer.CONTROL_PERIOD`` by design.
SIP_CYCLE_S = 0.1
#: With no client packet for this long the robot stops its motors (s).
WATCHDOG_S = 2.0
#: A client must send a packet at least this often to keep the watchdog quiet (s).
MAX_KEEPALIVE_S = 0.5
#: Default serial speed of a P2-DX's host port (bits/s).
DEFAULT_BAUD = 9600


def command_name(number: int) -> str:
    """Name of a command number, or ``"CMD<n>"`` for one this package does not know."""
    return COMMAND_NAMES.get(number, f"CMD{number}")
