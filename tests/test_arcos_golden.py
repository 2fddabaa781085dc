"""Golden bytes of the emulator's packets, for each firmware, built by hand in each test from
the layouts the P2OS and ARCOS manuals document (docs/design.md sections 5 and 5b): the
expected bytes use only ``struct`` and a checksum written here, never facl_nav's encoders.
"""

from __future__ import annotations

import math
import struct

import pytest

from facl_nav.envs import pioneer
from facl_nav.p2os.emulator import RobotModel, default_firmware
from facl_nav.p2os.link import P2OSLink
from facl_nav.p2os.sip import parse_config, parse_standard_sip


def checksum(body: bytes) -> int:
    """The manuals' checksum: big-endian 16-bit word sum of the body, odd byte XORed."""
    c = 0
    n = len(body)
    i = 0
    while n > 1:
        c = (c + ((body[i] << 8) | body[i + 1])) & 0xFFFF
        i += 2
        n -= 2
    if n:
        c ^= body[i]
    return c


def frame(body: bytes) -> bytes:
    c = checksum(body)
    return b"\xfa\xfb" + bytes([len(body) + 2]) + body + bytes([c >> 8, c & 0xFF])


def model(subclass: str = "p2dx", firmware: str | None = None) -> RobotModel:
    return RobotModel(
        "open_field", start=(5.0, 5.0, 0.0), subclass=subclass, firmware=firmware, sonars_per_sip=0
    )


def p2os_sip_head(lvel: int = 0, rvel: int = 0, moving: bool = False) -> bytes:
    """Type .. sonar count of a robot at the odometry origin, sonar on, motors off."""
    return (
        bytes([0x33 if moving else 0x32])
        + b"\x00\x00"  # XPOS
        + b"\x00\x00"  # YPOS
        + b"\x00\x00"  # THPOS
        + struct.pack("<hh", lvel, rvel)  # L VEL, R VEL
        + bytes([125])  # BATTERY 12.5 V in 0.1 V
        + b"\x00\x00"  # STALL_AND_BUMPERS
        + b"\x00\x00"  # CONTROL
        + b"\x02\x00"  # FLAGS: sonar array 1 on, motors disabled
        + b"\x00"  # COMPASS
        + b"\x00"  # SONAR COUNT
    )


IO_BLOCK = b"\x00\x00" + b"\x00" + b"\x00" + b"\x00"  # gripper/anport, analog, digin, digout


def test_default_firmware_follows_the_subclass() -> None:
    assert default_firmware("p2dx") == "p2os"
    assert default_firmware("p2at8") == "p2os"
    assert default_firmware("p3dx") == "arcos"
    assert default_firmware("P3AT") == "arcos"
    assert model("p3dx").firmware == "arcos"
    assert model("p2dx").firmware == "p2os"
    assert model("p3dx", "p2os").firmware == "p2os"


def test_p2os_standard_sip_golden() -> None:
    m = model("p2dx")
    expected = frame(p2os_sip_head() + IO_BLOCK)
    assert frame(m.sip_body()) == expected
    assert len(expected) == 3 + 25 + 2


def test_arcos_standard_sip_golden() -> None:
    m = model("p3dx")
    body = m.sip_body()
    tail = (
        struct.pack("<H", 125)  # BATTERYX10
        + b"\x00"  # CHARGESTATE: not charging
        + struct.pack("<h", 0)  # ROTVEL 0.1 deg/s
        + struct.pack("<H", 0)  # FAULTFLAGS
        + struct.pack("<h", 0)  # LATVEL
        + struct.pack("<b", -128)  # TEMPERATURE: no sensor
        + b"\x00"  # STATEOFCHARGE
    )
    head = p2os_sip_head() + IO_BLOCK + tail
    assert body[: len(head)] == head
    assert len(body) == len(head) + 4 + 4  # microcontroller time U4, FLAGS3 U4
    assert body[-4:] == b"\x00\x00\x00\x00"


def test_arcos_sip_turning_reports_rotvel_and_wheels() -> None:
    m = model("p3dx")
    m.measured = (0.0, math.radians(10.0))  # what the body did: 10 deg/s CCW
    body = m.sip_body()
    half = round(math.radians(10.0) / 0.0056)  # (right - left) / 2, mm/s, p3dx DiffConv
    assert struct.unpack_from("<hh", body, 7) == (-half, half)
    assert struct.unpack_from("<h", body, 25 + 3) == (100,)  # ROTVEL, 0.1 deg/s
    sip = parse_standard_sip(body, P2OSLink("socket://x:1").params)
    assert sip.firmware == "arcos"
    assert sip.rot_vel == pytest.approx(math.radians(10.0))


