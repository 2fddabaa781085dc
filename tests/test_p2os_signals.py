"""The stop path under signals, through real processes against the emulator.

Each trial is a real ``facl-nav run`` process driving a trained FACL policy on an emulator
of this test process; once the robot moves, one or more of SIGINT, SIGTERM, SIGHUP and
SIGQUIT are sent at chosen spacings (down to tens of microseconds). Every trial checks the
bytes the emulator received (the connection ends with exactly one stop sequence, STOP,
VEL 0, RVEL 0, ENABLE 0, CLOSE, and nothing after it), the exit code (128 + the signal the
run reports), the message, and that the link's threads ended.

To run many trials in little time, the processes are forked from a warm driver process (a
small script that imported everything ``facl-nav run`` needs and calls its ``main``); it
also sends the signals, busy-waiting between them for microsecond spacings. A few trials
start ``python -m facl_nav.cli run`` cold to show the same of the real command.
"""

from __future__ import annotations

import json
import os
import random
import re
import signal
import subprocess
import sys
import tempfile
import textwrap
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import pytest
from helpers import ProcessGroup, kill_if_running, wait_until

import facl_nav  # noqa: F401 - registers the env ids
from facl_nav.agents.facl import FACL
from facl_nav.p2os.codec import Decoder, encode_command, parse_command
from facl_nav.p2os.emulator import P2OSEmulator, RobotModel
from facl_nav.p2os.protocol import Command, command_name

pytestmark = pytest.mark.timeout(120)

INT, TERM, HUP, QUIT = signal.SIGINT, signal.SIGTERM, signal.SIGHUP, signal.SIGQUIT
KINDS = (INT, TERM, HUP, QUIT)
STOP_SEQUENCE = [("STOP", None), ("VEL", 0), ("RVEL", 0), ("ENABLE", 0), ("CLOSE", None)]
STOP_BYTES = b"".join(
    encode_command(c, a)
    for c, a in (
        (Command.STOP, None),
        (Command.VEL, 0),
        (Command.RVEL, 0),
        (Command.ENABLE, 0),
        (Command.CLOSE, None),
    )
)
STOPPED = "the robot was stopped (STOP, VEL 0, RVEL 0, ENABLE 0, CLOSE sent)"
NOT_STOPPED = "THE ROBOT MAY NOT HAVE STOPPED"
#: Longest wait from the first signal to the CLOSE at the emulator (s); the watchdog is 2 s.
STOP_LATENCY_S = 1.0

DRIVER = textwrap.dedent(
    r"""
    import atexit, gc, json, os, signal, sys, threading, time, traceback
    for s in (signal.SIGTERM, signal.SIGHUP, signal.SIGQUIT):
        signal.signal(s, signal.SIG_DFL)  # as in a terminal session
    import gymnasium as gym
    import facl_nav
    from facl_nav.agents.facl import FACL
    from facl_nav.cli import main
    import facl_nav.p2os.commands, facl_nav.p2os.env, facl_nav.p2os.link

    def reply(obj):
        sys.stdout.write(json.dumps(obj) + "\n")
        sys.stdout.flush()

    def warm(model):  # JIT and caches in memory before any fork
        obs, _ = gym.make("facl_nav/GoalSeeking-v0").reset(seed=0)
        FACL.load(model).predict(obs, deterministic=True)

    def child(cmd):
        null = os.open(os.devnull, os.O_RDONLY)
        os.dup2(null, 0)
        for fd, name in ((1, ".out"), (2, ".err")):
            os.dup2(os.open(cmd["out"] + name, os.O_WRONLY | os.O_CREAT | os.O_TRUNC), fd)
        for s, how in cmd.get("dispositions", {}).items():
            signal.signal(int(s), getattr(signal, how))
        code = 1
        try:
            if "argv" in cmd:
                code = main(cmd["argv"])
            else:
                exec(cmd["code"], {"__name__": "__main__"})
                code = 0
        except SystemExit as exc:
            code = exc.code if isinstance(exc.code, int) else 1
        except BaseException:
            traceback.print_exc()
        names = sorted(t.name for t in threading.enumerate())
        sys.stderr.write("THREADS " + json.dumps(names) + "\n")
        # What sys.exit does, less the teardown of the forked heap (0.7 s a process):
        # the exit functions run (the link's close_all_links among them), then exit.
        atexit._run_exitfuncs()
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)

    gc.freeze()  # fewer copy-on-write faults in the children
    reply({"ready": True})
    for line in sys.stdin:
        cmd = json.loads(line)
        op = cmd["op"]
        if op == "warm":
            warm(cmd["model"])
            gc.freeze()
            reply({})
        elif op == "spawn":
            sys.stdout.flush()
            pid = os.fork()
            if pid == 0:
                child(cmd)
            reply({"pid": pid})
        elif op == "fire":
            time.sleep(cmd.get("delay_s", 0.0))
            sent = []
            for sig, gap_us in cmd["signals"]:
                if sent:
                    due = sent[-1] + gap_us * 1000
                    while time.monotonic_ns() < due:
                        pass
                os.kill(cmd["pid"], sig)
                sent.append(time.monotonic_ns())
            reply({"sent_ns": sent})
        elif op == "poll":
            pid, status = os.waitpid(cmd["pid"], os.WNOHANG)
            reply({"code": os.waitstatus_to_exitcode(status) if pid else None})
    """
)


