"""MOVE, ROTATE, HEAD, DHEAD, DCHEAD, SETA and SETRA in the emulator, driven through its
packets with explicit times (no sockets), in both firmware modes.

What the manuals say, and what is checked here (docs/p2os.md, "Commands, per firmware"):
MOVE translates a signed distance (mm) at the SETV speed and holds; HEAD turns to a heading
(deg, odometry frame) and DHEAD by a signed change, the shorter way at the SETRV speed;
ROTATE is RVEL under its old number in ARCOS, absent from P2OS's table (ignored). A velocity
command cancels the position command of its axis and the other way round; STOP, E_STOP,
VEL2 and ENABLE 0 cancel both; the watchdog pauses them; a MOVE into a wall stops at the wall.
DCHEAD turns by a signed change from the heading setpoint (CONTROL). SETA / SETRA set the
acceleration (positive argument) or deceleration (negative), mm/s^2 and deg/s^2, capped at
CONFIG's TRANSACCTOP / ROTACCTOP; a speed growing in magnitude changes at the acceleration,
one shrinking at the deceleration, for velocity and position commands alike; ARCOS's CONFIG
reports the values in force.
"""

from __future__ import annotations

import math

import pytest

from facl_nav.envs import pioneer
from facl_nav.p2os.codec import Decoder, encode_command
from facl_nav.p2os.emulator import ROT_ACCEL_TOP_DEG_S2, TRANS_ACCEL_TOP_MM_S2, RobotModel
from facl_nav.p2os.params import ROBOT_PARAMS
from facl_nav.p2os.protocol import CONFIG_PACKET, SIP_MOVING, SIP_STOPPED, Command
from facl_nav.p2os.sip import (
    HEADING_UNITS,
    ConfigPacket,
    Odometry,
    StandardSIP,
    parse_config,
    parse_standard_sip,
)

FIRMWARES = ["p2os", "arcos"]
#: Odometry tolerance: a few position units of either subclass (m).
POS_TOL = 0.005
#: Heading tolerance (deg): a few THPOS units.
HEAD_TOL = 0.5
#: The turn rate of the last cycle's correction when a turn ends a hair past its heading
#: (rad/s, about 2 deg/s).
BACK_TOL = 0.035
#: One SIP cycle (s): the resolution of every "when" below.
CYCLE = 0.1
#: A SIP's speed is whole mm/s per wheel: a speed "reached" is within this (m/s).
SPEED_TOL = 0.003


class Drive:
    """An opened, enabled robot at a known time, fed a PULSE every cycle (no watchdog)."""

    def __init__(
        self,
        firmware: str,
        start: tuple[float, float, float] = (3.0, 5.0, 0.0),
        enable: bool = True,
    ) -> None:
        subclass = "p3dx" if firmware == "arcos" else "p2dx"
        self.model = RobotModel(
            "open_field", start=start, subclass=subclass, firmware=firmware, sonars_per_sip=0
        )
        self.params = ROBOT_PARAMS[subclass]
        self.t = 0.0
        self.decoder = Decoder()
        self.odometry = Odometry(self.params)
        for cmd in (Command.SYNC0, Command.SYNC1, Command.SYNC2, Command.OPEN, Command.SETO):
            self.send(cmd)
        if enable:
            self.send(Command.ENABLE, 1)
        self.model.take_outbox()
        self.last: StandardSIP | None = None
        self.run(0.1)  # the first SIP: the odometry origin, at rest

    def send(self, cmd: int, arg: int | None = None) -> None:
        self.model.receive(encode_command(cmd, arg), now=self.t)

    def config(self) -> ConfigPacket:
        """Send CONFIG and decode the answer."""
        self.send(Command.CONFIG, 1)
        bodies = [b for p in self.model.take_outbox() for b in self.decoder.feed(p)]
        (body,) = [b for b in bodies if b[0] == CONFIG_PACKET]
        return parse_config(body)

    def run(self, seconds: float, pulse: bool = True) -> list[StandardSIP]:
        """Run whole cycles for ``seconds``; returns the SIPs sent meanwhile."""
        out = []
        for _ in range(int(round(seconds / 0.1))):
            self.t += 0.1
            if pulse:
                self.send(Command.PULSE)
            self.model.tick(now=self.t)
            for packet in self.model.take_outbox():
                for body in self.decoder.feed(packet):
                    if body[0] in (SIP_STOPPED, SIP_MOVING):
                        sip = parse_standard_sip(body, self.params)
                        self.odometry.update(sip)
                        out.append(sip)
        if out:
            self.last = out[-1]
        return out

    @property
    def pose(self) -> tuple[float, float, float]:
        """The pose read from the SIPs (x m, y m, theta deg), odometry frame."""
        x, y, th = self.odometry.pose
        return x, y, math.degrees(th)

    @property
    def world_theta_deg(self) -> float:
        return math.degrees(self.model.world.pose[2])


