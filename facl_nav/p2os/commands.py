"""The ``facl-nav p2os-sim`` and ``facl-nav run`` commands.

``p2os-sim`` serves the P2OS emulator (a pymunk-backed P2-DX) on a TCP port or a
pseudo-terminal, until SIGINT, SIGTERM, SIGHUP or SIGQUIT (exit 0) or ``--duration``
seconds. Arguments it cannot serve are refused at start-up (exit 2, the message names the
option and what is allowed); an error while serving ends it with a message (exit 1).

``run`` drives a trained FACL policy on a robot (a device path) or on the emulator
(``socket://host:port``), in the task the model learned: the P2OS env is made from the
model's saved task settings (:attr:`facl_nav.agents.facl.FACL.task_config`: behaviour,
version, observation layout, reward options). ``--task``, ``--version`` and the task
options in ``--env-kwargs`` only check it: one that differs from the model's is an error,
before anything connects. Its exit codes (:data:`RUN_EXIT_CODES`): 0 every episode
succeeded, 3 one did not, 2 bad arguments, 1 a robot or link error, 128 + N interrupted
by signal N (SIGHUP 129, SIGINT 130, SIGQUIT 131, SIGTERM 143), and 4 when the stop
sequence could not be delivered (before all the others: the robot may still be moving).
What it prints about the robot is the link's :class:`~facl_nav.p2os.link.StopReport`:
it says "the robot was stopped" only when the whole stop sequence went out on a working
connection.
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import signal
import sys
import threading
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from facl_nav.agents.commands import json_object_arg
from facl_nav.envs import pioneer
from facl_nav.p2os import interrupts
from facl_nav.p2os.params import ROBOT_PARAMS
from facl_nav.p2os.protocol import DEFAULT_BAUD

#: Where MobileSim, and by default this emulator, listen.
DEFAULT_LISTEN = "127.0.0.1:8101"

#: ``facl-nav run`` exit codes; 128 + N (:func:`interrupts.exit_code`) after signal N.
RUN_EXIT_CODES: dict[int, str] = {
    0: "every episode reached its goal",
    1: "a robot or link error (or an unexpected one); the message says what the robot got",
    2: "bad arguments (a task that differs from the model's included); nothing connected",
    3: "an episode did not succeed (collision, step limit)",
    4: "the stop sequence could not be delivered: the robot may still be moving",
    129: "interrupted by SIGHUP",
    130: "interrupted by SIGINT (Ctrl-C)",
    131: "interrupted by SIGQUIT",
    143: "interrupted by SIGTERM",
}
#: Exit code of a run whose stop could not be delivered (it wins over every other code).
STOP_FAILED_EXIT = 4
#: The emulator's options, by the emulator argument they set (for error messages).
SIM_OPTIONS: dict[str, str] = {
    "start": "--start",
    "name": "--name",
    "sonars_per_sip": "--sonars-per-sip",
    "sonar_noise_std": "--sonar-noise",
    "drop_rate": "--drop-rate",
    "corrupt_rate": "--corrupt-rate",
    "seed": "--seed",
    "split": "--split",
    "left_open": "--left-open",
    "no_config": "--no-config",
}


def _host_port(text: str) -> tuple[str, int]:
    host, sep, port = text.rpartition(":")
    if not sep or not host:
        raise argparse.ArgumentTypeError(f"expected HOST:PORT, got {text!r}")
    try:
        number = int(port)
    except ValueError:
        raise argparse.ArgumentTypeError(f"port must be an integer, got {port!r}") from None
    if not 0 <= number <= 65535:
        raise argparse.ArgumentTypeError(f"port must be in 0..65535, got {number}")
    return host, number


def _rate(text: str) -> float:
    """A probability in [0, 1] (NaN refused)."""
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not 0.0 <= value <= 1.0:
        raise argparse.ArgumentTypeError(f"a rate is a probability in [0, 1], got {text!r}")
    return value


def _duration(text: str) -> float:
    """A finite number of seconds > 0."""
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not 0.0 < value < math.inf:
        raise argparse.ArgumentTypeError(
            f"a duration is a finite number of seconds > 0, got {text!r} (omit --duration "
            "to serve until a signal)"
        )
    return value


def _seed(text: str) -> int:
    """An integer >= 0."""
    try:
        value = int(text)
    except ValueError:
        value = -1
    if value < 0:
        raise argparse.ArgumentTypeError(f"a seed is an integer >= 0, got {text!r}")
    return value


def _scenario_arg(text: str) -> str | dict[str, Any]:
    """A scenario name, or a ``.json`` file of a scenario (read and parsed here)."""
    from facl_nav.envs.scenarios import SCENARIO_DATA

    if not text.endswith(".json"):
        if text not in SCENARIO_DATA:
            raise argparse.ArgumentTypeError(
                f"unknown scenario {text!r}; allowed: {', '.join(SCENARIO_DATA)} or a "
                "scenario file NAME.json"
            )
        return text
    path = Path(text)
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError:
        raise argparse.ArgumentTypeError(f"scenario file {text!r} does not exist") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise argparse.ArgumentTypeError(f"cannot read scenario file {text!r}: {exc}") from None
    except json.JSONDecodeError as exc:
        raise argparse.ArgumentTypeError(
            f"scenario file {text!r} is not valid JSON: {exc}"
        ) from None
    if not isinstance(data, dict):
        raise argparse.ArgumentTypeError(
            f"scenario file {text!r} holds a {type(data).__name__}; a scenario is a JSON "
            "object with bounds, obstacles, start, goal"
        )
    return data


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``p2os-sim`` and ``run`` to the ``facl-nav`` parser."""
    sim = subparsers.add_parser(
        "p2os-sim",
        help="serve a P2OS robot emulator (TCP or pseudo-terminal)",
        description=(
            "A P2OS server backed by the pymunk world: answers the SYNC handshake as a "
            "Pioneer p2dx, streams SIPs every 100 ms after OPEN, follows VEL and RVEL."
        ),
    )
    where = sim.add_mutually_exclusive_group()
    where.add_argument(
        "--listen",
        type=_host_port,
        default=None,
        metavar="HOST:PORT",
        help=f"listen on TCP (default {DEFAULT_LISTEN}; port 0 picks a free one)",
    )
    where.add_argument(
        "--pty", action="store_true", help="serve on a pseudo-terminal; prints its device path"
    )
    sim.add_argument(
        "--scenario", type=_scenario_arg, default="open_field", help="scenario name or .json"
    )
    sim.add_argument(
        "--start", type=float, nargs=3, metavar=("X", "Y", "THETA"), help="start pose (m, rad)"
    )
    sim.add_argument("--name", default="facl-nav-emulator", help="robot name sent in SYNC2")
    sim.add_argument(
        "--subclass",
        default="p2dx",
        choices=sorted(ROBOT_PARAMS),
        help="robot subclass sent in SYNC2 (selects the conversion factors)",
    )
    sim.add_argument(
        "--sonars-per-sip", type=int, default=4, help="sonars fired per 100 ms cycle (0..8)"
    )
    sim.add_argument("--sonar-noise", type=float, default=0.0, help="sonar noise std (m, >= 0)")
    sim.add_argument("--drop-rate", type=_rate, default=0.0, help="fault: SIPs dropped")
    sim.add_argument("--corrupt-rate", type=_rate, default=0.0, help="fault: SIPs corrupted")
    sim.add_argument("--split", action="store_true", help="fault: packets split in fragments")
    sim.add_argument("--left-open", action="store_true", help="fault: start already open")
    sim.add_argument("--no-config", action="store_true", help="fault: never answer CONFIG")
    sim.add_argument("--seed", type=_seed, default=None, help="seed of faults and noise")
    sim.add_argument(
        "--duration", type=_duration, default=None, help="stop after this many seconds (> 0)"
    )
    sim.set_defaults(func=_cmd_p2os_sim)

    run = subparsers.add_parser(
        "run",
        help="drive a trained FACL policy on a robot or the emulator",
        description=(
            "Load a FACL model and drive it on a P2OS robot over PORT until the goal, a "
            "collision or --steps. The robot is stopped on exit, on errors and on SIGINT, "
            "SIGTERM, SIGHUP and SIGQUIT. Exit codes: "
            + "; ".join(f"{code} {what}" for code, what in RUN_EXIT_CODES.items())
        ),
    )
    run.add_argument("--model", required=True, type=Path, help="a FACL model (.npz)")
    run.add_argument(
        "--port",
        required=True,
        help="robot port: a device path (/dev/ttyUSB0) or socket://HOST:PORT",
    )
    run.add_argument(
        "--goal", type=float, nargs=2, metavar=("X", "Y"), help="goal (m) in the start frame"
    )
    run.add_argument(
        "--task",
        default=None,
        help="the behaviour you expect the model to have (an error if it has another)",
    )
    run.add_argument(
        "--version",
        type=int,
        default=None,
        help="the task version you expect the model to have (an error if it has another)",
    )
    run.add_argument(
        "--env-kwargs",
        type=json_object_arg,
        default=None,
        help="JSON of further P2OS env kwargs; task options must agree with the model's",
    )
    run.add_argument("--baud", type=int, default=DEFAULT_BAUD, help="serial speed (bits/s)")
    run.add_argument("--steps", type=int, default=600, help="step limit per episode")
    run.add_argument("--episodes", type=int, default=1, help="episodes to run")
    run.add_argument(
        "--robot-params",
        choices=sorted(ROBOT_PARAMS),
        default=None,
        help="force the conversion factors of this subclass",
    )
    run.add_argument(
        "--max-trans",
        type=float,
        default=pioneer.MAX_TRANS_VEL_MM_S,
        help="translation clamp (mm/s)",
    )
    run.add_argument(
        "--max-rot", type=float, default=pioneer.MAX_ROT_VEL_DEG_S, help="rotation clamp (deg/s)"
    )
    run.add_argument(
        "--stochastic", action="store_true", help="explore (default: deterministic policy)"
    )
    run.add_argument("--quiet", action="store_true", help="only print the summary")
    run.set_defaults(func=_cmd_run)


