"""Generated indoor buildings: every kind loads, start and goal are clear and in different rooms, seeds repeat."""

from __future__ import annotations

import math
import tomllib

import numpy as np
import pytest

from kat_ompl.errors import OptionsError
from kat_ompl.world.buildings import (
    BUILDING_KINDS,
    MIN_CLEARANCE,
    ROBOT_BOX,
    building_scene,
    describe_kind,
    generate_building,
    write_building,
)
from kat_ompl.world.collision import CollisionChecker
from kat_ompl.world.geometry import RobotGeometry, quaternion_from_rpy_deg
from kat_ompl.world.obstacles import MeshObstacle, WallObstacle
from kat_ompl.world.scene import Scene, load_scene

from .conftest import CountingCondition

LEVEL = (1.0, 0.0, 0.0, 0.0)
REQUIRED = (
    "two_rooms_door",
    "corridor_rooms",
    "l_corridor",
    "office_cubicles",
    "furnished_home",
    "stairwell_shaft",
    "half_open_door",
    "inclined_window",
    "clutter_room",
    "warehouse_shelves",
    "door_and_window",
    "three_rooms_chain",
    "mesh_room",
    "closed_mesh_furniture",
)
SEEDS = (0, 1, 2)
ITERATIONS = 20_000
"""RRTConnect's iterations (polls of its termination condition) for the solving tests: a bound on work, so
the answer is the same on a loaded machine."""


def segment_collides(scene: Scene, a: np.ndarray, b: np.ndarray, step: float = 0.01) -> bool:
    checker = scene.collision_checker()
    n = math.ceil(float(np.linalg.norm(b - a)) / step)
    return any(checker.in_collision(a + (b - a) * k / n, LEVEL) for k in range(n + 1))


def test_the_kinds_are_listed_and_described() -> None:
    assert set(REQUIRED) <= set(BUILDING_KINDS) and len(BUILDING_KINDS) >= 12
    for kind in BUILDING_KINDS:
        assert describe_kind(kind) and "\n" not in describe_kind(kind)
    with pytest.raises(OptionsError, match="building kind: expected one of two_rooms_door, .* got 'igloo'"):
        generate_building("igloo")
    with pytest.raises(OptionsError, match="building seed: expected an integer >= 0, got -1"):
        generate_building("two_rooms_door", -1)


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("kind", BUILDING_KINDS)
def test_every_kind_loads_with_clear_start_and_goal_in_different_rooms(kind: str, seed: int, tmp_path) -> None:
    building = generate_building(kind, seed)
    path = write_building(kind, seed, tmp_path)
    assert path == tmp_path / f"{kind}.toml" and path.read_text() == building.text
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([path.name, *building.meshes])
    scene = load_scene(path)
    assert scene.name == kind
    np.testing.assert_array_equal(scene.robot.box_size, ROBOT_BOX)
    checker = scene.collision_checker()
    for pose, room in ((scene.start, building.start_room), (scene.goal, building.goal_room)):
        np.testing.assert_array_equal(pose.quaternion, LEVEL)
        assert checker.clearance(pose.position, pose.quaternion) >= MIN_CLEARANCE
        assert building.room(room).contains(pose.position)
    start_room, goal_room = building.room(building.start_room), building.room(building.goal_room)
    assert start_room != goal_room
    assert np.any(np.array(start_room.high) <= goal_room.low) or np.any(np.array(goal_room.high) <= start_room.low)
    assert segment_collides(scene, scene.start.position, scene.goal.position)
    # the bounds are the building's outer box in x and y, and lie within its floor and ceiling in z
    low, high = scene.mesh().bounds
    np.testing.assert_allclose(scene.bounds_low[:2], low[:2], atol=1e-5)  # mesh files are float32
    np.testing.assert_allclose(scene.bounds_high[:2], high[:2], atol=1e-5)
    assert low[2] <= scene.bounds_low[2] + 1e-5 and scene.bounds_high[2] <= high[2] + 1e-5
    for room in building.rooms:  # floor to ceiling
        assert 2.6 <= room.high[2] - room.low[2] <= 3.0, room