class Driver:
    """The warm driver process (see the module docstring)."""

    def __init__(self, model: Path) -> None:
        env = dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1")
        # its own process group: the runs it forks are in it, and close() ends them all
        self.group = ProcessGroup(
            [sys.executable, "-c", DRIVER],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            text=True,
            env=env,
        )
        self.proc = self.group.proc
        assert self.ask_line() == {"ready": True}
        self.ask({"op": "warm", "model": str(model)})

    def ask_line(self) -> dict[str, Any]:
        line = self.proc.stdout.readline()
        assert line, "the signal driver died"
        return json.loads(line)

    def ask(self, cmd: dict[str, Any]) -> dict[str, Any]:
        self.proc.stdin.write(json.dumps(cmd) + "\n")
        self.proc.stdin.flush()
        return self.ask_line()

    def close(self) -> None:
        """End the driver (EOF on its stdin), then whatever is left of its group (a run a
        failed trial left driving), and check that nothing is."""
        try:
            self.proc.stdin.close()
            self.proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            pass
        finally:
            self.group.stop()


@dataclass
class Trial:
    """One process: what to send it and what came of it.

    ``signals`` is a list of (signal, gap in microseconds after the previous one); ``delay_s``
    waits after the robot started moving, so that signals land in every phase of a step.
    """

    signals: list[tuple[int, float]]
    delay_s: float = 0.0
    kill_robot_end: bool = False  # the emulator's end of the link dies instead
    emu: P2OSEmulator | None = None
    pid: int = 0
    out: str = ""
    started: float = 0.0
    sent_ns: list[int] = field(default_factory=list)
    code: int | None = None
    stdout: str = ""
    stderr: str = ""

    @property
    def gaps_us(self) -> list[float]:
        return [(b - a) / 1000 for a, b in zip(self.sent_ns, self.sent_ns[1:])]


