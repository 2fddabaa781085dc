"""Indoor floors: the plan, the walls and doors, furniture, start and goal, the env id."""

import math
import pickle
import re
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env

import facl_nav  # noqa: F401  (registers the ids)
from facl_nav.envs import indoor
from facl_nav.envs.checks import OptionError
from facl_nav.envs.pioneer import RADIUS
from facl_nav.envs.scenarios import START_CLEARANCE, from_dict

INDOOR = "facl_nav/IndoorNavigation-v1"
SEEDS = range(40)


def _floor(seed, **options):
    rng = np.random.default_rng(seed)
    opts = indoor.check_floor_options(options)
    u = indoor._Uniforms(rng)
    plan = indoor.floor_plan(rng, opts, u)
    return plan, indoor._wall_rectangles(plan), indoor._furniture(plan, rng, u, opts["furniture"])


def test_the_same_seed_gives_the_same_floor_and_another_seed_another():
    a, b, c = (indoor.random_floor(np.random.default_rng(s)) for s in (3, 3, 4))
    assert a.bounds == b.bounds and a.start == b.start and a.goal == b.goal
    assert all(np.array_equal(p, q) for p, q in zip(a.obstacles, b.obstacles, strict=True))
    assert (a.bounds, a.start) != (c.bounds, c.start)


@pytest.mark.parametrize("seed", SEEDS)
def test_every_floor_is_a_valid_map_with_a_reachable_goal_in_another_space(seed):
    rng = np.random.default_rng(seed)
    scenario = indoor.random_floor(rng)
    xmin, ymin, xmax, ymax = scenario.bounds
    for side in (xmax - xmin, ymax - ymin):
        assert 10 <= side <= 20 and side % indoor.CELL_M == 0
    # The plain data passes every check of a user's scenario, the path search included.
    again = from_dict(scenario.to_dict())
    assert again.grid.connected(scenario.start[:2], scenario.goal)
    assert scenario.clearance(*scenario.start[:2]) > START_CLEARANCE
    assert math.dist(scenario.start[:2], scenario.goal) >= indoor.FLOOR_DEFAULTS["min_start_goal"]


def _spaces_of_start_and_goal(seed, **options):
    rng = np.random.default_rng(seed)
    state = rng.bit_generator.state
    scenario = indoor.random_floor(rng, **options)
    rng.bit_generator.state = state  # replay the floor's plan (its first draws)
    plan = indoor.floor_plan(rng, indoor.check_floor_options(options), indoor._Uniforms(rng))
    return plan.space_of(*scenario.start[:2]), plan.space_of(*scenario.goal)


def test_start_and_goal_are_in_different_spaces_unless_asked_otherwise():
    for seed in range(20):
        start, goal = _spaces_of_start_and_goal(seed)
        assert start != goal
    lifted = [_spaces_of_start_and_goal(s, different_rooms=False) for s in range(40)]
    assert any(start == goal for start, goal in lifted)


@pytest.mark.parametrize("seed", range(15))
def test_spaces_rooms_and_corridors_follow_the_generator(seed):
    plan, _, _ = _floor(seed)
    space = np.array(plan.space)
    assert space.min() >= 0  # every cell is corridor or room
    corridor = space == 0
    target = round(indoor.FLOOR_DEFAULTS["corridor_fraction"] * space.size)
    assert corridor.sum() == target
    from scipy import ndimage

    assert ndimage.label(corridor)[1] == 1  # one connected corridor network (4-connected)
    for room in range(1, plan.rooms + 1):
        rows, cols = np.nonzero(space == room)
        assert rows.size == (np.ptp(rows) + 1) * (np.ptp(cols) + 1)  # a rectangle
        assert np.ptp(rows) < indoor.MAX_ROOM_CELLS and np.ptp(cols) < indoor.MAX_ROOM_CELLS


@pytest.mark.parametrize("seed", range(15))
def test_doors_have_the_drawn_width_and_join_every_space(seed):
    low, high = 0.9, 1.1
    plan, walls, furniture = _floor(seed, min_door_width=low, max_door_width=high)
    scenario = from_dict({"bounds": [0, 0, plan.nx * 2, plan.ny * 2],
                          "obstacles": [w.tolist() for w in walls + furniture]})  # fmt: skip
    labels = scenario.grid.labels
    regions = set()
    for (orientation, i, j), (offset, width) in plan.doors.items():
        assert low <= width <= high
        assert offset >= indoor.WALL_THICKNESS_M / 2 + indoor.DOOR_END_MARGIN_M - 1e-12
        along = j * 2 + offset + width / 2 if orientation == 0 else i * 2 + offset + width / 2
        centre = (i * 2, along) if orientation == 0 else (along, j * 2)
        # the clear width across the gap, measured with the sonar's geometry
        gap = scenario.clearance(*centre)
        assert gap == pytest.approx(width / 2, abs=1e-9)
        cell = scenario.grid.nearest_free(centre)
        assert cell is not None and scenario.grid.free[cell]  # the robot fits through
        regions.add(int(labels[cell]))
    assert len(regions) == 1  # every door (so every space) in one free region
    assert len(plan.doors) >= plan.rooms  # a spanning tree at least