@pytest.mark.parametrize("kind", BUILDING_KINDS)
def test_doors_are_wide_high_and_open(kind: str) -> None:
    building = generate_building(kind, 1)
    scene = building.scene()
    for low, high in building.doors:
        size = np.subtract(high, low)
        along, across = (size[1], size[0]) if size[0] < size[1] else (size[0], size[1])
        assert along >= 0.9 and size[2] >= 2.0 and 0.1 - 1e-9 <= across <= 0.2, (low, high)
        # a box just inside the opening touches nothing, one moved 1 cm up or along the wall touches the wall
        inside = CollisionChecker(scene.obstacles, RobotGeometry(box_size=size - 0.004))
        centre = (np.array(low) + np.array(high)) / 2
        assert not inside.in_collision(centre, LEVEL), (kind, low, high)
        assert inside.in_collision(centre + [0.0, 0.0, 0.01], LEVEL)
        assert inside.in_collision(centre + ([0.0, 0.01, 0.0] if along == size[1] else [0.01, 0.0, 0.0]), LEVEL)
    if kind in ("inclined_window", "office_cubicles"):  # a window, cubicles open to their aisles: no doors
        assert not building.doors
    else:
        assert len(building.doors) == 3 if kind == "mesh_room" else building.doors


@pytest.mark.parametrize("kind", BUILDING_KINDS)
def test_same_seed_same_text_other_seed_other_text(kind: str) -> None:
    a, b, c = generate_building(kind, 7), generate_building(kind, 7), generate_building(kind, 8)
    assert a.text == b.text and a.meshes == b.meshes
    assert a.text != c.text
    assert building_scene(kind, 7) == a.text
    tomllib.loads(a.text)  # plain TOML, whatever the kind


def test_building_scene_loads_in_memory_for_box_kinds() -> None:
    text = building_scene("two_rooms_door", 3)
    scene = Scene.from_dict(tomllib.loads(text))
    assert len(scene.obstacles) == len(generate_building("two_rooms_door", 3).scene().obstacles)


def test_mesh_kinds_write_an_open_and_closed_meshes(tmp_path) -> None:
    walls = load_scene(write_building("mesh_room", 2, tmp_path))
    assert [type(ob) for ob in walls.obstacles] == [MeshObstacle]
    assert not walls.obstacles[0].is_solid  # an open surface: floor, ceiling and walls without their hidden faces
    furnished = load_scene(write_building("closed_mesh_furniture", 2, tmp_path))
    meshes = [ob for ob in furnished.obstacles if isinstance(ob, MeshObstacle)]
    assert len(meshes) == 2 and all(ob.is_solid for ob in meshes)
    assert all(ob.mesh().is_volume for ob in meshes)


def test_inclined_window_is_the_only_way_and_a_rolled_robot_fits() -> None:
    scene = generate_building("inclined_window", 4).scene()
    (window,) = scene.windows
    assert 35 <= abs(window.angle_deg) <= 45 and (window.width, window.height) == (0.70, 0.25)
    assert len([ob for ob in scene.obstacles if isinstance(ob, WallObstacle)]) == 1
    assert not generate_building("inclined_window", 4).doors
    checker = scene.collision_checker()
    rolled = quaternion_from_rpy_deg(window.angle_deg, 0.0, 0.0)
    assert checker.clearance(window.center, rolled) > 0.05
    assert checker.in_collision(window.center, LEVEL)


def test_half_open_door_leaf_is_turned() -> None:
    text = building_scene("half_open_door", 5)
    leaves = [ob for ob in tomllib.loads(text)["obstacles"] if "rpy_deg" in ob]
    assert len(leaves) == 1 and 45 <= abs(leaves[0]["rpy_deg"][2]) <= 55


def test_stairwell_goes_upstairs() -> None:
    building = generate_building("stairwell_shaft", 6)
    scene = building.scene()
    up = building.room("upstairs room")
    assert scene.start.position[2] < 2.0 and scene.goal.position[2] > up.low[2] + 0.5
    assert scene.bounds_high[2] > 5.2


@pytest.mark.parametrize("seed", (0, 1))
def test_rrtconnect_finds_a_way_through_the_door(seed: int) -> None:
    from ompl import geometric as og

    from kat_ompl.setup import geometric_setup

    ss = geometric_setup(generate_building("two_rooms_door", seed).scene())
    ss.setPlanner(og.RRTConnect(ss.getSpaceInformation()))
    assert ss.solve(CountingCondition(fire_at=ITERATIONS).condition()) and ss.haveExactSolutionPath()
    assert ss.getSolutionPath().check()


@pytest.mark.slow
@pytest.mark.parametrize("kind", [k for k in BUILDING_KINDS if k != "inclined_window"])
def test_rrtconnect_solves_every_kind_with_doors(kind: str) -> None:
    """Every kind but the inclined window (a narrow passage sampling rarely finds) is solved within
    :data:`ITERATIONS` iterations (stairwell_shaft needs the most: 721 here)."""
    from ompl import geometric as og

    from kat_ompl.setup import geometric_setup

    ss = geometric_setup(generate_building(kind, 1).scene())
    ss.setPlanner(og.RRTConnect(ss.getSpaceInformation()))
    assert ss.solve(CountingCondition(fire_at=ITERATIONS).condition()) and ss.haveExactSolutionPath()