def p2os_config_fields(subclass: str) -> bytes:
    return (
        b"\x20"
        + b"Pioneer\x00"
        + subclass.encode()
        + b"\x00"
        + b"EMU-0001\x00"
        + b"\x00"  # four motors
        + struct.pack("<HHHHH", 100, 750, 100, 300, 1000)  # ROTVELTOP .. PWMMAX
        + b"facl-nav-emulator\x00"
        + bytes([100, 0, 0])  # SIPCYCLE ms, HOSTBAUD, AUX1BAUD
        + struct.pack("<H", 0)  # GRIPPER
        + struct.pack("<H", 1)  # FRONTSONAR
        + b"\x00"  # REARSONAR
        + struct.pack("<HHH", 110, 16570, 2000)  # LOWBATTERY, REVCOUNT, WATCHDOG
    )


def test_p2os_config_golden() -> None:
    m = model("p2dx")
    m.receive(frame(b"\x00") + frame(b"\x01") + frame(b"\x02") + frame(b"\x01"))
    m.take_outbox()
    m.receive(frame(b"\x12\x3b\x01\x00"))  # CONFIG 1
    assert m.take_outbox() == [frame(p2os_config_fields("p2dx"))]


#: The ARCOS fields after WATCHDOG through DRIFTFACTOR, for the emulated P3-DX.
ARCOS_THROUGH_DRIFT = (
    b"\x00"  # NORMALMPACS
    + struct.pack("<HHHHHH", 255, 0, 300, 50, 100, 750)  # STALLVAL .. TRANSVELMAX
    + struct.pack("<HHHHH", 100, 100, 40, 20, 0)  # ROTACCEL, ROTDECEL, ROTKP/KV/KI
    + struct.pack("<HHHHH", 300, 300, 40, 20, 0)  # TRANSACCEL .. TRANSKI
    + bytes([5, 5, 0, 40, 0, 0])  # FRONTBUMPS .. GYROTYPE
    + struct.pack("<h", 0)  # DRIFTFACTOR
)
#: The fields after DRIFTFACTOR through the PowerBot charge threshold (where MobileSim's
#: CONFIG ends), in the order and types of ARIA's ArRobotConfigPacketReader.
ARCOS_THROUGH_CHARGE = (
    bytes([0, 0])  # AUX2BAUD, AUX3BAUD: 9600 baud
    + struct.pack("<H", 2)  # TICKSMM: ENCODER ticks of 0.485 mm (p3dx DistConv), 2.06 a mm
    + struct.pack("<H", 0)  # SHUTDOWNVOLTS: none
    + b"facl-nav-emu 1.0\x00"  # firmware version string
    + struct.pack("<HH", 0, 0)  # GYROCW, GYROCCW: no gyro
    + b"\x00"  # KINEMATICSDELAY (ms)
    + struct.pack("<HHHHH", 0, 0, 0, 0, 0)  # LATVELTOP, LATACCELTOP, LATVELMAX, LATACCEL,
    # LATDECEL: a differential drive has no lateral motion
    + struct.pack("<H", 0)  # POWERBOTCHARGETHRESHOLD
)
#: The fields ARIA reads after that, to the end of the packet.
ARCOS_REST = (
    b"\x00"  # PDBPORT
    + struct.pack("<H", 0)  # GYRORATELIMIT
    + struct.pack("<b", -128)  # HIGHTEMPSHUTDOWN: no temperature sensor
    + struct.pack("<H", 0)  # POWERBITS
    + b"\x00"  # BATTERYTYPE
    + struct.pack("<HH", 0, 0)  # STATEOFCHARGELOW, STATEOFCHARGESHUTDOWN
    + b"\x00"  # bootloader version: the empty string
    + struct.pack("<I", 0)  # CONFIGFLAGS
    + struct.pack("<h", 0)  # GYROFWVERSION
)


def test_arcos_config_golden_every_field() -> None:
    m = model("p3dx")
    m.receive(frame(b"\x00") + frame(b"\x01") + frame(b"\x02") + frame(b"\x01"))
    m.take_outbox()
    m.receive(frame(b"\x12\x3b\x01\x00"))
    body = p2os_config_fields("p3dx") + ARCOS_THROUGH_DRIFT + ARCOS_THROUGH_CHARGE + ARCOS_REST
    expected = frame(body)
    assert m.take_outbox() == [expected]
    assert len(body) <= 198  # fits one packet
    config = parse_config(body)
    assert config.firmware == "arcos"
    assert config.get("drift_factor") == 0
    assert config.get("trans_vel_max") == pioneer.MAX_TRANS_VEL_MM_S
    assert config.get("ticks_mm") == 2
    assert config.get("firmware_version") == "facl-nav-emu 1.0"
    assert config.get("high_temperature_shutdown") == -128
    assert config.get("bootloader_version") == ""
    assert config.get("gyro_fw_version") == 0
    assert list(config.fields)[-1] == "gyro_fw_version"  # read to the last field


