"""Scene format: bundled scenes, wall geometry, windows, and every kind of bad input."""

from __future__ import annotations

import math
import re
import tomllib
from pathlib import Path

import numpy as np
import pytest
import trimesh
from scipy.spatial.transform import Rotation

from kat_ompl.errors import SceneError
from kat_ompl.world.scene import (
    BoxObstacle,
    MeshObstacle,
    Pose,
    RobotGeometry,
    Scene,
    WallObstacle,
    load_scene,
    quaternion_from_rpy_deg,
)

SCENES = Path(__file__).resolve().parents[1] / "scenes"
ANGLES = (0, 30, 50, 85)
BUNDLED = [f"one_wall_{a}" for a in ANGLES] + [f"two_walls_{a}" for a in ANGLES] + ["mesh_window"]


def scene_file(name: str) -> Path:
    return SCENES / f"{name}.toml"


def axis_angle(axis, angle_deg: float) -> np.ndarray:
    """Quaternion [w, x, y, z] of a rotation by angle_deg about the unit axis."""
    h = math.radians(angle_deg) / 2
    return np.array([math.cos(h), *(math.sin(h) * np.asarray(axis, dtype=float))])


# ---------------------------------------------------------------------------
# Bundled scenes
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("name", BUNDLED)
def test_bundled_scene_loads_with_valid_start_and_goal(name):
    scene = load_scene(scene_file(name))
    assert scene.name == name
    assert scene.path == scene_file(name)
    np.testing.assert_array_equal(scene.bounds_low, [-1, -3, 0])
    np.testing.assert_array_equal(scene.bounds_high, [17, 3, 5])
    np.testing.assert_array_equal(scene.robot.box_size, [0.50, 0.50, 0.12])
    np.testing.assert_array_equal(scene.start.position, [0, 0, 2.5])
    np.testing.assert_array_equal(scene.goal.position, [16, 0, 2.5])
    np.testing.assert_allclose(scene.start.quaternion, [1, 0, 0, 0])
    np.testing.assert_allclose(scene.goal.quaternion, [1, 0, 0, 0])
    assert scene.goal_tolerance == 0.25
    assert (scene.max_speed, scene.max_angular_speed) == (20.0, 30.0)
    checker = scene.collision_checker()
    assert checker is scene.collision_checker()
    for pose in (scene.start, scene.goal):
        assert not checker.in_collision(pose.position, pose.quaternion)
        assert checker.clearance(pose.position, pose.quaternion) > 1.0


def test_bundled_scenes_are_all_listed():
    assert sorted(p.stem for p in SCENES.glob("*.toml")) == sorted(BUNDLED)
    mesh_files = list(SCENES.glob("*.stl"))
    assert len(mesh_files) == 1 and mesh_files[0].stat().st_size < 200_000


@pytest.mark.parametrize("angle", ANGLES)
@pytest.mark.parametrize("walls", ["one_wall", "two_walls"])
def test_windows_reported(walls, angle):
    scene = load_scene(scene_file(f"{walls}_{angle}"))
    expected = [(5.0, angle)] + ([(11.0, -angle)] if walls == "two_walls" else [])
    assert len(scene.windows) == len(expected) == len(scene.obstacles)
    for window, wall, (x, a) in zip(scene.windows, scene.obstacles, expected, strict=True):
        assert isinstance(wall, WallObstacle)
        np.testing.assert_allclose(wall.position, [x, 0, 2.5])
        np.testing.assert_allclose(wall.size, [6, 5])
        assert wall.thickness == 0.1
        np.testing.assert_allclose(window.center, [x, 0, 2.5])
        np.testing.assert_allclose(window.normal, [1, 0, 0])
        t = math.radians(a)
        np.testing.assert_allclose(window.long_axis, [0, math.cos(t), math.sin(t)], atol=1e-12)
        np.testing.assert_allclose(window.short_axis, [0, -math.sin(t), math.cos(t)], atol=1e-12)
        np.testing.assert_allclose(np.cross(window.long_axis, window.short_axis), window.normal, atol=1e-12)
        assert (window.width, window.height, window.angle_deg, window.thickness) == (0.70, 0.25, a, 0.1)


def test_mesh_window_scene_has_a_closed_mesh_obstacle_and_no_wall():
    scene = load_scene(scene_file("mesh_window"))
    (obstacle,) = scene.obstacles
    assert isinstance(obstacle, MeshObstacle)
    assert obstacle.is_solid
    assert scene.windows == ()
    np.testing.assert_allclose(obstacle.bounds, [[5.95, -3, 0], [6.05, 3, 5]], atol=1e-6)


# ---------------------------------------------------------------------------
# Passing through the windows
# ---------------------------------------------------------------------------


def _walls_of_inclined_scenes():
    cases = []
    for a in ANGLES[1:]:
        cases.append((f"one_wall_{a}", 0, (5.0, 0.0, 2.5), a))
        cases.append((f"two_walls_{a}", 0, (5.0, 0.0, 2.5), a))
        cases.append((f"two_walls_{a}", 1, (11.0, 0.0, 2.5), -a))
    cases.append(("mesh_window", 0, (6.0, 0.0, 2.5), 40))
    return cases