# ----------------------------------------------------------------------------- p2os-sim


def _sim_model(args: argparse.Namespace) -> Any:
    """The emulated robot of the arguments, or None after printing why it cannot be."""
    from facl_nav.envs.scenarios import ScenarioError
    from facl_nav.p2os.emulator import EmulatorArgumentError, Faults, RobotModel

    try:
        return RobotModel(
            args.scenario,
            start=tuple(args.start) if args.start else None,
            name=args.name,
            subclass=args.subclass,
            sonars_per_sip=args.sonars_per_sip,
            sonar_noise_std=args.sonar_noise,
            faults=Faults(
                drop_rate=args.drop_rate,
                corrupt_rate=args.corrupt_rate,
                split=args.split,
                left_open=args.left_open,
                no_config=args.no_config,
                seed=args.seed,
            ),
        )
    except EmulatorArgumentError as exc:
        option = SIM_OPTIONS.get(exc.parameter, exc.parameter)
        print(f"facl-nav p2os-sim: {option}: {exc}", file=sys.stderr)
    except ScenarioError as exc:
        print(f"facl-nav p2os-sim: --scenario: {exc}", file=sys.stderr)
    except ValueError as exc:
        print(f"facl-nav p2os-sim: {exc}", file=sys.stderr)
    return None


