"""Hand-built SIPs decoded into SI units; CONFIG and SYNC2 packets; robot parameter table."""

from __future__ import annotations

import logging
import math
import struct

import numpy as np
import pytest

from facl_nav.p2os.codec import Decoder, ProtocolError, checksum, encode_packet
from facl_nav.p2os.params import ROBOT_PARAMS, RobotParams, params_for
from facl_nav.p2os.sip import (
    CONFIG_FIELDS,
    Odometry,
    RobotIdentity,
    SonarBank,
    encode_config,
    encode_standard_sip,
    encode_sync2,
    parse_config,
    parse_standard_sip,
    parse_sync2,
)

P2DX = ROBOT_PARAMS["p2dx"]


def hand_sip(
    *,
    kind: int = 0x32,
    x: int = 0,
    y: int = 0,
    th: int = 0,
    lvel: int = 0,
    rvel: int = 0,
    battery: int = 125,
    stall: int = 0,
    control: int = 0,
    flags: int = 0x0003,
    compass: int = 0,
    sonar: tuple[tuple[int, int], ...] = (),
) -> bytes:
    """A complete SIP, byte by byte at the manual's offsets from the FA byte."""
    pkt = bytearray(b"\xfa\xfb\x00")  # count filled in below
    pkt.append(kind)  # 3
    pkt += x.to_bytes(2, "little")  # 4-5
    pkt += y.to_bytes(2, "little")  # 6-7
    pkt += th.to_bytes(2, "little", signed=True)  # 8-9
    pkt += lvel.to_bytes(2, "little", signed=True)  # 10-11
    pkt += rvel.to_bytes(2, "little", signed=True)  # 12-13
    pkt.append(battery)  # 14
    pkt += stall.to_bytes(2, "little")  # 15-16
    pkt += control.to_bytes(2, "little", signed=True)  # 17-18
    pkt += flags.to_bytes(2, "little")  # 19-20
    pkt.append(compass)  # 21
    pkt.append(len(sonar))  # 22
    for index, rng in sonar:
        pkt.append(index)
        pkt += rng.to_bytes(2, "little")
    pkt += b"\x00" * 5  # gripper, anport, analog, digin, digout
    body = bytes(pkt[3:])
    pkt[2] = len(body) + 2
    c = checksum(body)
    pkt += bytes([c >> 8, c & 0xFF])
    return bytes(pkt)


def decode_one(packet: bytes) -> bytes:
    (body,) = Decoder().feed(packet)
    return body


def test_standard_sip_fields_in_si_units() -> None:
    pkt = hand_sip(
        kind=0x33,
        x=1000,
        y=32767,
        th=1024,
        lvel=-100,
        rvel=300,
        battery=127,
        stall=0x0201 | 0x0004,
        control=-512,
        flags=0x0003,
        compass=45,
        sonar=((0, 1000), (7, 18657), (3, 0)),
    )
    sip = parse_standard_sip(decode_one(pkt), P2DX)
    assert sip.moving
    assert sip.x_raw == 1000 and sip.y_raw == 32767
    assert sip.theta == pytest.approx(1024 * 0.001534)
    assert sip.left_vel == pytest.approx(-0.1)
    assert sip.right_vel == pytest.approx(0.3)
    assert sip.trans_vel == pytest.approx(0.1)
    assert sip.rot_vel == pytest.approx(400 / 2 * 0.0056)
    assert sip.battery_v == pytest.approx(12.7)
    assert sip.left_stalled and not sip.right_stalled
    assert sip.front_bumpers == 0x01 and sip.rear_bumpers == 0x02
    assert sip.bumped and sip.stalled
    assert sip.control_raw == -512
    assert sip.motors_enabled and sip.sonar_enabled
    assert sip.compass_deg == 90
    assert [i for i, _ in sip.sonar] == [0, 7, 3]
    assert [r for _, r in sip.sonar] == pytest.approx([0.268, 18657 * 0.268e-3, 0.0])
    assert sip.extra == b"\x00" * 5


def test_heading_wraps_to_minus_pi_pi() -> None:
    for th, expected in (
        (0, 0.0),
        (2048, 2048 * 0.001534 - 2 * math.pi),
        (3072, 3072 * 0.001534 - 2 * math.pi),
    ):
        sip = parse_standard_sip(decode_one(hand_sip(th=th)), P2DX)
        assert sip.theta == pytest.approx(expected, abs=1e-9)
        assert -math.pi < sip.theta <= math.pi


def test_position_uses_15_bits_and_odometry_unwraps() -> None:
    top_bit = parse_standard_sip(decode_one(hand_sip(x=0x8000 | 5)), P2DX)
    assert top_bit.x_raw == 5
    odo = Odometry(P2DX)
    odo.update(parse_standard_sip(decode_one(hand_sip(x=32760, y=3)), P2DX))
    x, y, _ = odo.update(parse_standard_sip(decode_one(hand_sip(x=5, y=32765)), P2DX))
    assert x == pytest.approx(13 * 0.84e-3)  # forward across the wrap
    assert y == pytest.approx(-6 * 0.84e-3)  # backward across the wrap
    x, _, _ = odo.update(parse_standard_sip(decode_one(hand_sip(x=32000, y=32765)), P2DX))
    assert x == pytest.approx((32000 - 32760) * 0.84e-3)