INCLINED = _walls_of_inclined_scenes()


@pytest.mark.parametrize(("name", "index", "center", "angle"), INCLINED)
def test_no_level_pose_passes_an_inclined_window(name, index, center, angle):
    scene = load_scene(scene_file(name))
    checker = scene.collision_checker()
    # a robot box as long as it is wide is the same box yawed by 90 degrees: yaws in [0, 90) are all of them
    length, width, _ = scene.robot.box_size
    assert length == width
    x, y0, z0 = center
    free = []
    for yaw in range(0, 90, 5):
        q = axis_angle([0, 0, 1], yaw)
        for y in np.arange(y0 - 0.45, y0 + 0.451, 0.025):
            for z in np.arange(z0 - 0.45, z0 + 0.451, 0.025):
                if not checker.in_collision((x, y, z), q):
                    free.append((yaw, y, z))
    assert free == []


@pytest.mark.parametrize(("name", "index", "center", "angle"), INCLINED)
def test_pose_rolled_to_the_window_angle_passes(name, index, center, angle):
    checker = load_scene(scene_file(name)).collision_checker()
    # window at +angle about the wall normal +x: rolling the body by +angle about +x lines b2 up with the long axis
    rolled = axis_angle([1, 0, 0], angle)
    clearance = checker.clearance(center, rolled)
    assert clearance >= 0.02
    # the robot's long faces are parallel to the window's, (0.25 - 0.12) / 2 away
    assert clearance == pytest.approx(0.065, abs=1e-6)
    # 20 deg off the window angle hits the wall
    assert checker.in_collision(center, axis_angle([1, 0, 0], angle - 20))
    assert checker.in_collision(center, axis_angle([1, 0, 0], angle + 20))
    if abs(angle) <= 60:
        # sign check: rolling the other way hits the wall (at 85 deg, -85 is +95 for the symmetric box: 10 deg off)
        assert checker.in_collision(center, axis_angle([1, 0, 0], -angle))


@pytest.mark.parametrize("name", ["one_wall_0", "two_walls_0"])
@pytest.mark.parametrize("yaw", [0, 90, 180])
def test_level_pose_passes_a_horizontal_window(name, yaw):
    checker = load_scene(scene_file(name)).collision_checker()
    q = axis_angle([0, 0, 1], yaw)
    for x in (5.0, 11.0) if name.startswith("two") else (5.0,):
        assert checker.clearance((x, 0.0, 2.5), q) == pytest.approx(0.065, abs=1e-6)
        assert checker.in_collision((x, 0.0, 2.5), axis_angle([0, 0, 1], yaw + 45))


def test_mesh_wall_matches_the_equivalent_wall_obstacle():
    mesh_scene = load_scene(scene_file("mesh_window"))
    wall = WallObstacle(
        position=(6, 0, 2.5), size=(6, 5), thickness=0.1, window_width=0.7, window_height=0.25, window_angle_deg=40
    )
    robot = mesh_scene.robot
    from kat_ompl.world.collision import CollisionChecker

    a, b = mesh_scene.collision_checker(), CollisionChecker([wall], robot)
    rng = np.random.default_rng(7)
    for _ in range(600):
        p = rng.uniform([5.5, -0.6, 1.9], [6.5, 0.6, 3.1])
        q = Rotation.random(random_state=rng).as_quat(scalar_first=True)
        assert a.in_collision(p, q) == b.in_collision(p, q)


# ---------------------------------------------------------------------------
# Wall geometry: the mesh and the collision solid are the same solid
# ---------------------------------------------------------------------------