@pytest.mark.parametrize("firmware", FIRMWARES)
def test_move_500_ends_500_mm_further_and_stops(firmware: str) -> None:
    d = Drive(firmware)
    x0 = d.model.world.pose[0]
    d.send(Command.MOVE, 500)
    sips = d.run(6.0)
    x, y, th = d.pose
    assert x == pytest.approx(0.5, abs=POS_TOL) and y == pytest.approx(0.0, abs=POS_TOL)
    assert d.model.world.pose[0] - x0 == pytest.approx(0.5, abs=0.002)
    assert d.model.velocity == (0.0, 0.0)
    assert d.last is not None and not d.last.moving  # type 0x32 once arrived
    assert max(s.trans_vel for s in sips) <= math.sqrt(2 * pioneer.TRANS_ACCEL * 0.25) + 0.01
    assert min(s.trans_vel for s in sips) >= -0.01  # no overshoot and back
    d.run(2.0)
    assert d.pose[0] == pytest.approx(x, abs=1e-9)  # it holds


@pytest.mark.parametrize("firmware", FIRMWARES)
def test_move_minus_300_backs(firmware: str) -> None:
    d = Drive(firmware)
    d.send(Command.MOVE, -300)
    sips = d.run(5.0)
    assert d.pose[0] == pytest.approx(-0.3, abs=POS_TOL)
    assert d.model.world.pose[0] == pytest.approx(3.0 - 0.3, abs=0.002)
    assert max(s.trans_vel for s in sips) <= 0.01 and d.model.velocity == (0.0, 0.0)


@pytest.mark.parametrize("firmware", FIRMWARES)
def test_move_runs_at_the_setv_speed_of_when_it_came(firmware: str) -> None:
    d = Drive(firmware)
    d.send(Command.SETV, 200)  # mm/s
    d.send(Command.MOVE, 1000)
    d.send(Command.SETV, 700)  # applies to the next command, not this MOVE
    sips = d.run(8.0)
    speeds = [s.trans_vel for s in sips]
    assert max(speeds) == pytest.approx(0.2, abs=0.005)
    assert sum(1 for v in speeds if v > 0.195) >= 30  # cruising at 0.2 m/s for 3 s and more
    assert d.pose[0] == pytest.approx(1.0, abs=POS_TOL)


@pytest.mark.parametrize("firmware", FIRMWARES)
def test_head_90_ends_at_90_deg_in_the_odometry_frame(firmware: str) -> None:
    d = Drive(firmware, start=(5.0, 5.0, 0.5))  # SETO: 0.5 rad in the world is 0 deg here
    d.send(Command.HEAD, 90)
    sips = d.run(4.0)
    assert d.pose[2] == pytest.approx(90.0, abs=HEAD_TOL)
    assert d.world_theta_deg == pytest.approx(math.degrees(0.5) + 90.0, abs=HEAD_TOL)
    assert all(s.rot_vel >= -BACK_TOL for s in sips)  # counter-clockwise, no overshoot
    assert max(s.rot_vel for s in sips) <= math.radians(pioneer.MAX_ROT_VEL_DEG_S) + 0.01
    assert d.model.velocity == (0.0, 0.0) and d.pose[:2] == pytest.approx((0, 0), abs=1e-3)
    assert d.last is not None and d.last.control_raw == HEADING_UNITS // 4  # CONTROL: 90 deg