def test_odometry_frame_is_relative_to_first_sip_after_reset() -> None:
    odo = Odometry(P2DX)
    odo.update(parse_standard_sip(decode_one(hand_sip(x=1000, y=1000, th=1024)), P2DX))
    # Robot heading +90 deg: moving +y in the robot's frame is forward.
    x, y, th = odo.update(parse_standard_sip(decode_one(hand_sip(x=1000, y=1100, th=1024)), P2DX))
    assert x == pytest.approx(100 * 0.84e-3) and y == pytest.approx(0.0, abs=1e-5)
    assert th == pytest.approx(0.0)
    odo.reset()
    assert odo.update(parse_standard_sip(decode_one(hand_sip(x=7, y=9)), P2DX)) == (0, 0, 0)


def test_bad_sips_are_errors() -> None:
    with pytest.raises(ProtocolError, match="not a standard SIP"):
        parse_standard_sip(b"\x20\x00", P2DX)
    body = bytearray(decode_one(hand_sip(sonar=((0, 1),))))
    body[19] = 9  # claims 9 readings
    with pytest.raises(ProtocolError, match="9 sonar readings"):
        parse_standard_sip(bytes(body), P2DX)
    with pytest.raises(ProtocolError, match="too short"):
        parse_standard_sip(b"\x32" + b"\x00" * 5, P2DX)


def test_encode_standard_sip_matches_hand_built_bytes() -> None:
    body = encode_standard_sip(
        moving=True,
        x_raw=1000,
        y_raw=32767,
        th_raw=1024,
        left_vel_raw=-100,
        right_vel_raw=300,
        battery_decivolts=127,
        stall_bumpers=0x0205,
        control_raw=-512,
        flags=3,
        compass_raw=45,
        sonar=((0, 1000), (7, 18657), (3, 0)),
    )
    expected = hand_sip(
        kind=0x33,
        x=1000,
        y=32767,
        th=1024,
        lvel=-100,
        rvel=300,
        battery=127,
        stall=0x0205,
        control=-512,
        flags=3,
        compass=45,
        sonar=((0, 1000), (7, 18657), (3, 0)),
    )
    assert encode_packet(body) == expected


def test_sonar_bank_keeps_last_value_and_age() -> None:
    bank = SonarBank()
    assert np.all(bank.ranges == 5.0) and np.all(np.isinf(bank.ages()))
    bank.update([(0, 1.0), (1, 2.0)], stamp=10.0)
    bank.update([(1, 0.05), (12, 1.0)], stamp=10.1)  # index 12 is not on the front ring
    assert bank.ranges[:3] == pytest.approx([1.0, 0.05, 5.0])
    assert bank.ages(now=10.3)[:2] == pytest.approx([0.3, 0.2])
    assert bank.clipped()[1] == pytest.approx(0.1)


def test_sync2_identity() -> None:
    body = b"\x02MyRobot\x00Pioneer\x00p2dx\x00"
    ident = parse_sync2(body)
    assert ident == RobotIdentity("MyRobot", "Pioneer", "p2dx")
    assert encode_sync2(ident) == body
    assert parse_sync2(b"\x02Old\x00") == RobotIdentity("Old", "", "")


def test_config_packet_full_and_truncated() -> None:
    raw = bytearray(b"\x20Pioneer\x00p2dx\x00SN42\x00")
    raw += struct.pack("<BHHHHH", 0, 360, 2200, 300, 2000, 1000)
    raw += b"Emu\x00" + bytes([100, 0, 0])
    full = parse_config(bytes(raw))
    assert full.get("robot_type") == "Pioneer" and full.get("subtype") == "p2dx"
    assert full.get("trans_vel_top") == 2200 and full.get("name") == "Emu"
    assert full.get("sip_cycle_ms") == 100
    assert full.get("gripper") is None  # not sent by this (old) firmware
    values = {name: (f"s{i}" if kind == "s" else i) for i, (name, kind) in enumerate(CONFIG_FIELDS)}
    values["drift_factor"] = -7
    assert parse_config(encode_config(values)).fields == values
    with pytest.raises(ProtocolError, match="CONFIG"):
        parse_config(b"\x32")


def test_params_by_subclass_default_and_override(caplog: pytest.LogCaptureFixture) -> None:
    assert params_for("p2dx") == P2DX
    assert (P2DX.dist_conv, P2DX.angle_conv, P2DX.vel_conv, P2DX.range_conv, P2DX.diff_conv) == (
        0.84,
        0.001534,
        1.0,
        0.268,
        0.0056,
    )
    p3 = params_for("P3DX")
    assert (p3.dist_conv, p3.range_conv) == (0.485, 1.0)
    assert params_for(None) == P2DX
    with caplog.at_level(logging.WARNING):
        assert params_for("mystery-bot") == P2DX
    assert "mystery-bot" in caplog.text
    assert params_for("p2dx", override="p3dx").dist_conv == 0.485
    assert params_for("p2dx", override={"dist_conv": 0.8}).dist_conv == 0.8
    custom = RobotParams("mine", dist_conv=1.0)
    assert params_for("p2dx", override=custom) is custom
    with pytest.raises(ValueError, match="known:"):
        params_for("p2dx", override="nope")
    with pytest.raises(ValueError, match="allowed:"):
        params_for("p2dx", override={"bogus": 1.0})
    with pytest.raises(ValueError, match="must be > 0"):
        RobotParams("bad", dist_conv=0.0)
