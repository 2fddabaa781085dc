"""Physics: the robot follows commands in free space and is stopped by walls."""

import copy
import math
import pickle

import numpy as np
import pytest

from facl_nav.envs.pioneer import RADIUS
from facl_nav.envs.scenarios import get_scenario
from facl_nav.envs.world import CONTACT_TOLERANCE, World


def test_follows_commands_in_free_space():
    world = World(get_scenario("open_field"))
    world.set_pose(2.0, 2.0, 0.0)
    for _ in range(10):
        world.step(0.35, 0.0, 0.1)
    assert world.pose == pytest.approx([2.35, 2.0, 0.0], abs=1e-6)
    world.set_pose(5.0, 5.0, 0.0)
    for _ in range(10):
        world.step(0.0, math.radians(20), 0.1)
    x, y, theta = world.pose
    assert (x, y) == pytest.approx((5.0, 5.0), abs=1e-6)
    assert theta == pytest.approx(math.radians(20), abs=1e-6)


@pytest.mark.parametrize("speed", [0.35, 0.75])
def test_robot_stops_at_a_wall_and_never_passes(speed):
    world = World(get_scenario("open_field"))
    world.set_pose(8.0, 5.0, 0.0)
    xs = []
    for _ in range(100):
        world.step(speed, 0.0, 0.1)
        xs.append(world.pose[0])
    # At most one step's travel of overlap on first contact, then the contact slop.
    assert max(xs) <= 10.0 - RADIUS + speed * 0.1
    assert max(xs[-50:]) <= 10.0 - RADIUS + 0.002
    assert xs[-1] == pytest.approx(10.0 - RADIUS, abs=0.003)
    assert world.in_collision()
    assert world.reading().collision


def test_robot_stops_at_an_obstacle_corner():
    scenario = get_scenario(
        {"bounds": [0, 0, 10, 10], "obstacles": [[[5, 4], [6, 4], [6, 6], [5, 6]]]}
    )
    world = World(scenario)
    world.set_pose(3.0, 4.1, 0.0)
    for _ in range(60):
        world.step(0.5, 0.0, 0.1)
    assert scenario.inside_obstacle(*world.pose[:2]) is None
    assert world.clearance() >= -0.002
    assert world.clearance() <= CONTACT_TOLERANCE


def test_no_collision_in_free_space():
    world = World(get_scenario("open_field"))
    world.set_pose(5.0, 5.0, 1.0)
    assert not world.in_collision()


def test_pickle_and_deepcopy_continue_identically():
    world = World(get_scenario("cluttered"))
    world.set_pose(1.0, 1.0, 0.7)
    for _ in range(20):
        world.step(0.3, 0.2, 0.1)
    clones = [pickle.loads(pickle.dumps(world)), copy.deepcopy(world)]
    for _ in range(50):
        for w in [world, *clones]:
            w.step(0.35, -0.1, 0.1)
    for clone in clones:
        assert np.array_equal(clone.pose, world.pose)
        assert np.array_equal(clone.read_sonar(), world.read_sonar())


def test_noise_and_dropout_need_and_use_the_generator():
    world = World(get_scenario("open_field"), sonar_noise_std=0.05, sonar_dropout=0.5)
    world.set_pose(5.0, 5.0, 0.0)
    with pytest.raises(ValueError, match="random generator"):
        world.read_sonar()
    a = world.read_sonar(np.random.default_rng(3))
    b = world.read_sonar(np.random.default_rng(3))
    assert np.array_equal(a, b)
    assert np.all((a >= 0.1) & (a <= 5.0))
    with pytest.raises(ValueError, match="sonar_dropout"):
        World(get_scenario("open_field"), sonar_dropout=1.5)
