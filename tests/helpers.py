"""Functions shared by the tests (``from helpers import ...``; pytest puts ``tests/`` on
``sys.path``, as it has no ``__init__.py``)."""

from __future__ import annotations

import socket
import subprocess
import time
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from facl_nav.p2os.codec import Decoder, encode_command, parse_command
from facl_nav.p2os.protocol import Command, command_name

if TYPE_CHECKING:
    from facl_nav.p2os.emulator import P2OSEmulator

#: The stop sequence a robot must receive on every exit path, as command names.
STOP = ["STOP", "VEL 0", "RVEL 0", "ENABLE 0", "CLOSE"]


def wait_until(predicate: Callable[[], bool], timeout: float = 3.0, poll: float = 0.005) -> bool:
    """Call ``predicate`` every ``poll`` s until it is true (True) or ``timeout`` s have
    passed (False)."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(poll)
    return False


def abandon_open_robot(emulator: P2OSEmulator, pause: float) -> None:
    """A raw TCP client opens the emulator's robot (SYNC0-2, OPEN, ``pause`` s after each)
    and hangs up without CLOSE, as a crashed client would; the robot is left open."""
    port = int(emulator.url.rsplit(":", 1)[1])
    raw = socket.create_connection(("127.0.0.1", port), timeout=2)
    for cmd in (Command.SYNC0, Command.SYNC1, Command.SYNC2, Command.OPEN):
        raw.sendall(encode_command(cmd))
        time.sleep(pause)
    assert wait_until(lambda: emulator.model.is_open)
    raw.close()


def kill_if_running(proc: subprocess.Popen) -> None:
    """Kill ``proc`` and wait for it, unless it has ended (for a ``finally:``)."""
    if proc.poll() is None:
        proc.kill()
        proc.wait()


def run_record(spec: Any, evals: list[dict[str, Any]], agent_info: dict | None = None) -> dict:
    """A finished benchmark run's record (what the report reads) with these evaluations."""
    return {
        "run_id": spec.run_id,
        "spec": spec.to_dict(),
        "status": "ok",
        "evals": evals,
        "final": evals[-1],
        "env_steps": evals[-1]["env_steps"],
        "train_wall_time_s": evals[-1]["wall_time_s"],
        "agent_info": agent_info or {},
        "hardware": {"processor": "test cpu", "cpu_count": 2},
    }


def packets_after_open(emu: P2OSEmulator, connection: int = 1) -> list[str]:
    """The commands the emulator received after OPEN, as ``"VEL 0"``, ``"CLOSE"``...; from
    the raw bytes. The handshake's commands 0..2 and PULSE are left out."""
    names, opened = [], False
    for body in Decoder().feed(emu.received_bytes(connection)):
        p = parse_command(body)
        if not opened:
            opened = p.command == Command.OPEN and names[-1:] == ["SYNC2"]
            names.append("OPEN" if opened else f"SYNC{p.command}")
            continue
        if p.command != Command.PULSE:
            arg = "" if p.arg is None else f" {p.arg}"
            names.append(f"{command_name(p.command)}{arg}")
    return names[names.index("OPEN") + 1 :]
