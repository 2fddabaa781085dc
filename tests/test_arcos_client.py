"""A small client written from the manuals, independent of facl_nav's codec (its own framing,
checksum and field offsets), that handshakes, drives and reads the emulator in both firmware
modes; and the project's link, env and ``facl-nav run`` path taking either without being told.
"""

from __future__ import annotations

import json
import math
import signal
import socket
import struct
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from helpers import kill_if_running

from facl_nav.p2os.emulator import P2OSEmulator, RobotModel
from facl_nav.p2os.link import P2OSLink


class TinyClient:
    """Frames, checksums and reads packets by itself (docs/design.md section 5)."""

    def __init__(self, url: str) -> None:
        host, port = url.removeprefix("socket://").rsplit(":", 1)
        self.sock = socket.create_connection((host, int(port)), timeout=2.0)
        self.buf = b""

    @staticmethod
    def checksum(body: bytes) -> int:
        c = 0
        for i in range(0, len(body) - 1, 2):
            c = (c + (body[i] << 8 | body[i + 1])) & 0xFFFF
        if len(body) % 2:
            c ^= body[-1]
        return c

    def send(self, cmd: int, arg: int | bytes | None = None) -> None:
        body = bytes([cmd])
        if isinstance(arg, int):
            body += bytes([0x3B if arg >= 0 else 0x1B]) + struct.pack("<H", abs(arg))
        elif isinstance(arg, bytes):
            body += b"\x2b" + bytes([len(arg)]) + arg + b"\x00"  # as ARIA sends a string
        c = self.checksum(body)
        self.sock.sendall(b"\xfa\xfb" + bytes([len(body) + 2]) + body + bytes([c >> 8, c & 255]))

    def packet(self, timeout: float = 2.0) -> bytes:
        deadline = time.monotonic() + timeout
        while True:
            i = self.buf.find(b"\xfa\xfb")
            if i >= 0 and len(self.buf) >= i + 3 and len(self.buf) >= i + 3 + self.buf[i + 2]:
                n = self.buf[i + 2]
                body = self.buf[i + 3 : i + 1 + n]
                c = self.buf[i + 1 + n] << 8 | self.buf[i + 2 + n]
                self.buf = self.buf[i + 3 + n :]
                assert c == self.checksum(body), "bad checksum from the robot"
                return body
            if time.monotonic() > deadline:
                raise TimeoutError("no packet")
            self.buf += self.sock.recv(4096)

    def wait_type(self, kinds: set[int], timeout: float = 2.0) -> bytes:
        deadline = time.monotonic() + timeout
        while True:
            body = self.packet(max(0.01, deadline - time.monotonic()))
            if body[0] in kinds:
                return body

    def connect(self) -> list[bytes]:
        for n in (0, 1, 2):
            self.send(n)
            echo = self.wait_type({n})
        self.send(1)  # OPEN
        self.send(4, 1)  # ENABLE
        return echo[1:].split(b"\x00")[:3]

    def close(self) -> None:
        self.send(2)
        self.sock.close()


#: CONFIG layouts, one character a field (``s`` NUL-terminated string, struct codes else),
#: from the P2OS manual (through WATCHDOG) and ARIA's ArRobotConfigPacketReader (ARCOS).
P2OS_CONFIG = "sssBHHHHHsBBBHHBHHH"
ARCOS_CONFIG = P2OS_CONFIG + "BHHHHHHHHHHHHHHHHBBBBBBh" + "BBHHsHHBHHHHHH" + "BHbHBHHsIh"
#: Where TICKSMM and the firmware version string are in the ARCOS layout.
TICKSMM_FIELD = len(P2OS_CONFIG) + 26
FIRMWARE_VERSION_FIELD = TICKSMM_FIELD + 2


def read_config(body: bytes, layout: str) -> tuple[list[int | bytes], int]:
    """Walk a CONFIG body (type byte first) field by field; the values and bytes read."""
    i = 1
    values: list[int | bytes] = []
    for kind in layout:
        if kind == "s":
            end = body.index(b"\x00", i)
            values.append(body[i:end])
            i = end + 1
        else:
            values.append(struct.unpack_from("<" + kind, body, i)[0])
            i += struct.calcsize(kind)
    return values, i