@pytest.fixture(scope="module")
def model_path(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A goal seeker that drives straight at a goal ahead at 350 mm/s (1,000 steps, < 1 s)."""
    agent = FACL(gym.make("facl_nav/GoalSeeking-v0"), seed=0).learn(1000)
    return agent.save(tmp_path_factory.mktemp("model") / "goal.npz")


@pytest.fixture(scope="module")
def driver(model_path: Path) -> Iterator[Driver]:
    d = Driver(model_path)
    try:
        yield d
    finally:
        d.close()


def run_argv(model: Path, url: str) -> list[str]:
    """``facl-nav run`` towards a goal 5 m straight ahead: about 15 s of driving."""
    return ["run", "--model", str(model), "--port", url, "--goal", "5", "0", "--quiet"]


def moving(emu: P2OSEmulator) -> bool:
    """Enabled and commanded forward: the robot is driving (or speeding up to it)."""
    return emu.model.enabled and emu.model.setpoint[0] > 0.0


def run_trials(
    driver: Driver, model: Path, trials: list[Trial], parallel: int = 4, timeout: float = 20.0
) -> list[Trial]:
    """Run the trials, ``parallel`` processes at a time, each on its own emulator."""
    pending, active = list(trials), []
    tmp = tempfile.mkdtemp(prefix="p2os-signals-")
    while pending or active:
        while pending and len(active) < parallel:
            t = pending.pop(0)
            t.emu = P2OSEmulator(RobotModel("open_field", start=(2.0, 5.0, 0.0)))
            t.emu.listen("127.0.0.1", 0)
            t.emu.start()
            t.out = os.path.join(tmp, f"trial{len(trials) - len(pending)}")
            argv = run_argv(model, t.emu.url)
            t.pid = driver.ask({"op": "spawn", "argv": argv, "out": t.out})["pid"]
            t.started = time.monotonic()
            active.append(t)
        for t in list(active):
            assert time.monotonic() - t.started < timeout, f"trial {t.signals} hangs"
            if not t.sent_ns:
                if moving(t.emu):
                    fire(driver, t)
                continue
            t.code = driver.ask({"op": "poll", "pid": t.pid})["code"]
            if t.code is None:
                continue
            t.stdout = Path(t.out + ".out").read_text()
            t.stderr = Path(t.out + ".err").read_text()
            time.sleep(0.05)  # the last bytes reach the emulator's log
            t.emu.stop()
            active.remove(t)
        time.sleep(0.002)
    return trials


def fire(driver: Driver, t: Trial) -> None:
    if t.kill_robot_end:
        time.sleep(t.delay_s)
        t.emu.stop()  # the robot's end of the link dies: sockets closed, no more bytes
        t.sent_ns = [time.monotonic_ns()]
        if t.signals:
            t.sent_ns = driver.ask(
                {"op": "fire", "pid": t.pid, "signals": t.signals, "delay_s": 0.001}
            )["sent_ns"]
        return
    t.sent_ns = driver.ask(
        {"op": "fire", "pid": t.pid, "signals": t.signals, "delay_s": t.delay_s}
    )["sent_ns"]


def received_packets(emu: P2OSEmulator) -> list[tuple[str, object]]:
    """Every client packet of the first connection, decoded from the raw bytes received
    (commands 0, 1, 2 are SYNC0..2 until the OPEN that follows SYNC2)."""
    packets: list[tuple[str, object]] = []
    opened = False
    for body in Decoder().feed(emu.received_bytes(connection=1)):
        p = parse_command(body)
        name = command_name(p.command)
        if not opened and p.command <= Command.SYNC2:
            opened = p.command == Command.OPEN and packets[-1:] == [("SYNC2", None)]
            name = "OPEN" if opened else f"SYNC{p.command}"
        packets.append((name, p.arg))
    return packets


def interrupted_by(stderr: str) -> tuple[int, list[int]]:
    """The signal ``run`` reports and every signal it lists as received."""
    m = re.search(r"interrupted by (SIG\w+)(?: \((\d+) signals: ([A-Z, ]+)\))?;", stderr)
    assert m, stderr
    first = signal.Signals[m.group(1)]
    listed = [signal.Signals[n.strip()] for n in m.group(3).split(",")] if m.group(3) else []
    if m.group(2):
        assert int(m.group(2)) == len(listed)
    return first, listed or [first]


def threads_left(stderr: str) -> list[str]:
    m = re.search(r"^THREADS (.*)$", stderr, re.M)
    assert m, stderr
    return json.loads(m.group(1))


def check_one_stop(t: Trial, threads: bool = True) -> None:
    """What every trial must show: one stop sequence, last, soon; the code; the message."""
    packets = received_packets(t.emu)
    raw = t.emu.received_bytes(connection=1)
    detail = f"signals {t.signals} gaps {t.gaps_us} code {t.code}\n{t.stderr}\n{packets[-12:]}"
    assert raw.endswith(STOP_BYTES), detail  # byte-exact, and nothing after CLOSE
    assert packets[-5:] == STOP_SEQUENCE, detail
    assert packets.count(("ENABLE", 0)) == 1 and packets.count(("CLOSE", None)) == 1, detail
    before = packets[: packets.index(("ENABLE", 0))]
    assert ("VEL", 350) in before, detail  # it was driving when interrupted
    close = encode_command(Command.CLOSE)
    close_at = next(ts for ts, _, d in reversed(t.emu.received) if d.endswith(close))
    assert close_at - t.sent_ns[0] / 1e9 < STOP_LATENCY_S, detail
    model = t.emu.model
    assert not model.is_open and not model.enabled and model.setpoint == (0.0, 0.0)
    if threads:  # the driver prints the threads left when ``main`` returned
        left = threads_left(t.stderr)
        assert "p2os-keepalive" not in left and "p2os-reader" not in left, detail
    assert '"summary"' not in t.stdout, detail  # an interrupted run reports no summary


def check_interrupted(t: Trial, threads: bool = True) -> None:
    check_one_stop(t, threads)
    first, listed = interrupted_by(t.stderr)
    sent = [s for s, _ in t.signals]
    detail = f"signals {t.signals} gaps {t.gaps_us}\n{t.stderr}"
    assert t.code == 128 + first, detail
    assert first in sent and all(s in sent for s in listed), detail
    if len(sent) > 1 and min(t.gaps_us) > 20_000:
        assert first == sent[0], detail  # far apart: the first sent is the first handled
    assert STOPPED in t.stderr and NOT_STOPPED not in t.stderr, detail
    assert "Traceback" not in t.stderr, detail


# ----------------------------------------------------------------------------- trials


def test_each_signal_alone_stops_the_robot_once(driver: Driver, model_path: Path) -> None:
    trials = [Trial([(s, 0)]) for s in KINDS]
    for t in run_trials(driver, model_path, trials):
        check_interrupted(t)
        assert interrupted_by(t.stderr) == (t.signals[0][0], [t.signals[0][0]])


def test_two_signals_50_to_400_microseconds_apart(driver: Driver, model_path: Path) -> None:
    """24 trials: each kind first 6 times, a random second one 50-400 us later."""
    rng = random.Random(10)
    trials = [
        Trial([(first, 0), (rng.choice(KINDS), rng.uniform(50, 400))], rng.uniform(0, 0.1))
        for first in KINDS
        for _ in range(6)
    ]
    for t in run_trials(driver, model_path, trials):
        check_interrupted(t)
    gaps = [g for t in trials for g in t.gaps_us]
    assert min(gaps) >= 50 and sorted(gaps)[len(gaps) // 2] < 1000  # the spacing held


def test_bursts_of_mixed_signals(driver: Driver, model_path: Path) -> None:
    """8 trials of 3 to 6 signals of random kinds, 0-3000 us apart."""
    rng = random.Random(11)
    trials = []
    for _ in range(8):
        n = rng.randint(3, 6)
        sigs = [(rng.choice(KINDS), 0 if k == 0 else rng.uniform(0, 3000)) for k in range(n)]
        trials.append(Trial(sigs, rng.uniform(0, 0.1)))
    for t in run_trials(driver, model_path, trials):
        check_interrupted(t)


def test_second_signal_while_the_run_unwinds_and_reports(driver: Driver, model_path: Path) -> None:
    """6 trials, the second signal 1-150 ms later: during the stop, the report, the exit."""
    rng = random.Random(12)
    gaps_us = [1_000, 5_000, 20_000, 50_000, 100_000, 150_000]
    trials = [Trial([(rng.choice(KINDS), 0), (rng.choice(KINDS), g)]) for g in gaps_us]
    for t in run_trials(driver, model_path, trials):
        check_interrupted(t)


def test_dead_robot_end_is_reported_and_never_called_stopped(
    driver: Driver, model_path: Path
) -> None:
    """The emulator's end dies mid-run (alone, or with a SIGTERM 1 ms later): exit 4."""
    trials = [Trial([], kill_robot_end=True), Trial([(TERM, 0)], kill_robot_end=True)]
    alone, signalled = run_trials(driver, model_path, trials)
    for t in trials:
        assert t.code == 4, t.stderr
        assert NOT_STOPPED in t.stderr and "the robot was stopped" not in t.stderr, t.stderr
        assert re.search(r"the connection was broken|failed: write failed", t.stderr), t.stderr
        assert "watchdog" in t.stderr and "Traceback" not in t.stderr, t.stderr
        assert "p2os-keepalive" not in threads_left(t.stderr)
    assert "interrupted" not in alone.stderr
    assert "interrupted by SIGTERM" in signalled.stderr


def test_the_watchdog_halts_a_robot_whose_run_was_killed(
    driver: Driver, model_path: Path, tmp_path: Path
) -> None:
    """Nothing can be sent after SIGKILL: the robot, left open and driving, is stopped by
    its own watchdog about 2 s after the last packet."""
    emu = P2OSEmulator(RobotModel("open_field", start=(2.0, 5.0, 0.0)))
    emu.listen("127.0.0.1", 0)
    with emu:
        argv = run_argv(model_path, emu.url)
        pid = driver.ask({"op": "spawn", "argv": argv, "out": str(tmp_path / "k")})["pid"]
        assert wait_until(lambda: emu.model.velocity[0] > 0.1, timeout=20)
        os.kill(pid, signal.SIGKILL)
        assert wait_until(lambda: driver.ask({"op": "poll", "pid": pid})["code"] is not None, 10)
        killed = time.monotonic()
        assert emu.model.is_open and emu.model.velocity[0] > 0.1  # left open, driving
        assert ("CLOSE", None) not in received_packets(emu)[4:]  # no stop could be sent
        assert wait_until(lambda: emu.model.watchdog_tripped, timeout=4.0)
        assert 1.5 < time.monotonic() - killed < 2.8  # 2 s after the last packet
        assert wait_until(lambda: emu.model.velocity == (0.0, 0.0), timeout=3.0)  # decelerated


# ----------------------------------------------------------------------------- cold processes


def test_cold_facl_nav_run_with_sighup_ignored_then_sigquit(model_path: Path) -> None:
    """The real command, started under ``nohup`` (SIGHUP ignored): SIGHUP still stops the
    robot (a run is supervised: a closed terminal must stop it), SIGQUIT 200 us later is
    only recorded."""
    emu = P2OSEmulator(RobotModel("open_field", start=(2.0, 5.0, 0.0)))
    emu.listen("127.0.0.1", 0)
    with emu:
        proc = subprocess.Popen(
            ["nohup", sys.executable, "-m", "facl_nav.cli", *run_argv(model_path, emu.url)],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        try:
            end = time.monotonic() + 20
            while not moving(emu):
                assert time.monotonic() < end and proc.poll() is None, proc.stderr.read()
                time.sleep(0.005)
            os.kill(proc.pid, HUP)
            t0 = time.monotonic_ns()
            while time.monotonic_ns() < t0 + 200_000:
                pass
            os.kill(proc.pid, QUIT)
            t1 = time.monotonic_ns()
            out, err = proc.communicate(timeout=20)
        finally:
            kill_if_running(proc)
        time.sleep(0.05)
        t = Trial([(HUP, 0), (QUIT, 200)], emu=emu, code=proc.returncode, stdout=out)
        t.stderr, t.sent_ns = err, [t0, t1]
        check_interrupted(t, threads=False)


LIBRARY_CHILD = textwrap.dedent(
    """
    import signal, sys, time
    signal.signal(int(sys.argv[2]), getattr(signal, sys.argv[3]))  # the program's choice
    from facl_nav.p2os.link import P2OSConnectionError, P2OSLink
    link = P2OSLink(sys.argv[1]).open()
    link.set_velocity(250, 0)
    print("ready", flush=True)
    try:
        for _ in range(300):
            link.set_velocity(250, 0)
            time.sleep(0.05)
    except P2OSConnectionError as exc:
        print("continued after the stop:", exc, flush=True)
        sys.exit(0)
    sys.exit(5)
    """
)


@pytest.mark.parametrize(
    ("sig", "disposition", "code"),
    [(HUP, "SIG_DFL", 129), (QUIT, "SIG_DFL", 131), (HUP, "SIG_IGN", 0)],
)
def test_a_plain_link_program_stops_on_sighup_and_sigquit(
    sig: int, disposition: str, code: int
) -> None:
    """Not ``run``: a program of the user's. SIGHUP and SIGQUIT stop the robot and exit
    with 128 + N; a signal the program ignores (SIG_IGN) still stops the robot, and the
    program goes on: its next command raises."""
    emu = P2OSEmulator(RobotModel("open_field", start=(2.0, 5.0, 0.0)))
    emu.listen("127.0.0.1", 0)
    with emu:
        proc = subprocess.Popen(
            [sys.executable, "-c", LIBRARY_CHILD, emu.url, str(int(sig)), disposition],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        try:
            assert proc.stdout.readline().strip() == "ready"
            end = time.monotonic() + 10
            while emu.model.velocity[0] < 0.05:
                assert time.monotonic() < end
                time.sleep(0.005)
            os.kill(proc.pid, sig)
            out, err = proc.communicate(timeout=20)
        finally:
            kill_if_running(proc)
        time.sleep(0.05)
        packets = received_packets(emu)
    assert proc.returncode == code, err
    assert packets[-5:] == STOP_SEQUENCE and packets.count(("CLOSE", None)) == 1
    if disposition == "SIG_IGN":
        assert "continued after the stop" in out and "closed" in out