@pytest.mark.parametrize("firmware", FIRMWARES)
def test_head_turns_the_shorter_way(firmware: str) -> None:
    d = Drive(firmware)
    d.send(Command.HEAD, 270)  # 0-359 as the manual writes it: -90, clockwise
    sips = d.run(4.0)
    assert d.pose[2] == pytest.approx(-90.0, abs=HEAD_TOL)
    assert all(s.rot_vel <= BACK_TOL for s in sips)


@pytest.mark.parametrize("firmware", FIRMWARES)
def test_dhead_minus_45_turns_by_minus_45(firmware: str) -> None:
    d = Drive(firmware, start=(5.0, 5.0, 0.3))
    d.send(Command.DHEAD, -45)
    sips = d.run(3.0)
    assert d.world_theta_deg == pytest.approx(math.degrees(0.3) - 45.0, abs=HEAD_TOL)
    assert d.pose[2] == pytest.approx(-45.0, abs=HEAD_TOL)
    assert all(s.rot_vel <= BACK_TOL for s in sips) and d.model.velocity == (0.0, 0.0)


@pytest.mark.parametrize(("firmware", "end_deg"), [("p2os", None), ("arcos", 135.0)])
def test_dhead_during_a_turn_counts_from_the_firmwares_reference(
    firmware: str, end_deg: float | None
) -> None:
    # P2OS: relative to the present heading; ARCOS: relative to the heading setpoint.
    d = Drive(firmware)
    d.send(Command.HEAD, 90)
    d.run(0.5)
    now = d.world_theta_deg
    assert 1.0 < now < 45.0  # mid-turn
    d.send(Command.DHEAD, 45)
    d.run(5.0)
    expected = now + 45.0 if end_deg is None else end_deg
    assert d.pose[2] == pytest.approx(expected, abs=HEAD_TOL)


def test_arcos_rotate_turns_at_the_commanded_rate() -> None:
    d = Drive("arcos")
    d.send(Command.ROTATE, -30)  # deg/s, clockwise
    d.run(1.0)  # 0.3 s to reach 30 deg/s at 100 deg/s^2
    before = d.world_theta_deg
    sips = d.run(1.0)
    assert d.world_theta_deg - before == pytest.approx(-30.0, abs=0.5)
    assert sips[-1].rot_vel == pytest.approx(math.radians(-30.0), abs=math.radians(0.2))
    assert d.model.heading_goal is None
    d.send(Command.ROTATE, 500)  # capped by SETRV (100 deg/s by default), as RVEL
    d.run(2.0)
    assert math.degrees(d.model.velocity[1]) == pytest.approx(pioneer.MAX_ROT_VEL_DEG_S)


def test_p2os_refuses_rotate_as_an_unknown_command() -> None:
    d = Drive("p2os")
    d.send(Command.ROTATE, 30)
    sips = d.run(1.0)
    assert ("ROTATE", 30) in d.model.commands()  # received, then ignored
    assert d.model.take_outbox() == [] and len(sips) == 10  # no answer, only SIPs
    assert d.model.velocity == (0.0, 0.0) and d.pose[2] == pytest.approx(0.0)


@pytest.mark.parametrize("firmware", FIRMWARES)
def test_vel_after_move_cancels_it(firmware: str) -> None:
    d = Drive(firmware)
    d.send(Command.MOVE, 2000)
    d.run(1.0)
    d.send(Command.VEL, 0)
    d.run(3.0)
    assert d.model.move_goal is None and d.model.velocity == (0.0, 0.0)
    assert 0.1 < d.pose[0] < 0.35  # 0.15 m in 1 s, then a 0.3 m/s^2 stop
    d.send(Command.VEL, 100)  # velocity control again
    d.run(2.0)
    assert d.model.velocity[0] == pytest.approx(0.1)