def read_sip(body: bytes, arcos: bool) -> dict[str, float]:
    """Fields of a standard SIP at the manuals' offsets; ARCOS clients need the tail."""
    n = body[19]
    end = 20 + 3 * n + 5
    out = {
        "x": struct.unpack_from("<H", body, 1)[0] & 0x7FFF,
        "lvel": struct.unpack_from("<h", body, 7)[0],
        "rvel": struct.unpack_from("<h", body, 9)[0],
        "battery": body[11] / 10,
        "len_after_io": len(body) - end,
    }
    if arcos:
        assert len(body) >= end + 7, "an ARCOS client rejects a SIP without the tail"
        out["battery"] = struct.unpack_from("<H", body, end)[0] / 10
        out["rotvel"] = struct.unpack_from("<h", body, end + 3)[0] / 10
    return out


@pytest.fixture(params=["p2os", "arcos"])
def emu(request: pytest.FixtureRequest) -> Iterator[P2OSEmulator]:
    subclass = "p3dx" if request.param == "arcos" else "p2dx"
    e = P2OSEmulator(RobotModel("open_field", start=(5.0, 5.0, 0.0), subclass=subclass))
    e.listen("127.0.0.1", 0)
    with e:
        yield e


def test_tiny_client_handshakes_drives_and_reads(emu: P2OSEmulator) -> None:
    arcos = emu.model.firmware == "arcos"
    c = TinyClient(emu.url or "")
    try:
        name, klass, subclass = c.connect()
        assert klass == b"Pioneer"
        assert subclass == (b"p3dx" if arcos else b"p2dx")
        c.send(18, 1)  # CONFIG
        config = c.wait_type({0x20})
        values, used = read_config(config, ARCOS_CONFIG if arcos else P2OS_CONFIG)
        assert used == len(config)  # every byte is a field of the firmware's layout
        assert values[1] == subclass and values[len(P2OS_CONFIG) - 1] == 2000  # WATCHDOG ms
        if arcos:
            assert values[TICKSMM_FIELD] == 2  # p3dx: a tick is 0.485 mm
            assert values[FIRMWARE_VERSION_FIELD] != b""
        first = read_sip(c.wait_type({0x32, 0x33}), arcos)
        assert first["battery"] == pytest.approx(12.5)
        assert first["len_after_io"] == (19 if arcos else 0)
        c.send(11, 200)  # VEL 200 mm/s
        c.send(21, 20)  # RVEL 20 deg/s
        deadline = time.monotonic() + 1.5
        while time.monotonic() < deadline:
            sip = read_sip(c.wait_type({0x32, 0x33}), arcos)
            c.send(0)  # PULSE
        assert sip["x"] != first["x"]
        assert sip["lvel"] + sip["rvel"] == pytest.approx(400, abs=30)
        if arcos:
            assert sip["rotvel"] == pytest.approx(20, abs=2)
        c.send(19, 1)  # ENCODER 1
        enc = c.wait_type({0x90})
        left, right = struct.unpack_from("<ii", enc, 1)
        assert left > 0 and right > left  # forward while turning left
        c.send(40, 1)  # IOREQUEST 1
        io = c.wait_type({0xF0})
        assert io[1] == 1 and io[3] == 1 and io[5] == 8
        c.send(29)  # STOP
    finally:
        c.close()
    assert emu.model.bad_packets == 0