@pytest.mark.parametrize("seed", range(10))
def test_furniture_stays_in_rooms_clear_of_doors_and_of_each_other(seed):
    plan, _, furniture = _floor(seed, furniture=1.5)
    assert furniture  # 1.5 pieces a room cell: there is furniture
    doors = indoor._door_centres(plan)
    space = np.array(plan.space)
    for box in furniture:
        (x0, y0), (x1, y1) = box.min(axis=0), box.max(axis=0)
        cells = {
            plan.space_of(x, y) for x in (x0 + 1e-6, x1 - 1e-6) for y in (y0 + 1e-6, y1 - 1e-6)
        }
        assert len(cells) == 1 and cells.pop() > 0  # inside one room
        for x, y in doors:
            dx, dy = min(max(x, x0), x1) - x, min(max(y, y0), y1) - y
            assert math.hypot(dx, dy) >= indoor.DOOR_KEEPOUT_M
    for a in range(len(furniture)):
        for b in range(a + 1, len(furniture)):
            p, q = furniture[a], furniture[b]
            gap = max(q[:, 0].min() - p[:, 0].max(), p[:, 0].min() - q[:, 0].max(),
                      q[:, 1].min() - p[:, 1].max(), p[:, 1].min() - q[:, 1].max())  # fmt: skip
            assert gap >= indoor.FURNITURE_GAP_M
    assert space.max() == plan.rooms
    assert _floor(seed, furniture=0)[2] == []


@pytest.mark.parametrize(
    "options, message",
    [
        ({"size": 10}, "unknown map_options ['size']"),
        ({"min_size": 4}, "min_size"),
        ({"max_size": 25}, "max_size"),
        ({"min_size": 14, "max_size": 12}, "at least min_size"),
        ({"min_size": 10.5, "max_size": 11.5}, "no whole number of 2 m cells"),
        ({"min_door_width": 0.5}, "min_door_width"),
        ({"max_door_width": 1.9}, "max_door_width"),
        ({"min_door_width": 1.2, "max_door_width": 1.0}, "at least min_door_width"),
        ({"furniture": -1}, "furniture"),
        ({"furniture": float("nan")}, "furniture"),
        ({"corridor_fraction": 1.0}, "corridor_fraction"),
        ({"extra_door_prob": 2}, "extra_door_prob"),
        ({"different_rooms": "yes"}, "different_rooms'] must be True or False"),
        ({"max_tries": 0}, "max_tries"),
        ("big", "must be a dict"),
    ],
)
def test_bad_floor_options_name_the_option_and_what_is_allowed(options, message):
    with pytest.raises(OptionError, match=re.escape(message)):
        gym.make(INDOOR, map_options=options)


def test_the_env_id_is_the_fused_v1_task_on_floors_with_its_time_limit():
    env = gym.make(INDOOR)
    assert env.spec.max_episode_steps == 2500
    u = env.unwrapped
    assert u.task.name == "fused" and u.task_config.version == 1
    assert u.map_family == "indoor" and u.random_maps
    fused = gym.make("facl_nav/FusedNavigation-v1")
    assert u.task_config == fused.unwrapped.task_config
    env.reset(seed=5)
    first = u.scenario
    env.reset(seed=6)
    assert (
        u.scenario.name == "indoor"
        and u.scenario.bounds != first.bounds
        or any(not np.array_equal(p, q) for p, q in zip(first.obstacles, u.scenario.obstacles))
    )


def test_the_env_passes_the_gymnasium_and_sb3_checkers_and_pickles():
    sb3_checker = pytest.importorskip("stable_baselines3.common.env_checker")
    envs = [gym.make(INDOOR).unwrapped for _ in range(2)]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        gym_check_env(envs[0], skip_render_check=True)
        sb3_checker.check_env(envs[1], warn=True)
    env = gym.make(INDOOR)
    env.reset(seed=2)
    for _ in range(5):
        env.step(np.array([0.3], dtype=np.float32))
    clone = pickle.loads(pickle.dumps(env))
    a = env.step(np.array([-0.5], dtype=np.float32))
    b = clone.step(np.array([-0.5], dtype=np.float32))
    assert np.array_equal(a[0], b[0]) and a[1] == b[1]


def test_a_fused_env_takes_an_indoor_floor_for_one_episode():
    env = gym.make("facl_nav/FusedNavigation-v1")
    env.reset(seed=0, options={"scenario": "indoor"})
    assert env.unwrapped.scenario.name == "indoor"
    env.reset(seed=0)
    assert env.unwrapped.scenario.name == "random"


def test_straight_on_the_frontal_law_halts_the_robot_before_an_indoor_wall():
    env = gym.make(INDOOR, map_options={"furniture": 0})
    env.reset(seed=1)
    for _ in range(2500):
        _, _, terminated, truncated, info = env.step(np.array([0.0], dtype=np.float32))
        if terminated or truncated:
            break
    # Straight on under the frontal law: the robot slows to a halt before the wall.
    assert not info["collision"]
    assert min(info["sonar"][2:6]) >= 0.2
    assert env.unwrapped.scenario.clearance(*info["pose"][:2]) >= RADIUS - 0.01