@pytest.mark.parametrize("firmware", FIRMWARES)
def test_move_replaces_vel_and_rotation_is_a_separate_axis(firmware: str) -> None:
    d = Drive(firmware)
    d.send(Command.VEL, 300)
    d.run(1.0)
    x0 = d.pose[0]
    d.send(Command.MOVE, 400)  # from here
    d.send(Command.RVEL, 0)  # the rotation axis: does not cancel the MOVE
    d.run(5.0)
    assert d.pose[0] - x0 == pytest.approx(0.4, abs=POS_TOL)
    assert d.model.velocity == (0.0, 0.0)


@pytest.mark.parametrize("firmware", FIRMWARES)
def test_head_replaces_rvel_and_rvel_cancels_head(firmware: str) -> None:
    d = Drive(firmware)
    d.send(Command.RVEL, 40)
    d.run(1.0)
    d.send(Command.HEAD, 0)  # back to the start heading
    d.run(3.0)
    assert d.pose[2] == pytest.approx(0.0, abs=HEAD_TOL)
    d.send(Command.HEAD, 90)
    d.run(0.5)
    d.send(Command.RVEL, 0)
    d.run(2.0)
    assert d.model.heading_goal is None and d.model.velocity == (0.0, 0.0)
    assert 5.0 < d.pose[2] < 60.0  # stopped short of 90


@pytest.mark.parametrize("firmware", FIRMWARES)
def test_move_and_head_together_drive_an_arc(firmware: str) -> None:
    d = Drive(firmware)
    d.send(Command.MOVE, 1000)
    d.send(Command.HEAD, 90)
    d.run(8.0)
    x, y, th = d.pose
    assert th == pytest.approx(90.0, abs=HEAD_TOL)
    assert x > 0.2 and y > 0.2 and math.hypot(x, y) < 1.0
    assert d.model.travel_mm() == pytest.approx(1000.0, abs=1.0)  # the wheels went 1 m


@pytest.mark.parametrize("firmware", FIRMWARES)
@pytest.mark.parametrize("stop", [Command.STOP, Command.E_STOP, Command.VEL2])
def test_stop_e_stop_and_vel2_cancel_both(firmware: str, stop: Command) -> None:
    d = Drive(firmware)
    d.send(Command.MOVE, 2000)
    d.send(Command.DHEAD, 170)
    d.run(1.0)
    d.send(stop, 0 if stop == Command.VEL2 else None)
    if stop == Command.E_STOP:
        assert d.model.velocity == (0.0, 0.0)  # at once
    d.run(3.0)
    assert d.model.move_goal is None and d.model.heading_goal is None
    assert d.model.velocity == (0.0, 0.0)
    assert d.pose[0] < 0.35 and d.pose[2] < 150.0  # 1 s of 2 m and 170 deg, then a stop


@pytest.mark.parametrize("firmware", FIRMWARES)
def test_with_motors_disabled_nothing_moves(firmware: str) -> None:
    d = Drive(firmware, enable=False)
    for cmd, arg in (
        (Command.MOVE, 500),
        (Command.HEAD, 90),
        (Command.DHEAD, -45),
        (Command.DCHEAD, 30),
    ):
        d.send(cmd, arg)
    d.run(2.0)
    assert d.model.velocity == (0.0, 0.0) and d.pose == pytest.approx((0, 0, 0))
    d.send(Command.ENABLE, 1)  # a position command sent to disabled motors is not kept
    d.run(2.0)
    assert d.pose == pytest.approx((0, 0, 0))
    assert d.last is not None and d.last.motors_enabled and not d.last.moving