def spec_axes(normal) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(n, u, v) of a wall as the scene format defines them."""
    n = np.asarray(normal, float) / np.linalg.norm(normal)
    u = np.cross([0, 0, 1], n)
    u /= np.linalg.norm(u)
    return n, u, np.cross(n, u)


def spec_inside(points: np.ndarray, center, normal, size, thickness, width, height, angle_deg, offset) -> np.ndarray:
    """Point-in-wall straight from the scene-format definition (independent of kat_ompl)."""
    n, u, v = spec_axes(normal)
    d = points - np.asarray(center, float)
    pn, pu, pv = d @ n, d @ u, d @ v
    in_slab = (np.abs(pn) <= thickness / 2) & (np.abs(pu) <= size[0] / 2) & (np.abs(pv) <= size[1] / 2)
    t = math.radians(angle_deg)
    du, dv = pu - offset[0], pv - offset[1]
    a = math.cos(t) * du + math.sin(t) * dv
    s = -math.sin(t) * du + math.cos(t) * dv
    in_window = (np.abs(a) < width / 2) & (np.abs(s) < height / 2)
    return in_slab & ~in_window


def ray_parity_inside(mesh: trimesh.Trimesh, points: np.ndarray) -> np.ndarray:
    """Inside test by counting crossings of a skew ray (Moller-Trumbore), independent of kat_ompl."""
    direction = np.array([0.5773, 0.5774, 0.5775])
    tri = mesh.triangles
    e1, e2 = tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
    h = np.cross(direction, e2)
    det = np.einsum("ij,ij->i", e1, h)
    out = []
    for p in points:
        s = p - tri[:, 0]
        with np.errstate(divide="ignore", invalid="ignore"):
            uu = np.einsum("ij,ij->i", s, h) / det
            qq = np.cross(s, e1)
            vv = (qq @ direction) / det
            tt = np.einsum("ij,ij->i", e2, qq) / det
        hits = (uu >= 0) & (vv >= 0) & (uu + vv <= 1) & (tt > 0)
        out.append(hits.sum() % 2 == 1)
    return np.array(out)


RANDOM_WALLS = [
    dict(
        center=(5, 0, 2.5),
        normal=(1, 0, 0),
        size=(6, 5),
        thickness=0.1,
        width=0.7,
        height=0.25,
        angle_deg=50,
        offset=(0, 0),
    ),
    dict(
        center=(5, 0, 2.5),
        normal=(1, 0, 0),
        size=(6, 5),
        thickness=0.1,
        width=0.7,
        height=0.25,
        angle_deg=0,
        offset=(0, 0),
    ),
    dict(
        center=(1, 2, 3),
        normal=(0.3, -1, 0.4),
        size=(2, 1.5),
        thickness=0.3,
        width=1.2,
        height=0.4,
        angle_deg=-123,
        offset=(0.1, -0.05),
    ),
    dict(
        center=(-2, 0, 1),
        normal=(0, 1, 0),
        size=(1.2, 3),
        thickness=0.05,
        width=2.5,
        height=0.2,
        angle_deg=90,
        offset=(0, 0.1),
    ),
    dict(
        center=(0, 0, 0),
        normal=(-1, -1, -0.2),
        size=(3, 3),
        thickness=0.5,
        width=1.0,
        height=1.0,
        angle_deg=45,
        offset=(0.5, 0.5),
    ),
]


def sample_near_wall(spec: dict, count: int, rng: np.random.Generator) -> np.ndarray:
    """Points around a wall: half over the whole slab, half around the window; 2/3 within the thickness."""
    n, u, v = spec_axes(spec["normal"])
    w, h = spec["size"]
    t = spec["thickness"]
    pn = rng.uniform(-1.5 * t, 1.5 * t, count)
    pu = rng.uniform(-0.55 * w, 0.55 * w, count)
    pv = rng.uniform(-0.55 * h, 0.55 * h, count)
    near = np.arange(count) % 2 == 0
    reach = spec["width"] / 2 + 0.1
    pu[near] = spec["offset"][0] + rng.uniform(-reach, reach, near.sum())
    pv[near] = spec["offset"][1] + rng.uniform(-reach, reach, near.sum())
    return np.asarray(spec["center"], float) + np.outer(pn, n) + np.outer(pu, u) + np.outer(pv, v)


def make_wall(spec: dict) -> WallObstacle:
    return WallObstacle(
        position=spec["center"],
        normal=spec["normal"],
        size=spec["size"],
        thickness=spec["thickness"],
        window_width=spec["width"],
        window_height=spec["height"],
        window_angle_deg=spec["angle_deg"],
        window_offset=spec["offset"],
    )


@pytest.mark.parametrize("spec", RANDOM_WALLS)
def test_wall_mesh_is_the_slab_minus_the_window(spec):
    wall = make_wall(spec)
    mesh = wall.mesh()
    assert mesh.is_watertight and mesh.is_winding_consistent
    w, h = spec["size"]
    expected_volume = (w * h - spec["width"] * spec["height"]) * spec["thickness"]
    assert mesh.volume == pytest.approx(expected_volume, rel=1e-9)
    points = sample_near_wall(spec, 1500, np.random.default_rng(3))
    expected = spec_inside(points, **spec)
    assert expected.sum() > 150 and (~expected).sum() > 150
    np.testing.assert_array_equal(ray_parity_inside(mesh, points), expected)
    np.testing.assert_array_equal([wall.contains(*p) for p in points], expected)


@pytest.mark.parametrize("spec", RANDOM_WALLS)
def test_collision_checker_sees_the_same_wall_solid(spec):
    from kat_ompl.world.collision import CollisionChecker

    probe = 1e-3
    checker = CollisionChecker([make_wall(spec)], RobotGeometry(box_size=(probe, probe, probe)))
    points = sample_near_wall(spec, 1500, np.random.default_rng(11))
    corners = np.array([[i, j, k] for i in (-1, 1) for j in (-1, 1) for k in (-1, 1)]) * probe / 2
    checked = inside = 0
    for p in points:
        answers = spec_inside(p + corners, **spec)
        if answers.all() != answers.any():
            continue  # the probe straddles the surface
        checked += 1
        inside += bool(answers[0])
        assert checker.in_collision(p, (1.0, 0.0, 0.0, 0.0)) == bool(answers[0]), p
    assert checked > 1400 and inside > 150 and checked - inside > 150


def test_window_must_fit_strictly_inside_its_wall():
    base = dict(position=(0, 0, 0), size=(6, 5), thickness=0.1, window_height=0.25)
    WallObstacle(window_width=4.99, window_angle_deg=90, **base)
    with pytest.raises(SceneError, match="window"):
        WallObstacle(window_width=5.0, window_angle_deg=90, **base)  # touching the edge splits the slab
    with pytest.raises(SceneError, match="window"):
        # 5.2 m is less than the 6 m width, but vertical it sticks out of the 5 m height
        WallObstacle(window_width=5.2, window_angle_deg=90, **base)
    with pytest.raises(SceneError, match="window"):
        WallObstacle(window_width=5.9, window_angle_deg=0, window_offset=(0.1, 0), **base)


# ---------------------------------------------------------------------------
# Conventions
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("rpy", [(0, 0, 0), (30, 0, 0), (0, 20, 0), (0, 0, 70), (10, -20, 130), (-170, 80, -45)])
def test_rpy_is_extrinsic_xyz(rpy):
    q = quaternion_from_rpy_deg(*rpy)
    expected = Rotation.from_euler("xyz", rpy, degrees=True).as_quat(scalar_first=True)
    assert abs(abs(float(q @ expected)) - 1.0) < 1e-12
    # R = Rz(yaw) Ry(pitch) Rx(roll)
    r = [Rotation.from_euler(axis, angle, degrees=True).as_matrix() for axis, angle in zip("xyz", rpy, strict=True)]
    np.testing.assert_allclose(Rotation.from_quat(q, scalar_first=True).as_matrix(), r[2] @ r[1] @ r[0], atol=1e-12)


def test_hover_pose():
    pose = Pose.hover([1, 2, 3], 90)
    np.testing.assert_allclose(pose.quaternion, [math.sqrt(0.5), 0, 0, math.sqrt(0.5)])
    assert pose.yaw_deg == pytest.approx(90)
    rot = Rotation.from_quat(pose.quaternion, scalar_first=True)
    np.testing.assert_allclose(rot.apply([1, 0, 0]), [0, 1, 0], atol=1e-12)
    np.testing.assert_allclose(Pose([0, 0, 0], [2, 0, 0, 0]).quaternion, [1, 0, 0, 0])


def test_box_obstacle_orientation_from_rpy(tmp_path):
    text = BASE.replace("position = [8.0, 2.0, 1.0]", "position = [8.0, 2.0, 1.0]\nrpy_deg = [0.0, 0.0, 45.0]")
    scene = write_and_load(tmp_path, text)
    box = scene.obstacles[0]
    np.testing.assert_allclose(box.quaternion, axis_angle([0, 0, 1], 45), atol=1e-12)
    half_diagonal = math.sqrt(0.5)
    np.testing.assert_allclose(
        box.bounds,
        [[8 - half_diagonal, 2 - half_diagonal, 0.5], [8 + half_diagonal, 2 + half_diagonal, 1.5]],
        atol=1e-12,
    )
    assert box.contains(8.0, 2.0 + 0.69, 1.0) and not box.contains(8.0 + 0.5, 2.0 + 0.5, 1.0)


# ---------------------------------------------------------------------------
# Building scenes without files, defaults, mesh and export
# ---------------------------------------------------------------------------


def minimal_dict(**extra) -> dict:
    data = {
        "bounds": {"low": [0, 0, 0], "high": [10, 4, 4]},
        "robot": {"box": [0.5, 0.5, 0.12]},
        "start": {"position": [1, 2, 2]},
        "goal": {"position": [9, 2, 2]},
    }
    data.update(extra)
    return data


def test_from_dict_defaults():
    scene = Scene.from_dict(minimal_dict())
    assert scene.name == "scene" and scene.path is None
    assert (scene.max_speed, scene.max_angular_speed, scene.goal_tolerance) == (20.0, 30.0, 0.25)
    assert scene.obstacles == () and scene.windows == ()
    assert scene.model.mass == 0.716
    assert len(scene.mesh().faces) == 0
    assert scene.collision_checker().clearance([5, 2, 2], [1, 0, 0, 0]) == math.inf


def test_from_dict_errors_name_the_scene_placeholder():
    data = minimal_dict(obstacles=[{"type": "box", "size": [1, 0, 1], "position": [5, 2, 2]}])
    with pytest.raises(SceneError) as info:
        Scene.from_dict(data)
    assert str(info.value) == "<scene>: obstacles[0].size[1]: must be > 0, got 0"


def test_model_overrides_and_mesh_robot(tmp_path):
    trimesh.creation.box(extents=(0.4, 0.4, 0.1)).export(tmp_path / "drone.stl")
    data = minimal_dict(model={"mass": 0.5, "inertia": [0.01, 0.01, 0.02]}, robot={"mesh": "drone.stl", "scale": 2.0})
    scene = Scene.from_dict(data, tmp_path / "x.toml")
    assert scene.name == "x"
    assert scene.model.mass == 0.5 and scene.model.inertia == (0.01, 0.01, 0.02)
    assert scene.robot.is_solid
    np.testing.assert_allclose(scene.robot.mesh().extents, [0.8, 0.8, 0.2])


def test_scene_mesh_and_export(tmp_path):
    scene = load_scene(scene_file("two_walls_50"))
    mesh = scene.mesh()
    assert len(mesh.faces) == sum(len(ob.mesh().faces) for ob in scene.obstacles)
    np.testing.assert_allclose(mesh.bounds, [[4.95, -3, 0], [11.05, 3, 5]], atol=1e-12)
    out = scene.export(tmp_path / "walls.stl")
    assert out == tmp_path / "walls.stl"
    assert [p.name for p in tmp_path.iterdir()] == ["walls.stl"]
    back = trimesh.load(out, force="mesh")
    np.testing.assert_allclose(back.bounds, mesh.bounds, atol=1e-5)
    assert back.is_watertight


def test_export_errors_leave_no_file(tmp_path):
    scene = load_scene(scene_file("one_wall_30"))
    with pytest.raises(SceneError, match="does not exist"):
        scene.export(tmp_path / "missing" / "x.stl")
    with pytest.raises(SceneError, match="unknown mesh format"):
        scene.export(tmp_path / "x.xyz")
    (tmp_path / "taken.stl").mkdir()  # a folder where the file should go: the final rename fails
    with pytest.raises(SceneError, match="taken.stl: cannot export"):
        scene.export(tmp_path / "taken.stl")
    with pytest.raises(SceneError, match="no obstacles"):
        Scene.from_dict(minimal_dict()).export(tmp_path / "empty.stl")
    assert [p.name for p in tmp_path.iterdir()] == ["taken.stl"]
    assert list((tmp_path / "taken.stl").iterdir()) == []


# ---------------------------------------------------------------------------
# Bad input: every case names the file and the field, in one line
# ---------------------------------------------------------------------------

BASE = """\
name = "base"

