"""P2OS packet codec: checksum, packet and command encoding, an incremental decoder.

A packet is ``FA FB N body CHK_HI CHK_LO`` with ``N = len(body) + 2``. The checksum covers
the body only: its bytes are added as big-endian 16-bit words (masked to 16 bits after each
addition) and an odd last byte is XORed in; it is sent high byte first. Every other
integer of the protocol is little-endian.
"""

from __future__ import annotations

from dataclasses import dataclass

from facl_nav.p2os.protocol import (
    ARG_INT,
    ARG_NINT,
    ARG_STR,
    HEADER,
    HEADER0,
    HEADER1,
    MAX_BODY,
    MAX_COUNT,
    MAX_INT_MAGNITUDE,
    MIN_COUNT,
)

Argument = int | str | bytes | None


class ProtocolError(ValueError):
    """A packet or an argument that the P2OS protocol does not allow."""


def checksum(body: bytes) -> int:
    """The P2OS checksum of a packet body (an int in 0..0xFFFF)."""
    c = 0
    n = len(body)
    i = 0
    while n - i > 1:
        c = (c + ((body[i] << 8) | body[i + 1])) & 0xFFFF
        i += 2
    if n - i == 1:
        c ^= body[i]
    return c


def encode_packet(body: bytes) -> bytes:
    """Frame a body (command or packet type first) into a complete packet.

    Raises:
        ProtocolError: if the body is empty or longer than ``MAX_BODY`` (198) bytes.
    """
    body = bytes(body)
    if not 1 <= len(body) <= MAX_BODY:
        raise ProtocolError(f"a packet body must hold 1 to {MAX_BODY} bytes, got {len(body)}")
    c = checksum(body)
    return HEADER + bytes([len(body) + 2]) + body + bytes([c >> 8, c & 0xFF])


def encode_argument(arg: Argument) -> bytes:
    """Encode one command argument with its type byte.

    ``int``: 0x3B and the value (little-endian) when >= 0, 0x1B and the magnitude when < 0;
    the magnitude must fit 2 bytes (at most 65535). ``str`` (ASCII) or ``bytes``: 0x2B, a
    length byte, then the bytes. ``None``: no argument (empty).

    Raises:
        ProtocolError: for an integer out of range, a too long or non-ASCII string.
        TypeError: for any other argument type (floats included: convert explicitly).
    """
    if arg is None:
        return b""
    if isinstance(arg, bool) or not isinstance(arg, int | str | bytes | bytearray):
        raise TypeError(
            f"a P2OS argument is an int, a str, bytes or None, got {type(arg).__name__}"
        )
    if isinstance(arg, int):
        magnitude = abs(arg)
        if magnitude > MAX_INT_MAGNITUDE:
            raise ProtocolError(
                f"integer argument {arg} is out of range: its magnitude must be at most "
                f"{MAX_INT_MAGNITUDE} (2 bytes)"
            )
        kind = ARG_INT if arg >= 0 else ARG_NINT
        return bytes([kind, magnitude & 0xFF, magnitude >> 8])
    if isinstance(arg, str):
        try:
            data = arg.encode("ascii")
        except UnicodeEncodeError as exc:
            raise ProtocolError(f"string argument {arg!r} must be ASCII") from exc
    else:
        data = bytes(arg)
    limit = MAX_BODY - 3  # command byte, type byte, length byte
    if len(data) > limit:
        raise ProtocolError(f"string argument is {len(data)} bytes long; at most {limit}")
    return bytes([ARG_STR, len(data)]) + data


def encode_command(command: int, arg: Argument = None) -> bytes:
    """A complete client packet: command number, optional argument, framing, checksum.

    Raises:
        ProtocolError: for a command number outside 0..255 or a bad argument.
    """
    if isinstance(command, bool) or not isinstance(command, int) or not 0 <= command <= 255:
        raise ProtocolError(f"a command number is an int in 0..255, got {command!r}")
    return encode_packet(bytes([int(command)]) + encode_argument(arg))