@pytest.mark.parametrize("firmware", FIRMWARES)
def test_enable_0_abandons_a_move(firmware: str) -> None:
    d = Drive(firmware)
    d.send(Command.MOVE, 2000)
    d.run(1.0)
    d.send(Command.ENABLE, 0)
    d.run(2.0)
    x = d.pose[0]
    assert d.model.velocity == (0.0, 0.0) and d.model.move_goal is None
    d.send(Command.ENABLE, 1)
    d.run(2.0)
    assert d.pose[0] == pytest.approx(x)  # not resumed


@pytest.mark.parametrize("firmware", FIRMWARES)
def test_the_watchdog_pauses_a_move_and_the_next_packet_resumes_it(firmware: str) -> None:
    d = Drive(firmware)
    d.send(Command.SETV, 200)
    d.send(Command.MOVE, 1000)  # 5 s at 0.2 m/s
    d.run(1.0)
    d.run(3.0, pulse=False)  # silence: the watchdog stops the robot after 2 s
    assert d.model.watchdog_tripped and d.model.velocity == (0.0, 0.0)
    paused = d.pose[0]
    assert 0.1 < paused < 0.9
    d.run(8.0)  # packets again: the MOVE goes on to its end
    assert d.pose[0] == pytest.approx(1.0, abs=POS_TOL)


@pytest.mark.parametrize("firmware", FIRMWARES)
def test_move_into_a_wall_stops_at_the_wall(firmware: str) -> None:
    # The east wall of the open field is x = 10 m; the robot starts 1 m from it.
    d = Drive(firmware, start=(9.0, 5.0, 0.0))
    d.send(Command.MOVE, 3000)
    xs = []
    for _ in range(80):
        d.run(0.1)
        xs.append(d.model.world.pose[0])
    assert max(xs) <= 10.0 - pioneer.RADIUS + 0.01  # never through the wall
    assert xs[-1] == pytest.approx(xs[-20], abs=1e-3)  # at the wall, not moving on
    assert d.model.world.in_collision()
    assert d.last is not None and d.last.stalled  # it keeps pushing: stall bits set
    assert d.model.move_goal is not None  # the MOVE is still in force ...
    assert d.model.travel_mm() < 1000.0  # ... as the wheels have not gone 3 m
    d.send(Command.STOP)
    d.run(3.0)  # the motors slow down from the MOVE's speed at 0.3 m/s^2
    assert d.model.velocity == (0.0, 0.0) and not d.last.stalled


# ----------------------------------------------------------------------------- DCHEAD


@pytest.mark.parametrize("firmware", FIRMWARES)
def test_dchead_during_a_head_lands_at_the_setpoint_plus_its_change(firmware: str) -> None:
    # Both firmwares: DCHEAD counts from the heading setpoint, here HEAD's 90 deg, even
    # mid-turn (where P2OS's DHEAD would count from the present heading).
    d = Drive(firmware)
    d.send(Command.HEAD, 90)
    d.run(0.5)
    assert 1.0 < d.world_theta_deg < 45.0  # mid-turn
    d.send(Command.DCHEAD, 30)
    sips = d.run(5.0)
    assert d.pose[2] == pytest.approx(120.0, abs=HEAD_TOL)
    assert all(s.rot_vel >= -BACK_TOL for s in sips)  # on counter-clockwise, no overshoot
    assert d.last is not None
    control_deg = math.degrees(d.last.control_raw * d.params.angle_conv)
    assert control_deg == pytest.approx(120.0, abs=HEAD_TOL)  # CONTROL: the new setpoint


@pytest.mark.parametrize("firmware", FIRMWARES)
def test_dchead_after_a_finished_head_counts_from_its_setpoint(firmware: str) -> None:
    d = Drive(firmware)
    d.send(Command.HEAD, 90)
    d.run(3.0)
    d.send(Command.DCHEAD, -45)  # clockwise, from 90
    sips = d.run(3.0)
    assert d.pose[2] == pytest.approx(45.0, abs=HEAD_TOL)
    assert all(s.rot_vel <= BACK_TOL for s in sips) and d.model.velocity == (0.0, 0.0)


