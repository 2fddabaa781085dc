"""The P2OS env against the emulator: same task code as the sim, commands, pacing, safety."""

from __future__ import annotations

import math
import time
from collections.abc import Iterator

import gymnasium as gym
import numpy as np
import pytest

import facl_nav  # noqa: F401 - registers the env ids
from facl_nav.envs import pioneer
from facl_nav.envs.tasks import Command, Reading, make_task
from facl_nav.p2os.emulator import P2OSEmulator, RobotModel

pytestmark = pytest.mark.timeout(60)
STOP_SEQUENCE = [("STOP", None), ("VEL", 0), ("RVEL", 0), ("ENABLE", 0), ("CLOSE", None)]


@pytest.fixture
def emulator(request: pytest.FixtureRequest) -> Iterator[P2OSEmulator]:
    start = getattr(request, "param", (5.0, 5.0, 0.0))
    emu = P2OSEmulator(RobotModel("open_field", start=start, sonars_per_sip=8))
    emu.listen("127.0.0.1", 0)
    with emu:
        yield emu


def commands(emu: P2OSEmulator) -> list[tuple[str, object]]:
    return [c for c in emu.model.commands() if c[0] != "PULSE"]


def wait_for_tail(emu: P2OSEmulator, tail: list[tuple[str, object]]) -> list[tuple[str, object]]:
    """The emulator's command log once it ends with ``tail`` (or after 2 s)."""
    deadline = time.monotonic() + 2.0
    while commands(emu)[-len(tail) :] != tail and time.monotonic() < deadline:
        time.sleep(0.01)
    return commands(emu)


def test_same_info_keys_and_task_code_as_the_simulated_env(emulator: P2OSEmulator) -> None:
    env = gym.make("facl_nav/P2OS-v0", task="fused", port=emulator.url, goal=(2.0, 1.0))
    sim = gym.make("facl_nav/FusedNavigation-v0")
    try:
        assert env.observation_space == sim.observation_space
        assert env.action_space == sim.action_space
        obs, info = env.reset(seed=0)
        _, sim_info = sim.reset(seed=0)
        assert set(info) == set(sim_info)
        assert np.allclose(info["pose"], 0.0) and env.observation_space.contains(obs)
        # Replay the same readings through a fresh task: the same observations and rewards.
        twin = make_task("fused")
        goal = np.array([2.0, 1.0])
        reading = Reading(info["sonar"], info["pose"], info["collision"])
        assert np.array_equal(twin.reset(reading, goal), obs)
        for k in range(5):
            action = np.array([0.5 if k % 2 else -0.5], dtype=np.float32)
            obs, reward, terminated, truncated, info = env.step(action)
            command = Command(*info["command"])
            expected = twin.step(Reading(info["sonar"], info["pose"], info["collision"]), command)
            assert np.array_equal(expected.observation, obs)
            assert expected.reward == reward and expected.reward_terms == info["reward_terms"]
            assert not truncated and set(info) == set(sim_info)
    finally:
        env.close()
        sim.close()


def test_actions_become_vel_and_rvel_paced_to_the_sip_cycle(emulator: P2OSEmulator) -> None:
    env = gym.make("facl_nav/P2OS-v0", task="goal_seeking", port=emulator.url, goal=(3.0, 0.0))
    try:
        env.reset()
        link = env.unwrapped.link
        last = link.latest()
        for _ in range(10):
            sent_at = time.monotonic()
            _, _, _, _, info = env.step(np.array([0.5, 1.0], dtype=np.float32))
            # each step waited for a SIP that came after its command, a new one (not the
            # last step's) and at least half a SIP cycle newer: the step is the SIP cycle
            state = env.unwrapped._state
            assert state.seq > last.seq and state.stamp > sent_at
            assert state.stamp - last.stamp >= 0.5 * pioneer.CONTROL_PERIOD
            last = state
        assert info["command"] == (10.0, 350.0)
        assert ("VEL", 350) in commands(emulator) and ("RVEL", 10) in commands(emulator)
        x, y, th = info["pose"]
        assert x > 0.05 and th > 0.05  # moved forward, turning left (+ is CCW)
    finally:
        env.close()