def _cmd_p2os_sim(args: argparse.Namespace) -> int:
    from facl_nav.p2os.emulator import P2OSEmulator

    model = _sim_model(args)
    if model is None:
        return 2
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(message)s")
    emu = P2OSEmulator(model)
    try:
        if args.pty:
            url = emu.open_pty()
            print(f"P2OS emulator on pseudo-terminal {url}", flush=True)
        else:
            host, port = args.listen or _host_port(DEFAULT_LISTEN)
            url = emu.listen(host, port)
            print(f"P2OS emulator listening on {url}", flush=True)
    except OSError as exc:
        print(f"facl-nav p2os-sim: cannot open the transport: {exc}", file=sys.stderr)
        emu.stop()
        return 1
    done = threading.Event()
    caught: list[int] = []

    def _stop(signum: int, frame: Any) -> None:
        caught.append(signum)  # only records: the main loop below ends the server
        done.set()

    previous = {s: signal.signal(s, _stop) for s in interrupts.SAFETY_SIGNALS}
    try:
        emu.start()
        _serve_until(emu, done, args.duration)
    finally:
        for s, h in previous.items():
            signal.signal(s, h)
        emu.stop()
    if emu.error is not None:
        print(
            f"facl-nav p2os-sim: the emulator failed while serving and stopped: "
            f"{type(emu.error).__name__}: {emu.error}",
            file=sys.stderr,
        )
        return 1
    why = f" ({interrupts.signal_name(caught[0])})" if caught else ""
    print(f"P2OS emulator stopped{why}", flush=True)
    return 0


