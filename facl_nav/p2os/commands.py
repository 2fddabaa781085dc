"""The ``facl-nav p2os-sim`` and ``facl-nav run`` commands.

``p2os-sim`` serves the P2OS emulator (a pymunk-backed P2-DX) on a TCP port or a
pseudo-terminal, until Ctrl-C / SIGTERM or ``--duration`` seconds. ``run`` drives a trained
FACL policy on a robot (a device path) or on the emulator (``socket://host:port``), in the
task the model learned: the P2OS env is made from the model's saved task settings
(:attr:`facl_nav.agents.facl.FACL.task_config`: behaviour, version, observation layout,
reward options). ``--task``, ``--version`` and the task options in ``--env-kwargs`` only
check it: one that differs from the model's is an error, before anything connects.
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import signal
import sys
import threading
from pathlib import Path
from typing import Any

from facl_nav.agents.commands import json_object_arg
from facl_nav.envs import pioneer
from facl_nav.p2os.params import ROBOT_PARAMS
from facl_nav.p2os.protocol import DEFAULT_BAUD

#: Where MobileSim, and by default this emulator, listen.
DEFAULT_LISTEN = "127.0.0.1:8101"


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
    value = float(text)
    if not 0.0 <= value <= 1.0:
        raise argparse.ArgumentTypeError(f"a rate is in [0, 1], got {text}")
    return value


def _scenario_arg(text: str) -> str | dict[str, Any]:
    path = Path(text)
    if text.endswith(".json") and path.exists():
        return json.loads(path.read_text())
    return text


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
    sim.add_argument("--sonar-noise", type=float, default=0.0, help="sonar noise std (m)")
    sim.add_argument("--drop-rate", type=_rate, default=0.0, help="fault: SIPs dropped")
    sim.add_argument("--corrupt-rate", type=_rate, default=0.0, help="fault: SIPs corrupted")
    sim.add_argument("--split", action="store_true", help="fault: packets split in fragments")
    sim.add_argument("--left-open", action="store_true", help="fault: start already open")
    sim.add_argument("--no-config", action="store_true", help="fault: never answer CONFIG")
    sim.add_argument("--seed", type=int, default=None, help="seed of faults and noise")
    sim.add_argument("--duration", type=float, default=None, help="stop after this many seconds")
    sim.set_defaults(func=_cmd_p2os_sim)

    run = subparsers.add_parser(
        "run",
        help="drive a trained FACL policy on a robot or the emulator",
        description=(
            "Load a FACL model and drive it on a P2OS robot over PORT until the goal, a "
            "collision or --steps. The robot is stopped on exit, on errors and on Ctrl-C."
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


def _cmd_p2os_sim(args: argparse.Namespace) -> int:
    from facl_nav.envs.scenarios import ScenarioError
    from facl_nav.p2os.emulator import Faults, P2OSEmulator, RobotModel

    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(message)s")
    try:
        model = RobotModel(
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
    except (ValueError, ScenarioError) as exc:
        print(f"facl-nav p2os-sim: {exc}", file=sys.stderr)
        return 2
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

    def _stop(signum: int, frame: Any) -> None:
        done.set()

    previous = {s: signal.signal(s, _stop) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        emu.start()
        done.wait(args.duration)
    finally:
        for s, h in previous.items():
            signal.signal(s, h)
        emu.stop()
    print("P2OS emulator stopped", flush=True)
    return 0


# ----------------------------------------------------------------------------- run


def _cmd_run(args: argparse.Namespace) -> int:
    import gymnasium as gym

    import facl_nav  # noqa: F401 - registers the env ids
    from facl_nav.agents.facl import FACL, FACLFileError
    from facl_nav.envs.task_config import TaskConfigError
    from facl_nav.p2os.link import P2OSError

    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(message)s")
    if args.steps < 1 or args.episodes < 1:
        print("facl-nav run: --steps and --episodes must be >= 1", file=sys.stderr)
        return 2
    try:
        model = FACL.load(args.model)
    except FACLFileError as exc:
        print(f"facl-nav run: {exc}", file=sys.stderr)
        return 2
    config = model.task_config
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
        env = gym.make(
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
    summaries: list[dict[str, Any]] = []
    try:
        model.set_env(env)  # the same task config, checked once more
        for episode in range(args.episodes):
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
            summaries.append(
                {
                    "episode": episode,
                    "steps": steps,
                    "return": total,
                    "is_success": bool(info["is_success"]),
                    "collision": bool(info["collision"]),
                    "distance_to_goal": float(info["distance_to_goal"]),
                    "final_pose": [float(v) for v in info["pose"]],
                }
            )
    except KeyboardInterrupt:
        print("facl-nav run: interrupted; the robot was stopped", file=sys.stderr)
        return 130
    except (P2OSError, FACLFileError, ValueError) as exc:
        print(f"facl-nav run: {exc} (the robot was stopped)", file=sys.stderr)
        return 1
    finally:
        env.close()
    print(json.dumps({"summary": summaries, "task_config": config.to_dict()}), flush=True)
    return 0 if all(s["is_success"] for s in summaries) else 3