def test_discrete_actions_and_clamping(emulator: P2OSEmulator) -> None:
    env = gym.make(
        "facl_nav/P2OS-v0",
        task="goal_seeking",
        port=emulator.url,
        goal=(3.0, 0.0),
        action_type="discrete",
        max_trans_mm_s=100.0,
    )
    try:
        env.reset()
        _, _, _, _, info = env.step(20)  # +20 deg/s, 350 mm/s, clamped to 100 mm/s
        assert info["command"] == (20.0, 100.0)
        assert ("VEL", 100) in commands(emulator) and ("RVEL", 20) in commands(emulator)
    finally:
        env.close()


def test_reset_zeroes_the_odometry_frame(emulator: P2OSEmulator) -> None:
    env = gym.make("facl_nav/P2OS-v0", task="goal_seeking", port=emulator.url, goal=(1.0, 0.0))
    try:
        env.reset()
        for _ in range(8):
            env.step(np.array([1.0, 1.0], dtype=np.float32))
        obs, info = env.reset(options={"goal": (0.0, 1.0)})
        assert np.allclose(info["pose"], 0.0, atol=0.02)
        assert obs[0] == pytest.approx(math.pi / 2, abs=0.05)  # goal on the left
        assert obs[1] == pytest.approx(1.0, abs=0.02)
        assert ("SETO", None) in commands(emulator)
    finally:
        env.close()


@pytest.mark.parametrize("emulator", [(0.4, 5.0, math.pi)], indirect=True)
def test_bumper_or_stall_is_a_collision_and_halts(emulator: P2OSEmulator) -> None:
    env = gym.make("facl_nav/P2OS-v0", task="goal_seeking", port=emulator.url, goal=(5.0, 0.0))
    try:
        env.reset()
        for _ in range(40):
            _, _, terminated, _, info = env.step(np.array([0.0, 1.0], dtype=np.float32))
            if terminated:
                break
        assert terminated and info["collision"] and not info["is_success"]
        halt = [("STOP", None), ("VEL", 0), ("RVEL", 0)]
        assert wait_for_tail(emulator, halt)[-3:] == halt
    finally:
        env.close()


def test_exception_mid_episode_stops_disables_and_closes(emulator: P2OSEmulator) -> None:
    env = gym.make("facl_nav/P2OS-v0", task="goal_seeking", port=emulator.url, goal=(3.0, 0.0))
    env.reset()
    for _ in range(3):
        env.step(np.array([0.0, 1.0], dtype=np.float32))
    with pytest.raises(ValueError, match="finite"):
        env.step(np.array([np.nan, 1.0], dtype=np.float32))
    assert wait_for_tail(emulator, STOP_SEQUENCE)[-5:] == STOP_SEQUENCE
    assert not emulator.model.is_open and emulator.model.setpoint == (0.0, 0.0)
    env.close()
    env.close()  # twice is harmless
    assert commands(emulator)[-5:] == STOP_SEQUENCE


def test_bad_arguments_are_clear(emulator: P2OSEmulator) -> None:
    with pytest.raises(ValueError, match="port is required"):
        gym.make("facl_nav/P2OS-v0", task="goal_seeking", goal=(1, 1))
    with pytest.raises(ValueError, match="goal must be two numbers"):
        gym.make("facl_nav/P2OS-v0", task="goal_seeking", port=emulator.url, goal=(1, 2, 3))
    with pytest.raises(ValueError, match="allowed"):
        gym.make("facl_nav/P2OS-v0", task="dance", port=emulator.url)
    env = gym.make("facl_nav/P2OS-v0", task="goal_seeking", port=emulator.url)
    with pytest.raises(ValueError, match="needs a goal"):
        env.reset()
    env.close()
    assert emulator.connections == 0  # nothing connected for invalid input
    avoid = gym.make("facl_nav/P2OS-v0", task="obstacle_avoidance", port=emulator.url)
    try:
        obs, info = avoid.reset()  # no goal needed
        assert obs.shape == (4,) and math.isnan(info["distance_to_goal"])
    finally:
        avoid.close()