def test_arcos_config_ticks_mm_follows_the_subclass() -> None:
    # One ENCODER tick is DistConv mm: p2dx 0.84 mm (1.19 a mm), p3at 0.465 mm (2.15 a mm).
    for subclass, ticks in (("p2dx", 1), ("p3at", 2), ("p3dx-sh", 1)):
        m = model(subclass, "arcos")
        assert parse_config(m._config_body()).get("ticks_mm") == ticks


@pytest.mark.parametrize(
    ("cut", "last"),
    [
        (len(ARCOS_THROUGH_DRIFT), "drift_factor"),  # an ARCOS that stops at DRIFTFACTOR
        (len(ARCOS_THROUGH_DRIFT) + len(ARCOS_THROUGH_CHARGE), "powerbot_charge_threshold"),
        (len(ARCOS_THROUGH_DRIFT) + 3, "aux3_baud"),  # half of TICKSMM: not read
        (len(ARCOS_THROUGH_DRIFT) + 10, "shutdown_decivolts"),  # version string without NUL
    ],
    ids=["drift-factor", "mobilesim", "half-field", "open-string"],
)
def test_shorter_arcos_config_read_as_far_as_it_goes(cut: int, last: str) -> None:
    whole = ARCOS_THROUGH_DRIFT + ARCOS_THROUGH_CHARGE + ARCOS_REST
    config = parse_config(p2os_config_fields("p3dx") + whole[:cut])
    assert config.firmware == "arcos"
    assert list(config.fields)[-1] == last
    assert config.get("watchdog_ms") == 2000 and config.get("drift_factor") == 0


@pytest.mark.parametrize("firmware", ["p2os", "arcos"])
def test_encoder_packet_golden_single_and_stream(firmware: str) -> None:
    m = model("p2dx", firmware)
    m.receive(frame(b"\x00") + frame(b"\x01") + frame(b"\x02") + frame(b"\x01"))
    m.take_outbox()
    m.wheel_mm = [840.0, -420.0]  # p2dx DistConv 0.84 mm per tick
    expected = frame(b"\x90" + struct.pack("<ii", 1000, -500))
    m.receive(frame(b"\x13\x3b\x01\x00"))  # ENCODER 1: one packet
    assert m.take_outbox() == [expected]
    m.tick()
    assert all(p[3] != 0x90 for p in m.take_outbox())  # not a stream
    m.receive(frame(b"\x13\x3b\x02\x00"))  # ENCODER 2: a stream, one each cycle
    m.take_outbox()
    for _ in range(3):
        m.tick()
        assert [p[3] for p in m.take_outbox()].count(0x90) == 1
    m.receive(frame(b"\x13\x3b\x00\x00"))  # ENCODER 0: stop
    m.tick()
    assert all(p[3] != 0x90 for p in m.take_outbox())


@pytest.mark.parametrize("firmware", ["p2os", "arcos"])
def test_io_packet_golden(firmware: str) -> None:
    m = model("p3dx", firmware)
    m.receive(frame(b"\x00") + frame(b"\x01") + frame(b"\x02") + frame(b"\x01"))
    m.take_outbox()
    m.receive(frame(b"\x28\x3b\x01\x00"))  # IOREQUEST 1
    expected = frame(b"\xf0" + b"\x01\x00" + b"\x01\x00" + b"\x08" + b"\x00\x00" * 8)
    assert m.take_outbox() == [expected]


def test_vel2_drives_each_wheel() -> None:
    m = model("p3dx")
    m.receive(frame(b"\x00") + frame(b"\x01") + frame(b"\x02") + frame(b"\x01"))
    m.receive(frame(b"\x04\x3b\x01\x00"))  # ENABLE 1
    # VEL2: high byte left, low byte right, each a signed byte of 20 mm/s.
    m.receive(frame(b"\x20\x3b" + bytes([10, 10])))
    assert m.setpoint == pytest.approx((0.2, 0.0))
    # Little-endian argument: the low byte (right) first. Right -5, left +5: clockwise.
    m.receive(frame(b"\x20\x3b" + bytes([0xFB, 5])))
    v, w = m.setpoint
    assert v == pytest.approx(0.0)
    assert w == pytest.approx(-100 * 0.0056)