@dataclass(frozen=True)
class CommandPacket:
    """A decoded client packet: the command number and its argument (None if absent)."""

    command: int
    arg: int | bytes | None


def parse_command(body: bytes) -> CommandPacket:
    """Decode a client packet body into its command number and argument.

    Raises:
        ProtocolError: for an empty body, an unknown argument type or a truncated argument.
    """
    if not body:
        raise ProtocolError("empty command body")
    command = body[0]
    rest = body[1:]
    if not rest:
        return CommandPacket(command, None)
    kind = rest[0]
    if kind in (ARG_INT, ARG_NINT):
        if len(rest) != 3:
            raise ProtocolError(
                f"command {command}: an integer argument takes 2 bytes, got {len(rest) - 1}"
            )
        magnitude = rest[1] | (rest[2] << 8)
        return CommandPacket(command, magnitude if kind == ARG_INT else -magnitude)
    if kind == ARG_STR:
        # Three forms in use: a length byte then the bytes (P2OS), the same followed by a
        # NUL (ARIA), and the bytes alone, NUL-terminated or not.
        data = bytes(rest[1:])
        if data and data[0] == len(data) - 1:
            return CommandPacket(command, data[1:])
        if len(data) >= 2 and data[0] == len(data) - 2 and data[-1] == 0:
            return CommandPacket(command, data[1:-1])
        if data and 0 < data[0] < 0x20:
            raise ProtocolError(f"command {command}: string argument length does not match")
        return CommandPacket(command, data.rstrip(b"\x00"))
    raise ProtocolError(
        f"command {command}: unknown argument type 0x{kind:02X} "
        f"(allowed: 0x{ARG_INT:02X}, 0x{ARG_NINT:02X}, 0x{ARG_STR:02X})"
    )


class Decoder:
    """Incremental packet decoder: feed bytes in any fragments, get whole packet bodies.

    Bytes before a header are skipped as garbage. A count outside 3..200 or a bad checksum
    rejects the candidate packet: the decoder drops its first header byte and searches again,
    so a packet hidden behind a false header is still found. Each call to :meth:`feed`
    consumes or keeps every byte and returns at once: the decoder never waits and never
    loops without progress. Counters record what was skipped.
    """

    def __init__(self) -> None:
        self._buf = bytearray()
        #: Bytes dropped while looking for a header.
        self.garbage_bytes = 0
        #: Candidate packets dropped for a bad checksum.
        self.bad_checksums = 0
        #: Candidate packets dropped for a count outside 3..200.
        self.bad_counts = 0
        #: Good packets decoded.
        self.packets = 0

    @property
    def pending(self) -> int:
        """Bytes held, waiting for the rest of a packet."""
        return len(self._buf)

    def reset(self) -> None:
        """Forget any partial packet (the counters are kept)."""
        self._buf.clear()

    def feed(self, data: bytes) -> list[bytes]:
        """Add received bytes; return the bodies of every packet they complete, in order."""
        buf = self._buf
        buf.extend(data)
        out: list[bytes] = []
        while True:
            start = buf.find(HEADER0)
            if start < 0:
                self.garbage_bytes += len(buf)
                buf.clear()
                return out
            if start:
                self.garbage_bytes += start
                del buf[:start]
            if len(buf) < 2:
                return out
            if buf[1] != HEADER1:
                self.garbage_bytes += 1
                del buf[0]
                continue
            if len(buf) < 3:
                return out
            count = buf[2]
            if not MIN_COUNT <= count <= MAX_COUNT:
                self.bad_counts += 1
                self.garbage_bytes += 1
                del buf[0]
                continue
            total = 3 + count
            if len(buf) < total:
                return out
            body = bytes(buf[3 : total - 2])
            received = (buf[total - 2] << 8) | buf[total - 1]
            if received != checksum(body):
                self.bad_checksums += 1
                self.garbage_bytes += 1
                del buf[0]
                continue
            del buf[:total]
            self.packets += 1
            out.append(body)
