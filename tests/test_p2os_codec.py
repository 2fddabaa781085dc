"""P2OS codec: checksum, the bytes of every command, argument types, the decoder (fuzzed)."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from facl_nav.p2os.codec import (
    Decoder,
    ProtocolError,
    checksum,
    encode_argument,
    encode_command,
    encode_packet,
    parse_command,
)
from facl_nav.p2os.protocol import MAX_BODY, Command

# Expected bytes computed by hand from the manual's rule (body words big-endian, summed and
# masked to 16 bits, odd last byte XORed, checksum high byte first).
COMMAND_BYTES = [
    (Command.SYNC0, None, "FA FB 03 00 00 00"),
    (Command.SYNC1, None, "FA FB 03 01 00 01"),
    (Command.SYNC2, None, "FA FB 03 02 00 02"),
    (Command.PULSE, None, "FA FB 03 00 00 00"),
    (Command.OPEN, None, "FA FB 03 01 00 01"),
    (Command.CLOSE, None, "FA FB 03 02 00 02"),
    (Command.SETO, None, "FA FB 03 07 00 07"),
    (Command.STOP, None, "FA FB 03 1D 00 1D"),
    (Command.E_STOP, None, "FA FB 03 37 00 37"),
    (Command.ENABLE, 1, "FA FB 06 04 3B 01 00 05 3B"),
    (Command.ENABLE, 0, "FA FB 06 04 3B 00 00 04 3B"),
    (Command.SONAR, 1, "FA FB 06 1C 3B 01 00 1D 3B"),
    (Command.SONAR, 0, "FA FB 06 1C 3B 00 00 1C 3B"),
    (Command.CONFIG, 1, "FA FB 06 12 3B 01 00 13 3B"),
    (Command.VEL, 0, "FA FB 06 0B 3B 00 00 0B 3B"),
    (Command.VEL, 200, "FA FB 06 0B 3B C8 00 D3 3B"),
    (Command.VEL, -200, "FA FB 06 0B 1B C8 00 D3 1B"),
    (Command.VEL, 300, "FA FB 06 0B 3B 2C 01 37 3C"),
    (Command.VEL, 1000, "FA FB 06 0B 3B E8 03 F3 3E"),
    (Command.RVEL, 0, "FA FB 06 15 3B 00 00 15 3B"),
    (Command.RVEL, 10, "FA FB 06 15 3B 0A 00 1F 3B"),
    (Command.RVEL, -10, "FA FB 06 15 1B 0A 00 1F 1B"),
    (Command.BUMPSTALL, 3, "FA FB 06 2C 3B 03 00 2F 3B"),
    (Command.SETV, 350, "FA FB 06 06 3B 5E 01 64 3C"),
    (Command.SETRV, 20, "FA FB 06 0A 3B 14 00 1E 3B"),
    (Command.SETA, 300, "FA FB 06 05 3B 2C 01 31 3C"),
    (Command.SETRA, 100, "FA FB 06 17 3B 64 00 7B 3B"),
    (Command.HEAD, 90, "FA FB 06 0C 3B 5A 00 66 3B"),
    (Command.DHEAD, -45, "FA FB 06 0D 1B 2D 00 3A 1B"),
    (Command.MOVE, 500, "FA FB 06 08 3B F4 01 FC 3C"),
    (Command.ROTATE, 30, "FA FB 06 09 3B 1E 00 27 3B"),
    (Command.VEL2, 0x0A0A, "FA FB 06 20 3B 0A 0A 2A 45"),
    (0x10, "ab", "FA FB 07 10 2B 02 61 62 12 EE"),
]


@pytest.mark.parametrize(("command", "arg", "expected"), COMMAND_BYTES)
def test_command_bytes(command: int, arg: int | str | None, expected: str) -> None:
    assert encode_command(command, arg) == bytes.fromhex(expected)


def test_checksum_masks_after_each_add_and_xors_odd_byte() -> None:
    assert checksum(b"\xff\xff\xff\xff") == 0xFFFE
    assert checksum(b"\xff\xff\xff\xff\x01") == 0xFFFF
    assert checksum(b"\x12") == 0x0012
    assert checksum(b"\x12\x34\x56") == 0x1234 ^ 0x56


def test_argument_types() -> None:
    assert encode_argument(None) == b""
    assert encode_argument(0) == b"\x3b\x00\x00"
    assert encode_argument(65535) == b"\x3b\xff\xff"
    assert encode_argument(-1) == b"\x1b\x01\x00"
    assert encode_argument(-65535) == b"\x1b\xff\xff"
    assert encode_argument(b"\x00\x01") == b"\x2b\x02\x00\x01"
    assert encode_argument("") == b"\x2b\x00"


@pytest.mark.parametrize("bad", [65536, -65536, 1 << 20])
def test_integer_out_of_range_is_an_error(bad: int) -> None:
    with pytest.raises(ProtocolError, match="out of range"):
        encode_command(Command.VEL, bad)


@pytest.mark.parametrize("bad", [1.5, True, [1], object()])
def test_other_argument_types_are_rejected(bad: object) -> None:
    with pytest.raises(TypeError, match="int, a str, bytes or None"):
        encode_command(Command.VEL, bad)  # type: ignore[arg-type]


def test_bad_command_number_and_strings() -> None:
    with pytest.raises(ProtocolError, match="0..255"):
        encode_command(256)
    with pytest.raises(ProtocolError, match="ASCII"):
        encode_command(1, "é")
    with pytest.raises(ProtocolError, match="at most"):
        encode_command(1, "x" * MAX_BODY)
    with pytest.raises(ProtocolError, match="1 to"):
        encode_packet(b"")


def test_parse_command_round_trip() -> None:
    for command, arg, _ in COMMAND_BYTES:
        body = Decoder().feed(encode_command(command, arg))[0]
        parsed = parse_command(body)
        assert parsed.command == int(command)
        expected = arg.encode() if isinstance(arg, str) else arg
        assert parsed.arg == expected
    with pytest.raises(ProtocolError, match="unknown argument type"):
        parse_command(b"\x0b\x99\x00\x00")
    with pytest.raises(ProtocolError, match="2 bytes"):
        parse_command(b"\x0b\x3b\x00")


def test_decoder_fragments_garbage_and_errors() -> None:
    good = encode_command(Command.VEL, 123)
    bad_sum = bytearray(encode_command(Command.RVEL, 5))
    bad_sum[-1] ^= 0xFF
    bad_count = b"\xfa\xfb\x02\x00\x00"  # count 2: an empty body
    huge_count = b"\xfa\xfb\xff"
    stream = b"junk\x00" + bytes(bad_sum) + bad_count + huge_count + good + b"\xfa"
    dec = Decoder()
    out = []
    for byte in stream:  # one byte at a time
        out += dec.feed(bytes([byte]))
    assert out == [good[3:-2]]
    assert dec.bad_checksums == 1
    assert dec.bad_counts == 2
    assert dec.pending == 1  # the trailing header byte waits for more


def test_decoder_finds_a_packet_behind_a_false_header() -> None:
    good = encode_command(Command.STOP)
    # A false header whose count covers the real packet; its checksum fails, then the
    # decoder rescans and finds the real packet inside.
    false = b"\xfa\xfb\x08\x01\x02"
    dec = Decoder()
    assert dec.feed(false + good) == [good[3:-2]]


bodies = st.binary(min_size=1, max_size=MAX_BODY)
garbage = st.binary(max_size=20).map(lambda b: b.replace(b"\xfa", b""))


@settings(max_examples=200, deadline=None)
@given(
    st.lists(st.tuples(garbage, bodies), max_size=8),
    st.lists(st.integers(min_value=0, max_value=3000), max_size=12),
)
def test_fuzz_decoder_recovers_every_packet_in_any_fragments(
    items: list[tuple[bytes, bytes]], cuts: list[int]
) -> None:
    stream = b"".join(g + encode_packet(b) for g, b in items)
    points = sorted({min(c, len(stream)) for c in cuts} | {0, len(stream)})
    dec = Decoder()
    out: list[bytes] = []
    for a, b in zip(points, points[1:], strict=False):
        out += dec.feed(stream[a:b])
    # Bodies may contain headers of their own, but each real packet comes out intact.
    assert out == [b for _, b in items]
    assert dec.pending == 0


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=2000), st.integers(min_value=1, max_value=64))
def test_fuzz_decoder_never_hangs_on_noise(noise: bytes, chunk: int) -> None:
    dec = Decoder()
    for i in range(0, len(noise), chunk):
        for body in dec.feed(noise[i : i + chunk]):
            assert 1 <= len(body) <= MAX_BODY
        assert dec.pending <= 3 + 200  # bounded: never more than one candidate packet


@settings(max_examples=200, deadline=None)
@given(
    bodies.map(lambda b: b.replace(b"\xfa", b"\x00")),
    st.integers(min_value=0),
    st.integers(min_value=1, max_value=255),
    bodies,
)
def test_fuzz_corrupted_body_is_rejected_and_next_packet_survives(
    body: bytes, where: int, flip: int, nxt: bytes
) -> None:
    pkt = bytearray(encode_packet(body))
    i = 3 + where % len(body)
    pkt[i] ^= flip
    if pkt[i] == 0xFA:  # a new header inside would be a different stream; keep it simple
        pkt[i] ^= 0x01 if flip != 0x01 else 0x02
    dec = Decoder()
    out = dec.feed(bytes(pkt) + encode_packet(nxt))
    # The corrupted body never comes out (unless the next packet happens to carry it).
    assert out.count(bytes(pkt[3:-2])) == (1 if bytes(pkt[3:-2]) == nxt else 0)
    assert out[-1] == nxt
    assert dec.bad_checksums >= 1