def test_tiny_client_moves_and_turns_by_position_commands(emu: P2OSEmulator) -> None:
    arcos = emu.model.firmware == "arcos"
    dist_conv = 0.485 if arcos else 0.84  # mm per XPOS unit: p3dx, p2dx
    c = TinyClient(emu.url or "")
    try:
        c.connect()
        c.send(7)  # SETO: the odometry origin here
        c.send(8, 300)  # MOVE 300 mm
        c.send(12, 90)  # HEAD 90 deg
        moved = False
        deadline = time.monotonic() + 10.0  # about 2.5 s of robot time; slack for a busy CPU
        while time.monotonic() < deadline:
            body = c.wait_type({0x32, 0x33})
            c.send(0)  # PULSE
            moved = moved or body[0] == 0x33
            if moved and body[0] == 0x32:
                break
        th_deg = struct.unpack_from("<h", body, 5)[0] * 360 / 4096
        control_deg = struct.unpack_from("<h", body, 14)[0] * 360 / 4096
        assert body[0] == 0x32  # stopped
        assert th_deg == pytest.approx(90, abs=0.5) and control_deg == pytest.approx(90, abs=0.1)
        assert emu.model.travel_mm() == pytest.approx(300, abs=1)
        x_mm = (struct.unpack_from("<H", body, 1)[0] & 0x7FFF) * dist_conv
        y_mm = (struct.unpack_from("<H", body, 3)[0] & 0x7FFF) * dist_conv
        assert 50 < x_mm < 300 and 50 < y_mm < 300  # an arc to the left
    finally:
        c.close()


def test_link_detects_the_firmware(emu: P2OSEmulator) -> None:
    arcos = emu.model.firmware == "arcos"
    with P2OSLink(emu.url or "", config_timeout=1.0) as link:
        deadline = time.monotonic() + 1.5
        while time.monotonic() < deadline:
            link.set_velocity(200, 15)
            state = link.wait_sip()
        assert link.firmware == emu.model.firmware
        assert link.params.subclass == ("p3dx" if arcos else "p2dx")
        assert link.config is not None and link.config.firmware == link.firmware
        assert state.sip.battery_v == pytest.approx(12.5)
        assert state.sip.trans_vel == pytest.approx(0.2, abs=0.02)
        assert state.sip.rot_vel == pytest.approx(math.radians(15), abs=0.03)
        assert (state.sip.arcos is not None) == arcos
        x, y, _ = state.pose
        assert x > 0.1  # the odometry follows, in the subclass's units
        true_x = emu.model.odometry_pose()[0]
        assert x == pytest.approx(true_x, abs=0.05)


def test_p2os_env_takes_either(emu: P2OSEmulator) -> None:
    import gymnasium as gym

    import facl_nav  # noqa: F401 - registers the envs

    env = gym.make("facl_nav/P2OS-v0", port=emu.url, goal=(2.0, 0.0))
    try:
        obs, info = env.reset()
        for _ in range(5):
            obs, *_ = env.step(env.action_space.sample() * 0)
        assert env.unwrapped.link.firmware == emu.model.firmware
    finally:
        env.close()


@pytest.mark.timeout(120)
@pytest.mark.parametrize(
    "sim_args", [["--subclass", "p2dx"], ["--subclass", "p3dx"], ["--firmware", "arcos"]]
)
def test_facl_nav_run_takes_either_without_being_told(
    sim_args: list[str], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    import gymnasium as gym

    import facl_nav  # noqa: F401 - registers the envs
    from facl_nav.agents.facl import FACL
    from facl_nav.cli import main

    proc = subprocess.Popen(
        [sys.executable, "-m", "facl_nav.cli", "p2os-sim", "--duration", "60"]
        + ["--listen", "127.0.0.1:0", "--start", "2", "2", "0", *sim_args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        line = proc.stdout.readline().strip() if proc.stdout else ""
        assert line.startswith("P2OS emulator listening on"), line
        url = line.split()[-1]
        model = FACL(gym.make("facl_nav/GoalSeeking-v0"), seed=1).learn(500)
        path = model.save(tmp_path / "m.npz")
        code = main(
            ["run", "--model", str(path), "--port", url, "--goal", "1", "0", "--steps", "5"]
        )
        summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])["summary"]
        assert code in (0, 3) and summary[0]["steps"] <= 5
    finally:
        proc.send_signal(signal.SIGTERM)
        try:
            _, err = proc.communicate(timeout=10)
        finally:
            kill_if_running(proc)
    firmware = "ARCOS" if sim_args[-1] in ("p3dx", "arcos") else "P2OS"
    assert f"with {firmware} firmware" in err