def _serve_until(emu: Any, done: threading.Event, duration: float | None) -> None:
    """Return on a signal (``done``), after ``duration`` s, or when serving ended."""
    deadline = math.inf if duration is None else time.monotonic() + duration
    while not done.is_set() and not emu.finished.is_set():
        left = deadline - time.monotonic()
        if left <= 0:
            return
        done.wait(min(left, 0.05))


# ----------------------------------------------------------------------------- run


@dataclass
class _Run:
    """What a run did, for its final report."""

    code: int | None = None  # the code of a run that ended by itself
    env: Any = None
    error: BaseException | None = None
    summaries: list[dict[str, Any]] = field(default_factory=list)
    config: Any = None
    finished: bool = False


def _cmd_run(args: argparse.Namespace) -> int:
    """Drive the model; see :data:`RUN_EXIT_CODES` for the exit codes.

    Everything runs under :func:`interrupts.hold`: the first of SIGINT, SIGTERM, SIGHUP,
    SIGQUIT stops the robot from the handler and interrupts the run; every later one is only
    recorded. The report (and its code) comes from the link's stop report.
    """
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(message)s")
    if args.steps < 1 or args.episodes < 1:
        print("facl-nav run: --steps and --episodes must be >= 1", file=sys.stderr)
        return 2
    run = _Run()
    with interrupts.hold():
        try:
            try:
                run.code = _drive(args, run)
            finally:
                interrupts.mute()  # from here on, signals are only recorded
        except (KeyboardInterrupt, SystemExit):
            if interrupts.first_signal() is None:
                raise
        return _report(run)


def _drive(args: argparse.Namespace, run: _Run) -> int:
    """Load, check, make the env and run the episodes (the env is closed on the way out)."""
    import gymnasium as gym

    import facl_nav  # noqa: F401 - registers the env ids
    from facl_nav.agents.facl import FACL, FACLFileError
    from facl_nav.envs.task_config import TaskConfigError
    from facl_nav.p2os.link import P2OSError

    try:
        model = FACL.load(args.model)
    except FACLFileError as exc:
        print(f"facl-nav run: {exc}", file=sys.stderr)
        return 2
    config = run.config = model.task_config
    if config.uses_goal and args.goal is None:
        print(f"facl-nav run: the {config.name} model needs --goal X Y", file=sys.stderr)
        return 2
    kwargs: dict[str, Any] = dict(args.env_kwargs or {})
    for key in ("task_config", "port", "goal", "max_episode_steps"):
        if key in kwargs:
            print(f"facl-nav run: --env-kwargs may not set {key!r}", file=sys.stderr)
            return 2
    if args.task is not None:
        kwargs["task"] = args.task
    if args.version is not None:
        kwargs["version"] = args.version
    try:  # the model's task exactly; nothing connects before the first reset
        run.env = gym.make(
            "facl_nav/P2OS-v0",
            task_config=config,
            port=args.port,
            goal=tuple(args.goal) if args.goal else None,
            baud=args.baud,
            robot_params=args.robot_params,
            max_trans_mm_s=args.max_trans,
            max_rot_deg_s=args.max_rot,
            max_episode_steps=args.steps,
            **kwargs,
        )
    except (TaskConfigError, TypeError) as exc:
        print(f"facl-nav run: {args.model} learned the task {config.label}; {exc}", file=sys.stderr)
        return 2
    if not args.quiet:
        print(f"{model!r}: task {config.label}", flush=True)
    try:
        model.set_env(run.env)  # the same task config, checked once more
        for episode in range(args.episodes):
            run.summaries.append(_episode(run.env, model, episode, args))
        run.finished = True
    except (P2OSError, FACLFileError, ValueError) as exc:
        run.error = exc
        return 1
    except Exception as exc:  # noqa: BLE001 - a bug: still report what the robot got
        run.error = exc
        traceback.print_exc()
        return 1
    finally:
        run.env.close()
    return 0 if all(s["is_success"] for s in run.summaries) else 3