@pytest.mark.parametrize("firmware", FIRMWARES)
def test_dchead_without_a_heading_command_counts_from_the_heading(firmware: str) -> None:
    # No heading command in force: the setpoint CONTROL reports is the heading itself.
    d = Drive(firmware)
    d.send(Command.RVEL, 30)
    d.run(1.0)
    now = d.world_theta_deg
    d.send(Command.DCHEAD, 20)
    d.run(3.0)
    assert d.model.heading_goal is not None
    assert d.world_theta_deg == pytest.approx(now + 20.0, abs=HEAD_TOL)
    assert d.model.velocity == (0.0, 0.0)


# ----------------------------------------------------------------------------- SETA, SETRA


def _first(values: list[float], reached: float) -> float:
    """When (s after the command) a speed first reached ``reached`` (within SPEED_TOL)."""
    for i, v in enumerate(values):
        if abs(v - reached) <= SPEED_TOL:
            return (i + 1) * CYCLE
    raise AssertionError(f"never reached {reached}: {values}")


@pytest.mark.parametrize("firmware", FIRMWARES)
def test_default_accelerations_are_the_config_tops(firmware: str) -> None:
    d = Drive(firmware)
    config = d.config()
    assert config.get("trans_accel_top") == TRANS_ACCEL_TOP_MM_S2 == 300
    assert config.get("rot_accel_top") == ROT_ACCEL_TOP_DEG_S2 == 100
    if firmware == "arcos":
        assert [config.get(f) for f in ("trans_accel", "trans_decel")] == [300, 300]
        assert [config.get(f) for f in ("rot_accel", "rot_decel")] == [100, 100]
    else:  # P2OS's CONFIG ends at WATCHDOG: no current accelerations
        assert config.get("trans_accel") is None
    d.send(Command.VEL, 300)
    sips = d.run(2.0)
    assert _first([s.trans_vel for s in sips], 0.3) == pytest.approx(1.0, abs=CYCLE)


@pytest.mark.parametrize("firmware", FIRMWARES)
def test_seta_lower_than_the_default_reaches_vel_later(firmware: str) -> None:
    d = Drive(firmware)
    d.send(Command.SETA, 100)  # mm/s^2, a third of the default 300
    d.send(Command.VEL, 300)
    sips = d.run(4.0)
    speeds = [s.trans_vel for s in sips]
    # 0.3 m/s at 0.1 m/s^2: 3 s (the default's 1 s, 2 s later); 0.01 m/s more every cycle.
    assert _first(speeds, 0.3) == pytest.approx(3.0, abs=CYCLE)
    assert speeds[4] == pytest.approx(0.05, abs=SPEED_TOL)
    assert all(b - a <= 0.01 + SPEED_TOL for a, b in zip(speeds, speeds[1:]))
    # 0.45 m while speeding up, then 1 s at 0.3 m/s; within one cycle's travel.
    assert d.pose[0] == pytest.approx(0.5 * 0.1 * 3.0**2 + 0.3 * 1.0, abs=0.3 * CYCLE)
    assert d.model.accel.trans_decel == 300  # the deceleration is another parameter
    if firmware == "arcos":
        config = d.config()
        assert (config.get("trans_accel"), config.get("trans_decel")) == (100, 300)


@pytest.mark.parametrize("firmware", FIRMWARES)
@pytest.mark.parametrize("stop", [Command.VEL, Command.STOP])
def test_negative_seta_changes_the_braking_only(firmware: str, stop: Command) -> None:
    d = Drive(firmware)
    d.send(Command.SETA, -100)  # deceleration 100 mm/s^2
    d.send(Command.VEL, 300)
    up = d.run(2.0)
    assert _first([s.trans_vel for s in up], 0.3) == pytest.approx(1.0, abs=CYCLE)  # 300
    x0 = d.pose[0]
    d.send(stop, 0 if stop == Command.VEL else None)
    down = d.run(4.0)
    # 0.3 m/s to rest at 0.1 m/s^2: 3 s and 0.45 m (the default: 1 s and 0.15 m).
    assert _first([s.trans_vel for s in down], 0.0) == pytest.approx(3.0, abs=CYCLE)
    assert d.pose[0] - x0 == pytest.approx(0.3**2 / (2 * 0.1), abs=0.3 * CYCLE)
    assert d.model.velocity == (0.0, 0.0)


