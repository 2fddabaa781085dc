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
    assert not np.array_equal(a, world.read_sonar(np.random.default_rng(4)))
    # Near a wall (ranges 1.8-4.9 m), each corruption changes the clean reading as drawn.
    clean_world = World(get_scenario("open_field"))
    clean_world.set_pose(8.0, 5.0, 0.0)
    clean = clean_world.read_sonar()
    assert np.all(clean < 4.9)
    noisy = World(get_scenario("open_field"), sonar_noise_std=0.05)
    noisy.set_pose(8.0, 5.0, 0.0)
    got = noisy.read_sonar(np.random.default_rng(3))
    np.testing.assert_allclose(got, clean + np.random.default_rng(3).normal(0.0, 0.05, 8))
    assert np.all(got != clean) and np.all(np.abs(got - clean) < 0.25)
    assert np.array_equal(noisy.reading(np.random.default_rng(3)).sonar, got)
    dropping = World(get_scenario("open_field"), sonar_dropout=0.5)
    dropping.set_pose(8.0, 5.0, 0.0)
    dropped = np.random.default_rng(3).random(8) < 0.5
    assert 0 < dropped.sum() < 8  # some sonars drop out, not all
    got = dropping.read_sonar(np.random.default_rng(3))
    assert np.array_equal(got, np.where(dropped, 5.0, clean))  # no echo: the max range
    assert np.array_equal(dropping.reading(np.random.default_rng(3)).sonar, got)
    with pytest.raises(ValueError, match="sonar_dropout"):
        World(get_scenario("open_field"), sonar_dropout=1.5)


class _NewSpaceWorld:
    """The world as it was before spaces were recycled (issue 9): a new pymunk space, the
    map's segments added in order, then the robot; World.step's own velocity rule."""

    def __init__(self, scenario):
        import pymunk

        from facl_nav.envs.pioneer import MASS

        space = pymunk.Space()
        space.gravity = (0.0, 0.0)
        space.collision_slop = 0.001
        space.add(*(pymunk.Segment(space.static_body, (s[0], s[1]), (s[2], s[3]), 0.0)
                    for s in scenario.segments.tolist()))  # fmt: skip
        self.body = pymunk.Body(MASS, pymunk.moment_for_circle(MASS, 0.0, RADIUS))
        shape = pymunk.Circle(self.body, RADIUS)
        shape.friction = shape.elasticity = 0.0
        space.add(self.body, shape)
        self.space = space

    def set_pose(self, x, y, theta):
        b = self.body
        b.position, b.angle, b.velocity, b.angular_velocity = (x, y), theta, (0.0, 0.0), 0.0
        self.space.reindex_shapes_for_body(b)

    def step(self, v, w, dt):
        a = self.body.angle
        vx, vy = v * math.cos(a), v * math.sin(a)
        normals = []

        def collect(arbiter):
            n = arbiter.normal
            normals.append(-n if arbiter.shapes[0].body is not self.body else n)

        self.body.each_arbiter(collect)
        for n in normals:
            into = vx * n.x + vy * n.y
            if into > 0.0:
                vx, vy = vx - into * n.x, vy - into * n.y
        self.body.velocity, self.body.angular_velocity = (vx, vy), w
        self.space.step(dt)

    @property
    def pose(self):
        x, y = self.body.position
        a = self.body.angle
        return np.array([x, y, math.atan2(math.sin(a), math.cos(a))])


def test_a_world_in_a_recycled_space_moves_as_in_a_new_space_contacts_included():
    """Worlds take pymunk spaces left by earlier worlds; driving at random into walls and
    corners (contacts with two segments at once) gives the poses a new space gives."""
    from facl_nav.envs import world as world_module
    from facl_nav.envs.scenarios import random_cluttered

    rng = np.random.default_rng(3)
    recycled = contacts = 0
    for k in range(40):
        scenario = random_cluttered(rng)
        World(random_cluttered(np.random.default_rng(1000 + k)))  # leaves its space behind
        world, reference = World(scenario), _NewSpaceWorld(scenario)
        recycled += world._sim in world_module._POOL
        for w in (world, reference):
            w.set_pose(*scenario.start)
        for v, turn in np.random.default_rng(k).uniform(-1, 1, (200, 2)):
            world.step(0.35 * (v + 1), turn, 0.1)
            reference.step(0.35 * (v + 1), turn, 0.1)
            contacts += world.clearance() < 0.0
            assert np.array_equal(world.pose, reference.pose), k
    assert recycled == 40 and contacts > 100


def test_a_new_world_forgets_the_contacts_of_the_world_whose_space_it_takes():
    """The world that left its space behind ended pressed against a wall; the next world
    in that space moves as one in a new space (no push out of the old contact, no
    velocity taken off along its normal)."""
    from facl_nav.envs import world as world_module

    scenario = get_scenario("open_field")
    world = World(scenario)
    world.set_pose(9.6, 5.0, 0.0)
    for _ in range(6):
        world.step(0.35, 0.0, 0.1)
    assert world.clearance() < 0.0  # in contact with the wall at x = 10
    sim = world._sim
    del world
    again, reference = World(scenario), _NewSpaceWorld(scenario)
    assert again._sim is sim and sim in world_module._POOL
    for w in (again, reference):
        w.set_pose(5.0, 5.0, 0.0)
    for _ in range(3):
        again.step(0.35, 0.1, 0.1)
        reference.step(0.35, 0.1, 0.1)
        assert np.array_equal(again.pose, reference.pose)
    assert again.pose[0] > 5.1


def test_a_space_still_held_elsewhere_is_not_recycled():
    from facl_nav.envs import world as world_module

    old = World(get_scenario("cluttered"))
    kept_space, kept_body = old.space, old.body
    del old
    new = World(get_scenario("open_field"))
    assert new.space is not kept_space
    assert len(kept_space.shapes) == len(get_scenario("cluttered").segments) + 1
    assert kept_body.space is kept_space
    (held,) = [s for s in world_module._POOL if s.space is kept_space]
    assert not held.idle()  # its world is gone, but the space is still in use
    del kept_space, kept_body
    assert held.idle()


def test_a_robot_clear_of_the_map_holds_no_contact():
    """World.step reads pymunk's contacts only within CONTACT_TOLERANCE of the map: pymunk
    keeps none beyond it (the contacts of the last step's end, where the circle overlaps a
    segment), checked while driving at random into walls and corners."""
    from facl_nav.envs.scenarios import random_cluttered

    touching = clear = 0
    for k in range(10):
        scenario = random_cluttered(np.random.default_rng(k))
        world = World(scenario)
        world.set_pose(*scenario.start)
        for v, turn in np.random.default_rng(k).uniform(-1, 1, (200, 2)):
            world.step(0.35 * (v + 1), turn, 0.1)
            arbiters = []
            world.body.each_arbiter(arbiters.append)
            if world.clearance() > CONTACT_TOLERANCE:
                clear += 1
                assert arbiters == [], k
            else:
                touching += bool(arbiters)
    assert touching > 50 and clear > 500