def _episode(env: Any, model: Any, episode: int, args: argparse.Namespace) -> dict[str, Any]:
    """Run one episode; returns its summary record."""
    obs, info = env.reset()
    total, steps = 0.0, 0
    terminated = truncated = False
    while not (terminated or truncated):
        action, _ = model.predict(obs, deterministic=not args.stochastic)
        obs, reward, terminated, truncated, info = env.step(action)
        total += float(reward)
        steps += 1
        if not args.quiet and (steps % 10 == 0 or terminated or truncated):
            x, y, th = info["pose"]
            print(
                f"episode {episode} step {steps}: pose ({x:.2f} m, {y:.2f} m, "
                f"{math.degrees(th):.0f} deg) distance {info['distance_to_goal']:.2f} m",
                flush=True,
            )
    return {
        "episode": episode,
        "steps": steps,
        "return": total,
        "is_success": bool(info["is_success"]),
        "collision": bool(info["collision"]),
        "distance_to_goal": float(info["distance_to_goal"]),
        "final_pose": [float(v) for v in info["pose"]],
    }


def _report(run: _Run) -> int:
    """Print what happened, the robot's stop above all; returns the exit code."""
    link = None
    if run.env is not None:
        run.env.close()  # idempotent: makes sure the stop ran (signals are muted here)
        link = getattr(run.env.unwrapped, "link", None)
    report = None if link is None else link.stop_report
    if link is None:
        stop, stop_failed = "nothing was sent to the robot", False
    elif report is None:  # the close did not complete: nothing vouches for the stop
        stop, stop_failed = "THE ROBOT MAY NOT HAVE STOPPED: the stop did not complete", True
    else:
        stop, stop_failed = report.describe(), report.status == "failed"
    signum = interrupts.first_signal()
    if signum is not None:
        names = [interrupts.signal_name(n) for n in interrupts.received()]
        more = f" ({len(names)} signals: {', '.join(names)})" if len(names) > 1 else ""
        print(
            f"facl-nav run: interrupted by {interrupts.signal_name(signum)}{more}; {stop}",
            file=sys.stderr,
            flush=True,
        )
        return STOP_FAILED_EXIT if stop_failed else interrupts.exit_code(signum)
    if run.error is not None:
        print(f"facl-nav run: {run.error}; {stop}", file=sys.stderr, flush=True)
        return STOP_FAILED_EXIT if stop_failed else 1
    if run.finished:
        summary = {"summary": run.summaries, "task_config": run.config.to_dict()}
        print(json.dumps(summary), flush=True)
        if report is not None and report.status in ("failed", "unconfirmed"):
            print(f"facl-nav run: {stop}", file=sys.stderr, flush=True)
    if stop_failed:
        return STOP_FAILED_EXIT
    return 1 if run.code is None else run.code