@pytest.mark.parametrize(
    "arg",
    [b"\x2b\x03abc", b"\x2b\x03abc\x00", b"\x2babc\x00"],
    ids=["length", "length+NUL", "NUL-terminated"],
)
def test_string_argument_forms_are_accepted(arg: bytes) -> None:
    m = model("p3dx")
    m.receive(frame(b"\x00") + frame(b"\x01") + frame(b"\x02") + frame(b"\x01"))
    m.receive(frame(b"\x3f" + arg))  # a command the emulator does not run, string arg
    assert m.bad_packets == 0
    assert m.commands()[-1][1] == b"abc"


def test_a_refused_packet_still_feeds_the_watchdog() -> None:
    m = model("p2dx")
    m.receive(frame(b"\x00") + frame(b"\x01") + frame(b"\x02") + frame(b"\x01"), now=0.0)
    m.receive(frame(b"\x0b\x99\x00"), now=5.0)  # unknown argument type: refused
    assert m.bad_packets == 1
    assert m.last_packet == 5.0


@pytest.mark.parametrize("firmware", ["p2os", "arcos"])
def test_stalled_wheels_report_the_speed_they_have(firmware: str) -> None:
    # The robot at 0.4 m from the east wall of the open field (10 m), facing it.
    m = RobotModel("open_field", start=(9.6, 5.0, 0.0), firmware=firmware, sonars_per_sip=0)
    m.receive(frame(b"\x00") + frame(b"\x01") + frame(b"\x02") + frame(b"\x01"))
    m.receive(frame(b"\x04\x3b\x01\x00") + frame(b"\x0b\x3b\xc8\x00"))  # ENABLE 1, VEL 200
    t = 0.0
    for _ in range(60):
        m.receive(frame(b"\x00"), now=t)
        m.tick(now=t)
        t += 0.1
    m.take_outbox()
    m.tick(now=t)
    body = m.take_outbox()[-1][3:-2]
    assert body[13] & 0x01 and body[12] & 0x01  # both wheels stalled (bits 8 and 0)
    lvel, rvel = struct.unpack_from("<hh", body, 7)
    assert abs(lvel) <= 5 and abs(rvel) <= 5  # the wheels do not turn against the wall


@pytest.mark.parametrize(
    ("tail", "firmware", "battery", "rot_deg"),
    [
        (None, "p2os", 12.5, 0.0),  # no IO block at all
        (b"", "p2os", 12.5, 0.0),  # IO block, nothing after DIGOUT: P2OS
        (struct.pack("<H", 123), "arcos", 12.3, 0.0),  # BATTERYX10 only
        (struct.pack("<HBh", 123, 3, -150), "arcos", 12.3, -15.0),  # through ROTVEL
        (struct.pack("<HBhHhbbII", 131, 1, 300, 4, 0, 25, 80, 7, 9), "arcos", 13.1, 30.0),
    ],
)
def test_sip_tail_read_as_far_as_it_goes(
    tail: bytes | None, firmware: str, battery: float, rot_deg: float
) -> None:
    body = p2os_sip_head() + (b"" if tail is None else IO_BLOCK + tail)
    sip = parse_standard_sip(body, P2OSLink("socket://x:1").params)
    assert sip.firmware == firmware
    assert sip.battery_v == pytest.approx(battery)
    assert sip.rot_vel == pytest.approx(math.radians(rot_deg))
    assert (sip.io is None) == (tail is None)
    if tail is not None and len(tail) == 19:
        a = sip.arcos
        assert a is not None
        assert (a.charge_state, a.fault_flags, a.temperature, a.state_of_charge) == (1, 4, 25, 80)
        assert (a.uc_time_us, a.flags3) == (7, 9)


def test_an_unknown_firmware_is_refused() -> None:
    from facl_nav.p2os.emulator import EmulatorArgumentError

    with pytest.raises(EmulatorArgumentError) as info:
        model("p2dx", "arcos2")
    assert info.value.parameter == "firmware"
    assert "p2os, arcos" in str(info.value)


def test_p2os_sim_firmware_option_is_checked(capsys: pytest.CaptureFixture[str]) -> None:
    from facl_nav.cli import main

    with pytest.raises(SystemExit) as info:
        main(["p2os-sim", "--firmware", "arcos2"])
    assert info.value.code == 2
    assert "--firmware" in capsys.readouterr().err