[bounds]
low = [-1.0, -3.0, 0.0]
high = [17.0, 3.0, 5.0]
max_speed = 20.0

[robot]
box = [0.50, 0.50, 0.12]

[model]
mass = 0.716

[start]
position = [0.0, 0.0, 2.5]
yaw_deg = 0.0

[goal]
position = [16.0, 0.0, 2.5]
tolerance = 0.25

[[obstacles]]
type = "box"
size = [1.0, 1.0, 1.0]
position = [8.0, 2.0, 1.0]

[[obstacles]]
type = "wall"
position = [5.0, 0.0, 2.5]
size = [6.0, 5.0]
thickness = 0.1
[obstacles.window]
width = 0.70
height = 0.25
angle_deg = 50.0

[[obstacles]]
type = "mesh"
file = "cube.stl"
position = [12.0, -2.0, 1.0]
"""

# (id, [(old, new), ...], field named in the message)
BAD_CASES = [
    ("toml_syntax", [("size = [1.0, 1.0, 1.0]", "size = [1.0, 1.0")], "line"),
    ("missing_table", [("[goal]\nposition = [16.0, 0.0, 2.5]\ntolerance = 0.25\n", "")], "goal"),
    ("missing_field", [("high = [17.0, 3.0, 5.0]\n", "")], "bounds.high"),
    ("missing_window_field", [("width = 0.70\n", "")], "obstacles[1].window.width"),
    ("unknown_table", [("[robot]", "[robt]")], "robt"),
    ("unknown_model_field", [("mass = 0.716", "masss = 0.716")], "model.masss"),
    ("unknown_obstacle_field", [('type = "box"\n', 'type = "box"\ncolour = "red"\n')], "obstacles[0].colour"),
    ("unknown_window_field", [("angle_deg = 50.0", "angel_deg = 50.0")], "obstacles[1].window.angel_deg"),
    ("unknown_bounds_field", [("max_speed = 20.0", "max_sped = 20.0")], "bounds.max_sped"),
    ("wrong_type_vector", [("low = [-1.0, -3.0, 0.0]", 'low = "low"')], "bounds.low"),
    ("wrong_type_element", [("position = [0.0, 0.0, 2.5]", 'position = [0.0, "a", 2.5]')], "start.position[1]"),
    ("wrong_length", [("box = [0.50, 0.50, 0.12]", "box = [0.50, 0.50]")], "robot.box"),
    ("wrong_type_bool", [("yaw_deg = 0.0", "yaw_deg = true")], "start.yaw_deg: expected a number, got true"),
    ("wrong_type_name", [('name = "base"', "name = 3")], "name"),
    (
        "wrong_type_table",
        [('name = "base"', 'name = "base"\nmodel = "heavy"'), ("[model]\nmass = 0.716\n", "")],
        "model: expected a table, got 'heavy'",
    ),
    ("unknown_obstacle_type", [('type = "box"', 'type = "sphere"')], "obstacles[0].type"),
    ("negative_size", [("box = [0.50, 0.50, 0.12]", "box = [0.50, -0.50, 0.12]")], "robot.box[1]"),
    ("zero_thickness", [("thickness = 0.1", "thickness = 0")], "obstacles[1].thickness"),
    ("negative_window", [("width = 0.70", "width = -1")], "obstacles[1].window.width: must be > 0, got -1"),
    ("zero_speed", [("max_speed = 20.0", "max_speed = 0.0")], "bounds.max_speed"),
    ("nan", [("high = [17.0, 3.0, 5.0]", "high = [17.0, nan, 5.0]")], "bounds.high[1]"),
    ("inf", [("tolerance = 0.25", "tolerance = inf")], "goal.tolerance"),
    ("bounds_order", [("high = [17.0, 3.0, 5.0]", "high = [17.0, -3.0, 5.0]")], "bounds.high"),
    ("mesh_missing", [('file = "cube.stl"', 'file = "nope.stl"')], "obstacles[2].file"),
    ("mesh_not_a_mesh", [('file = "cube.stl"', 'file = "notes.stl"')], "obstacles[2].file"),
    ("mesh_unknown_format", [('file = "cube.stl"', 'file = "notes.txt"')], "obstacles[2].file"),
    ("robot_mesh_missing", [("box = [0.50, 0.50, 0.12]", 'mesh = "drone.stl"')], "robot.mesh"),
    ("robot_box_and_mesh", [("box = [0.50, 0.50, 0.12]", 'box = [0.5, 0.5, 0.12]\nmesh = "cube.stl"')], "robot"),
    ("robot_scale_without_mesh", [("box = [0.50, 0.50, 0.12]", "box = [0.5, 0.5, 0.12]\nscale = 2.0")], "robot.scale"),
    ("start_outside_bounds", [("position = [0.0, 0.0, 2.5]", "position = [0.0, 0.0, 7.5]")], "start.position"),
    ("goal_in_collision", [("position = [16.0, 0.0, 2.5]", "position = [8.0, 2.0, 1.0]")], "goal: the robot"),
    ("start_in_wall", [("position = [0.0, 0.0, 2.5]", "position = [5.0, 1.0, 1.0]")], "start: the robot"),
    ("window_larger_than_wall", [("width = 0.70", "width = 7.0")], "obstacles[1].window"),
    (
        "rotated_window_outside_wall",
        [("width = 0.70", "width = 5.2"), ("angle_deg = 50.0", "angle_deg = 90.0")],
        "obstacles[1].window",
    ),
    ("model_rejected", [("mass = 0.716", "mass = 10.0")], "model.max_thrust"),
    ("model_negative", [("mass = 0.716", "mass = -1.0")], "model.mass"),
    ("model_wrong_type", [("mass = 0.716", 'mass = "heavy"')], "model.mass"),
    ("model_inertia_length", [("mass = 0.716", "inertia = [0.1, 0.1]")], "model.inertia"),
    ("vertical_normal", [("thickness = 0.1", "thickness = 0.1\nnormal = [0.0, 0.0, 1.0]")], "obstacles[1].normal"),
    (
        "both_orientations",
        [("position = [8.0, 2.0, 1.0]", "position = [8.0, 2.0, 1.0]\nrpy_deg = [0, 0, 0]\nquaternion = [1, 0, 0, 0]")],
        "obstacles[0].rpy_deg",
    ),
    (
        "zero_quaternion",
        [("position = [8.0, 2.0, 1.0]", "position = [8.0, 2.0, 1.0]\nquaternion = [0, 0, 0, 0]")],
        "obstacles[0].quaternion",
    ),
]


def write_bad_scene(folder: Path, replacements) -> Path:
    """Write the base scene with ``replacements`` applied, plus the files it refers to."""
    text = BASE
    for old, new in replacements:
        assert text.count(old) == 1, old
        text = text.replace(old, new)
    trimesh.creation.box(extents=(1, 1, 1)).export(folder / "cube.stl")
    (folder / "notes.stl").write_text("not a mesh\n")
    (folder / "notes.txt").write_text("not a mesh\n")
    path = folder / "scene.toml"
    path.write_text(text)
    return path


def write_and_load(folder: Path, text: str) -> Scene:
    trimesh.creation.box(extents=(1, 1, 1)).export(folder / "cube.stl")
    path = folder / "scene.toml"
    path.write_text(text)
    return load_scene(path)


def test_base_scene_is_valid(tmp_path):
    scene = write_and_load(tmp_path, BASE)
    assert [ob.kind for ob in scene.obstacles] == ["box", "wall", "mesh"]
    assert scene.obstacles[2].is_solid


@pytest.mark.parametrize(("replacements", "field"), [c[1:] for c in BAD_CASES], ids=[c[0] for c in BAD_CASES])
def test_bad_input_names_file_and_field(tmp_path, replacements, field):
    path = write_bad_scene(tmp_path, replacements)
    with pytest.raises(SceneError) as info:
        load_scene(path)
    message = str(info.value)
    assert message.startswith(f"{path}: ")
    assert field in message
    assert "\n" not in message


def test_toml_error_gives_the_line(tmp_path):
    path = write_bad_scene(tmp_path, BAD_CASES[0][1])
    with pytest.raises(SceneError, match=r"invalid TOML: .*line \d+"):
        load_scene(path)


def test_unknown_field_suggests_the_known_one(tmp_path):
    path = write_bad_scene(tmp_path, [("[robot]", "[robt]")])
    with pytest.raises(SceneError, match=r"robt: unknown field \(did you mean 'robot'\?\)"):
        load_scene(path)


def test_missing_scene_file(tmp_path):
    with pytest.raises(SceneError, match="nothing.toml: cannot read scene file"):
        load_scene(tmp_path / "nothing.toml")


def test_box_vertices_are_trimesh_box_vertices_bit_for_bit() -> None:
    """Boxes keep 8 vertices instead of a mesh; they are exactly those trimesh.creation.box gave (the old mesh)."""
    from kat_ompl.world.geometry import _transform

    rng = np.random.default_rng(3)
    for i in range(600):
        q = (1.0, 0.0, 0.0, 0.0) if i % 3 == 0 else rng.normal(size=4)
        p = rng.uniform(-50, 50, 3) if i % 4 else rng.uniform(-1e-8, 1e-8, 3) * (i % 8 == 0)
        box = BoxObstacle(size=rng.uniform(0.01, 3, 3), position=p, quaternion=q)
        old = trimesh.creation.box(extents=box.size, transform=_transform(box.quaternion, box.position))
        assert np.array_equal(old.vertices.view(np.int64), box.vertices.view(np.int64))
        assert np.array_equal(old.faces, box.mesh().faces) and np.array_equal(old.bounds, box.bounds)
        assert np.array_equal(old.vertices, box.mesh().vertices)


def _same_box(a: BoxObstacle, b: BoxObstacle) -> bool:
    """Equal fields, vertices, faces and point-test frames, bit for bit."""
    arrays = ("size", "position", "quaternion", "vertices")
    return (
        all(getattr(a, k).tobytes() == getattr(b, k).tobytes() for k in arrays)
        and all(not getattr(b, k).flags.writeable for k in arrays)
        and np.array_equal(a._faces, b._faces)
        and a._frame == b._frame
        and a.describe() == b.describe()
    )


def test_boxes_built_in_bulk_equal_boxes_built_one_by_one() -> None:
    rng = np.random.default_rng(5)
    sizes = rng.uniform(0.01, 3, (500, 3))
    positions = rng.uniform(-50, 50, (500, 3))
    positions[::7] = rng.uniform(-1e-8, 1e-8, (len(positions[::7]), 3))  # trimesh leaves these translations out
    positions[::11] = 0.0
    bulk = BoxObstacle.axis_aligned(sizes, positions)
    assert all(_same_box(BoxObstacle(size=s, position=p), b) for s, p, b in zip(sizes, positions, bulk, strict=True))
    point = rng.uniform(-3, 3, 3)
    assert [b.contains(*point) for b in bulk] == [
        BoxObstacle(size=s, position=p).contains(*point) for s, p in zip(sizes, positions, strict=True)
    ]
    assert BoxObstacle.axis_aligned(np.zeros((0, 3)), np.zeros((0, 3))) == []
    for bad in ([[1.0, 1.0, 0.0]], [[1.0, math.nan, 1.0]], [[1.0, 1.0]]):
        with pytest.raises(ValueError):
            BoxObstacle.axis_aligned(bad, [[0.0, 0.0, 0.0]])


def test_a_scene_of_plain_boxes_reads_as_box_by_box(tmp_path) -> None:
    """The bulk path for plain boxes gives the obstacles, in order, that reading them one by one does."""
    from kat_ompl.world.scene import _MeshFolder, _read_obstacle

    tables = [
        'type = "box"\nsize = [0.05, 0.05, 0.05]\nposition = [8.0, 2.5, 1.0]',
        'position = [1, 2, 3]\nsize = [1, 2, 3]\ntype = "box"',  # integers, other key order
        'type = "box"\nsize = [0.1, 0.1, 0.1]\nposition = [3.0, 2.5, 4.0]\nrpy_deg = [0.0, 0.0, 30.0]',
        'type = "box"\nsize = [0.2, 0.1, 0.1]\nposition = [0.0, 0.0, 0.0]',
        'type = "box"\nsize = [0.1, 0.1, 0.1]\nposition = [9.0, -2.5, 2.0]\nquaternion = [1.0, 0.0, 0.0, 0.0]',
    ]
    text = scene_file("two_walls_50").read_text() + "".join(f"\n[[obstacles]]\n{t}\n" for t in tables)
    path = tmp_path / "boxes.toml"
    path.write_text(text)
    scene = load_scene(path)
    base = _MeshFolder(tmp_path, False)
    one_by_one = [_read_obstacle(item, base) for item in tomllib.loads(text)["obstacles"]]
    assert [type(ob) for ob in scene.obstacles] == [type(ob) for ob in one_by_one]
    boxes = [(a, b) for a, b in zip(scene.obstacles, one_by_one, strict=True) if isinstance(a, BoxObstacle)]
    assert len(boxes) == len(tables) and all(_same_box(a, b) for a, b in boxes)


@pytest.mark.parametrize(
    ("bad", "field"),
    [
        ("size = [0.0, 1.0, 1.0]", "obstacles[3].size[0]: must be > 0"),
        ("size = [1.0, nan, 1.0]", "obstacles[3].size[1]: must be a finite number"),
        ("size = [1.0, true, 1.0]", "obstacles[3].size[1]: expected a number, got true"),
        ('size = [1.0, "1", 1.0]', "obstacles[3].size[1]: expected a number"),
        ("size = [1.0, 1.0]", "obstacles[3].size: expected a list of 3 numbers"),
    ],
)
def test_the_first_bad_box_among_plain_ones_is_named(tmp_path, bad: str, field: str) -> None:
    box = '\n[[obstacles]]\ntype = "box"\nsize = [0.05, 0.05, 0.05]\nposition = [8.0, 2.5, 1.0]\n'
    text = scene_file("two_walls_50").read_text() + box + box.replace("size = [0.05, 0.05, 0.05]", bad) + box
    text += '\n[[obstacles]]\ntype = "box"\nsize = [-1.0, 1.0, 1.0]\nposition = [8.0, 2.5, 1.0]\n'
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(SceneError, match=re.escape(f"{path}: {field}")):
        load_scene(path)


@pytest.mark.parametrize("depth", [7, 8, 9, 12])
def test_the_level_scan_for_deep_nesting_agrees_with_the_search(depth: int) -> None:
    from kat_ompl.world.scene import MAX_NESTING, _first_too_deep, _too_deep

    value: object = 1.0
    for level in range(depth):
        value = [value] if level % 2 else {"k": value}
    data = {"a": [[], {}], "b": value}
    assert _too_deep(data) == _first_too_deep(data)
    assert (_too_deep(data) is None) == (depth < MAX_NESTING)


FAST_TOML_CASES = {
    # read alike
    "numbers": "a = 1_000.5e-3\nb = -0.0\nc = 5e-324\nd = 0x10\ne = +inf\nf = 9007199254740993.0"
    "\ng = -9223372036854775808\nh = 0.1000000000000000055511151231257827021181583404541015625",
    "strings": 'a = "\\u00e9\\t"\nb = \'C:\\\\x\'\nc = """\nab\\\n  c"""\n"" = 1',
    "tables": "a.b = 1\n[c]\nd = [[1], [2.0], []]\n[[e]]\nf = {g = true}\n[[e]]",
    "dates": "a = 1979-05-27T07:32:00-08:00\nb = 1979-05-27\nc = 07:32:00.5",
    # refused by the fast reader, left to tomllib (which reads them)
    "large_integer": "a = 9223372036854775808",
    "large_float": "a = 1e400",
    "nested_300": "a = " + "[" * 300 + "]" * 300,
    # TOML 1.1, refused by both
    "inline_table_newline": "a = {b = 1,\n c = 2}",
    "escape_e": 'a = "\\e"',
    "time_without_seconds": "a = 07:32",
}


@pytest.mark.parametrize("name", sorted(FAST_TOML_CASES))
def test_the_fast_toml_reader_gives_tomllib_data_or_nothing(name: str) -> None:
    pytest.importorskip("pytomlpp")
    from kat_ompl.world.scene import _fast_toml

    text = FAST_TOML_CASES[name]
    try:
        expected = tomllib.loads(text)
    except tomllib.TOMLDecodeError:
        expected = None
    got = _fast_toml(text)
    if name.startswith(("large", "nested")):
        assert got is None and expected is not None
    else:
        assert got == expected  # equal dicts; the keys of a table may come in another order


@pytest.mark.parametrize("name", BUNDLED)
def test_the_fast_toml_reader_reads_the_bundled_scenes_as_tomllib(name: str) -> None:
    pytest.importorskip("pytomlpp")
    from kat_ompl.world.scene import _fast_toml

    text = scene_file(name).read_text()
    assert _fast_toml(text) == tomllib.loads(text)


def test_a_scene_of_many_boxes_is_the_same_with_the_fast_toml_reader_and_without(tmp_path, monkeypatch) -> None:
    pytest.importorskip("pytomlpp")
    from kat_ompl.world import scene as scene_module

    rng = np.random.default_rng(7)
    boxes = "".join(
        f'\n[[obstacles]]\ntype = "box"\nsize = [{s[0]:.4f}, {s[1]:.4f}, {s[2]:.4f}]\n'
        f"position = [{p[0]!r}, {p[1]!r}, {p[2]!r}]\n"
        for s, p in zip(
            rng.uniform(0.01, 0.2, (300, 3)).tolist(),
            rng.uniform([-1, 2, 0.1], [17, 2.9, 4.9], (300, 3)).tolist(),
            strict=True,
        )
    )
    path = tmp_path / "boxes.toml"
    path.write_text(scene_file("two_walls_50").read_text() + boxes)
    assert scene_module._fast_toml(path.read_text()) == tomllib.loads(path.read_text())
    fast = scene_module.load_scene(path)
    monkeypatch.setattr(scene_module, "_fast_toml", lambda text: None)
    slow = scene_module.load_scene(path)
    assert len(fast.obstacles) == len(slow.obstacles) == len(load_scene(scene_file("two_walls_50")).obstacles) + 300
    for a, b in zip(fast.obstacles, slow.obstacles, strict=True):
        assert a.describe() == b.describe() and a.vertices.tobytes() == b.vertices.tobytes()