@pytest.mark.parametrize("firmware", FIRMWARES)
def test_a_reversal_brakes_at_the_deceleration_then_speeds_up_at_the_acceleration(
    firmware: str,
) -> None:
    d = Drive(firmware)
    d.send(Command.VEL, 300)
    d.run(2.0)
    d.send(Command.SETA, 100)  # acceleration 100; the deceleration stays 300
    d.send(Command.VEL, -300)
    sips = d.run(5.0)
    speeds = [s.trans_vel for s in sips]
    assert _first(speeds, 0.0) == pytest.approx(1.0, abs=CYCLE)  # 0.3 m/s at 0.3 m/s^2
    assert _first(speeds, -0.3) == pytest.approx(1.0 + 3.0, abs=CYCLE)  # then at 0.1


@pytest.mark.parametrize("firmware", FIRMWARES)
def test_setra_sets_the_rotational_acceleration_and_deceleration(firmware: str) -> None:
    d = Drive(firmware)
    d.send(Command.SETRA, 50)  # deg/s^2 (default 100)
    d.send(Command.SETRA, -20)
    d.send(Command.RVEL, 60)
    up = d.run(2.0)
    rates = [math.degrees(s.rot_vel) for s in up]
    assert _first([math.radians(r) for r in rates], math.radians(60)) == pytest.approx(
        60 / 50, abs=CYCLE
    )
    assert rates[4] == pytest.approx(25.0, abs=1.0)  # 5 deg/s more every cycle
    th0 = d.pose[2]
    d.send(Command.RVEL, 0)
    down = d.run(4.0)
    # 60 deg/s to rest at 20 deg/s^2: 3 s and 90 deg (the default: 0.6 s and 18 deg).
    assert _first([s.rot_vel for s in down], 0.0) == pytest.approx(3.0, abs=CYCLE)
    assert d.pose[2] - th0 == pytest.approx(60.0**2 / (2 * 20.0), abs=60.0 * CYCLE)
    assert d.model.velocity == (0.0, 0.0)
    if firmware == "arcos":
        config = d.config()
        assert (config.get("rot_accel"), config.get("rot_decel")) == (50, 20)
        assert (config.get("trans_accel"), config.get("trans_decel")) == (300, 300)


@pytest.mark.parametrize("firmware", FIRMWARES)
def test_seta_and_setra_above_the_top_are_capped(firmware: str) -> None:
    d = Drive(firmware)
    for cmd, arg in ((Command.SETA, 100), (Command.SETA, -100)):
        d.send(cmd, arg)
    for cmd, arg in ((Command.SETRA, 20), (Command.SETRA, -20)):
        d.send(cmd, arg)
    for cmd, arg in ((Command.SETA, 5000), (Command.SETA, -5000)):
        d.send(cmd, arg)  # above TRANSACCTOP (300): 300, not ignored
    for cmd, arg in ((Command.SETRA, 1000), (Command.SETRA, -65535)):
        d.send(cmd, arg)  # above ROTACCTOP (100): 100
    a = d.model.accel
    assert (a.trans_accel, a.trans_decel, a.rot_accel, a.rot_decel) == (300, 300, 100, 100)
    config = d.config()
    assert (config.get("trans_accel_top"), config.get("rot_accel_top")) == (300, 100)
    if firmware == "arcos":
        fields = ("trans_accel", "trans_decel", "rot_accel", "rot_decel")
        assert [config.get(f) for f in fields] == [300, 300, 100, 100]
    d.send(Command.VEL, 300)
    d.send(Command.RVEL, 50)
    sips = d.run(2.0)
    assert _first([s.trans_vel for s in sips], 0.3) == pytest.approx(1.0, abs=CYCLE)
    assert _first([s.rot_vel for s in sips], math.radians(50)) == pytest.approx(0.5, abs=CYCLE)


@pytest.mark.parametrize("firmware", FIRMWARES)
def test_seta_0_changes_nothing(firmware: str) -> None:
    d = Drive(firmware)
    d.send(Command.SETA, 120)
    d.send(Command.SETRA, -40)
    d.send(Command.SETA, 0)
    d.send(Command.SETRA, 0)
    a = d.model.accel
    assert (a.trans_accel, a.trans_decel, a.rot_accel, a.rot_decel) == (120, 300, 100, 40)
    assert d.model.take_outbox() == []  # no answer


@pytest.mark.parametrize("firmware", FIRMWARES)
def test_move_brakes_at_the_set_deceleration(firmware: str) -> None:
    d = Drive(firmware)
    d.send(Command.SETA, -100)
    d.send(Command.MOVE, 500)
    sips = d.run(8.0)
    speeds = [s.trans_vel for s in sips]
    # Up at 0.3 m/s^2, down at 0.1: the peak v has v^2/0.6 + v^2/0.2 = 0.5 m, v = 0.274 m/s
    # (0.387 with the default deceleration); the braking takes v / 0.1 = 2.7 s.
    peak = math.sqrt(0.5 / (1 / 0.6 + 1 / 0.2))
    assert max(speeds) == pytest.approx(peak, abs=0.02)
    top = speeds.index(max(speeds))
    stopped = next(i for i in range(top, len(speeds)) if speeds[i] <= SPEED_TOL)
    assert (stopped - top) * CYCLE == pytest.approx(peak / 0.1, abs=3 * CYCLE)
    assert min(speeds) >= -0.01  # no overshoot and back
    assert d.pose[0] == pytest.approx(0.5, abs=POS_TOL) and d.model.velocity == (0.0, 0.0)


@pytest.mark.parametrize("firmware", FIRMWARES)
def test_head_turns_on_the_setra_rates(firmware: str) -> None:
    d = Drive(firmware)
    d.send(Command.SETRA, 50)
    d.send(Command.SETRA, -20)
    d.send(Command.HEAD, 90)
    sips = d.run(8.0)
    rates = [math.degrees(s.rot_vel) for s in sips]
    # Peak w: w^2/100 + w^2/40 = 90 deg, w = 50.7 deg/s; no more than 5 deg/s a cycle up.
    peak = math.sqrt(90.0 / (1 / 100 + 1 / 40))
    assert max(rates) == pytest.approx(peak, abs=3.0)
    assert all(b - a <= 5.0 + 0.5 for a, b in zip(rates, rates[1:]))
    assert all(r >= -math.degrees(BACK_TOL) for r in rates)
    assert d.pose[2] == pytest.approx(90.0, abs=HEAD_TOL) and d.model.velocity == (0.0, 0.0)


@pytest.mark.parametrize("firmware", FIRMWARES)
def test_digout_sets_and_resets_the_selected_outputs(firmware: str) -> None:
    """DIGOUT (30): the high byte selects outputs, the low byte sets or resets them (P2OS
    manual); the SIP's DIGOUT byte reports them."""
    drive = Drive(firmware)
    drive.send(Command.DIGOUT, 0x0F0F)  # select 0-3, set them all
    drive.run(0.1)
    assert drive.last is not None and drive.last.io.digout == 0x0F
    drive.send(Command.DIGOUT, 0x0302)  # select 0-1: reset 0, set 1; 2-3 untouched
    drive.run(0.1)
    assert drive.last.io.digout == 0x0E
    drive.send(Command.DIGOUT, 0x0000)  # nothing selected: nothing changes
    drive.run(0.1)
    assert drive.last.io.digout == 0x0E
