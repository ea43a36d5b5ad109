"""Voxel maps as obstacles: OctoMap files written by pyoctomap, and point clouds, read back into scenes.

Every map here is made by the test in a temporary folder: a small OctoMap tree with a cube of
occupied leaves, free space measured around it and unknown space beyond, and point clouds of known
voxels in each format.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pyoctomap
import pytest
import trimesh

from kat_ompl.cli import main
from kat_ompl.errors import SceneError
from kat_ompl.world.collision import CollisionChecker, PointClearance
from kat_ompl.world.scene import BoxObstacle, RobotGeometry, Scene, VoxelObstacle, load_scene

RES = 0.1
ROBOT = RobotGeometry(box_size=(0.3, 0.3, 0.1))
LEVEL = (1.0, 0.0, 0.0, 0.0)
BLOCK_LOW, BLOCK_HIGH = np.array([0.8, 0.0, 0.8]), np.array([1.2, 0.4, 1.2])
"""The cube of occupied leaves: 4 x 4 x 4 leaves of 0.1 m on the grid of 0.4 m, which OctoMap prunes into one."""
FREE_LOW, FREE_HIGH = np.array([-1.0, -1.0, 0.0]), np.array([3.0, 1.5, 2.0])
"""The space measured free around it; beyond it (in x up to 6 m, where one occupied leaf sits) is unknown."""
FAR_LEAF = np.array([5.95, 0.05, 0.95])


def cell_centres(low: np.ndarray, high: np.ndarray) -> np.ndarray:
    """Centres of the 0.1 m cells between two corners."""
    axes = [np.arange(a + RES / 2, b, RES) for a, b in zip(low, high, strict=True)]
    return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)


def write_map(path: Path) -> Path:
    """The test's OctoMap: free cells measured around the block, the block occupied, one far leaf occupied."""
    tree = pyoctomap.OcTree(RES)
    tree.updateNodes(cell_centres(FREE_LOW, FREE_HIGH).tolist(), False)
    tree.updateNodes(cell_centres(BLOCK_LOW, BLOCK_HIGH).tolist(), True)
    tree.updateNodes([FAR_LEAF.tolist()], True)
    tree.updateInnerOccupancy()
    written = tree.writeBinary(str(path)) if path.suffix == ".bt" else tree.write(str(path))
    assert written
    return path


def scene_text(obstacle: str, start: tuple = (0.0, -0.5, 1.0), goal: tuple = (2.5, 1.0, 1.0)) -> str:
    return f"""
[bounds]
low = [-1.0, -1.0, 0.0]
high = [6.0, 1.5, 2.0]
[robot]
box = [0.3, 0.3, 0.1]
[start]
position = [{start[0]}, {start[1]}, {start[2]}]
[goal]
position = [{goal[0]}, {goal[1]}, {goal[2]}]
[[obstacles]]
{obstacle}
"""


@pytest.fixture(params=[".bt", ".ot"])
def octomap_file(request: pytest.FixtureRequest, tmp_path: Path) -> Path:
    return write_map(tmp_path / f"map{request.param}")


def load(folder: Path, obstacle: str, **poses: tuple) -> Scene:
    path = folder / "scene.toml"
    path.write_text(scene_text(obstacle, **poses))
    return load_scene(path)


def test_a_written_octomap_reads_back_as_its_leaves(octomap_file: Path) -> None:
    """The block (pruned into one 0.4 m leaf) and the far leaf; the block collides, free space is free."""
    scene = load(octomap_file.parent, f'type = "octomap"\nfile = "{octomap_file.name}"')
    (voxels,) = scene.obstacles
    assert isinstance(voxels, VoxelObstacle) and len(voxels) == 2
    boxes = sorted(zip(voxels.low.tolist(), voxels.high.tolist(), strict=True))
    np.testing.assert_allclose(boxes[0], [BLOCK_LOW, BLOCK_HIGH], atol=1e-12)
    np.testing.assert_allclose(boxes[1], [FAR_LEAF - RES / 2, FAR_LEAF + RES / 2], atol=1e-12)
    checker = scene.collision_checker()
    assert checker.in_collision((1.0, 0.2, 1.0), LEVEL)  # inside the block
    assert checker.in_collision((1.0, -0.12, 1.0), LEVEL)  # overlapping its side
    assert not checker.in_collision((1.0, -0.2, 1.0), LEVEL)  # 5 cm from it
    assert checker.clearance((1.0, -0.2, 1.0), LEVEL) == pytest.approx(0.05, abs=1e-9)
    assert not checker.in_collision((4.0, 0.0, 1.0), LEVEL)  # unknown space, counted free by default
    assert checker.point_clearance()(1.0, 0.2, 1.0) == 0.0
    assert checker.point_clearance()(1.0, 0.2, 1.5) == pytest.approx(0.3, abs=1e-12)
    assert "octomap" in voxels.describe() and "unknown space free" in voxels.describe()


def test_unknown_space_counts_as_the_option_says(tmp_path: Path) -> None:
    """``unknown = "occupied"``: the unknown cells inside the known leaves' box collide, measured free ones do not."""
    write_map(tmp_path / "map.bt")
    free = load(tmp_path, 'type = "octomap"\nfile = "map.bt"\nunknown = "free"').collision_checker()
    occupied_scene = load(tmp_path, 'type = "octomap"\nfile = "map.bt"\nunknown = "occupied"')
    occupied = occupied_scene.collision_checker()
    for p in [(4.0, 0.0, 1.0), (3.5, 1.2, 0.5), (5.5, 0.3, 1.8)]:  # beyond the measured free space
        assert not free.in_collision(p, LEVEL)
        assert occupied.in_collision(p, LEVEL)
    for p in [(0.0, 0.0, 1.0), (2.5, 1.0, 1.0), (-0.5, -0.5, 0.5)]:  # measured free
        assert not occupied.in_collision(p, LEVEL)
    (voxels,) = occupied_scene.obstacles
    volume = float(np.prod(voxels.high - voxels.low, axis=1).sum())
    box = (6.0 - (-1.0)) * (1.5 - (-1.0)) * (2.0 - 0.0)  # the known leaves' box
    measured_free = float(np.prod(FREE_HIGH - FREE_LOW)) - float(np.prod(BLOCK_HIGH - BLOCK_LOW))
    assert volume == pytest.approx(box - measured_free, rel=1e-9)  # all that is not measured free
    with pytest.raises(SceneError, match=r"obstacles\[0\]\.unknown: expected one of 'free', 'occupied', got 'maybe'"):
        load(tmp_path, 'type = "octomap"\nfile = "map.bt"\nunknown = "maybe"')


def test_the_map_is_placed_like_a_mesh(tmp_path: Path) -> None:
    """``position`` and ``rpy_deg``: the map turned 90 degrees about z and moved; a rotated map's boxes too."""
    write_map(tmp_path / "map.bt")
    moved = load(tmp_path, 'type = "octomap"\nfile = "map.bt"\nposition = [0.0, 0.5, 0.0]\nrpy_deg = [0.0, 0.0, 90.0]')
    checker = moved.collision_checker()
    # the block's centre (1, 0.2, 1) turned to (-0.2, 1, 1), then moved by 0.5 in y
    assert checker.in_collision((-0.2, 1.5, 1.0), LEVEL)
    assert not checker.in_collision((1.0, 0.2, 1.0), LEVEL)
    turned = load(tmp_path, 'type = "octomap"\nfile = "map.bt"\nrpy_deg = [0.0, 0.0, 30.0]')
    block = BoxObstacle(size=BLOCK_HIGH - BLOCK_LOW, position=_turned((1.0, 0.2, 1.0), 30), quaternion=_yaw(30))
    leaf = BoxObstacle(size=(RES,) * 3, position=_turned(FAR_LEAF, 30), quaternion=_yaw(30))
    same = CollisionChecker([block, leaf], ROBOT)
    rng = np.random.default_rng(3)
    for p in rng.uniform((-1, -1, 0), (6, 1.5, 2), (300, 3)):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        a, b = turned.collision_checker().check(p, q), same.check(p, q)
        assert a.collides == b.collides
        assert a.distance == pytest.approx(b.distance, abs=1e-9)


def _yaw(deg: float) -> tuple[float, float, float, float]:
    return (math.cos(math.radians(deg) / 2), 0.0, 0.0, math.sin(math.radians(deg) / 2))


def _turned(p: tuple | np.ndarray, deg: float) -> np.ndarray:
    c, s = math.cos(math.radians(deg)), math.sin(math.radians(deg))
    return np.array([c * p[0] - s * p[1], s * p[0] + c * p[1], p[2]])


def test_voxels_answer_as_the_same_boxes_given_one_by_one() -> None:
    """A voxel map of many cells and the box list of the same cells: the same collisions and distances."""
    rng = np.random.default_rng(11)
    cells = np.unique(rng.integers(0, 40, (3000, 3)), axis=0)
    low = cells * 0.05
    voxels = VoxelObstacle(low=low, high=low + 0.05)
    boxes = BoxObstacle.axis_aligned(np.full(low.shape, 0.05), low + 0.025)
    robot = RobotGeometry(box_size=(0.2, 0.2, 0.05))
    a, b = CollisionChecker([voxels], robot), CollisionChecker(boxes, robot)
    pa, pb = a.point_clearance(), PointClearance(boxes)
    collided = 0
    for _ in range(500):
        p = rng.uniform(-0.3, 2.3, 3)
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        ra, rb = a.check(p, q), b.check(p, q)
        assert ra.collides == rb.collides
        assert ra.distance == pytest.approx(rb.distance, abs=1e-9)
        assert pa(*p) == pytest.approx(pb(*p), abs=2e-9)  # a box list's point is FCL's sphere of 1 nm
        collided += ra.collides
    assert 50 < collided < 450


def test_export_writes_the_boxes_surface(octomap_file: Path, tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    """``kat scene --export``: a mesh of the leaves' boxes, their volume, without the sides boxes share."""
    scene_file = octomap_file.parent / "scene.toml"
    scene_file.write_text(scene_text(f'type = "octomap"\nfile = "{octomap_file.name}"'))
    out = tmp_path / "map.stl"
    assert main(["scene", str(scene_file), "--export", str(out)]) == 0
    assert "octomap" in capsys.readouterr().out
    mesh = trimesh.load(out, force="mesh")
    assert len(mesh.faces) == 24  # two boxes of 12 triangles
    assert mesh.volume == pytest.approx(0.4**3 + 0.1**3, rel=1e-6)
    lows = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]], dtype=float)  # a 2 x 2 slab of cubes
    slab = VoxelObstacle(low=lows, high=lows + 1).mesh()
    assert len(slab.faces) == 4 * 12 - 4 * 4 and slab.volume == pytest.approx(4.0)


def write_points(path: Path, points: np.ndarray) -> Path:
    if path.suffix == ".npy":
        np.save(path, points)
    elif path.suffix == ".ply":
        trimesh.PointCloud(points).export(path)
    elif path.name.endswith("ascii.pcd"):
        header = "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\n"
        header += f"WIDTH {len(points)}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {len(points)}\nDATA ascii\n"
        path.write_text(header + "\n".join(" ".join(f"{v:.6f}" for v in p) for p in points) + "\n")
    else:  # binary PCD with an extra field, as PCL writes intensity
        header = "# .PCD v0.7\nVERSION 0.7\nFIELDS x y z intensity\nSIZE 4 4 4 4\nTYPE F F F F\nCOUNT 1 1 1 1\n"
        header += f"WIDTH {len(points)}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {len(points)}\nDATA binary\n"
        data = np.column_stack([points, np.ones(len(points))]).astype(np.float32)
        path.write_bytes(header.encode() + data.tobytes())
    return path


POINTS = np.vstack(
    [
        cell_centres(BLOCK_LOW, BLOCK_HIGH),  # fills 4 x 4 x 4 voxels of 0.1 m: merged into one 0.4 m cube
        [[2.05, 0.95, 0.35], [2.06, 0.96, 0.31], [np.nan, 0.0, 0.0]],  # one voxel (twice), an invalid point
    ]
)


@pytest.mark.parametrize("name", ["cloud.npy", "cloud.ply", "cloud_ascii.pcd", "cloud_binary.pcd"])
def test_point_clouds_become_their_occupied_voxels(tmp_path: Path, name: str) -> None:
    write_points(tmp_path / name, POINTS)
    scene = load(tmp_path, f'type = "points"\nfile = "{name}"\nvoxel = 0.1')
    (voxels,) = scene.obstacles
    boxes = sorted(zip(voxels.low.tolist(), voxels.high.tolist(), strict=True))
    np.testing.assert_allclose(boxes, [[BLOCK_LOW, BLOCK_HIGH], [[2.0, 0.9, 0.3], [2.1, 1.0, 0.4]]], atol=1e-9)
    checker = scene.collision_checker()
    assert checker.in_collision((1.0, 0.2, 1.0), LEVEL) and not checker.in_collision((1.0, -0.2, 1.0), LEVEL)
    assert "points" in voxels.describe() and "66 points" in voxels.describe()


BAD_MAPS: dict[str, tuple[str, bytes | None, str]] = {
    # case: (obstacle table, file bytes or None for none, words of the message)
    "not an octomap": ('type = "octomap"\nfile = "m.bt"', b"hello\n", "is not an OctoMap file"),
    "empty file": ('type = "octomap"\nfile = "m.bt"', b"", "is not an OctoMap file"),
    "missing file": ('type = "octomap"\nfile = "nope.bt"', None, "map file not found"),
    "no data line": (
        'type = "octomap"\nfile = "m.bt"',
        b"# Octomap OcTree binary file\nid OcTree\nres 0.1\n",
        "no 'data'",
    ),
    "color .ot": (
        'type = "octomap"\nfile = "m.ot"',
        b"# Octomap OcTree file\nid ColorOcTree\nres 0.1\ndata\n",
        "ColorOcTree",
    ),
    "outside the folder": ('type = "octomap"\nfile = "../m.bt"', None, "outside the scene's folder"),
    "unknown field": ('type = "octomap"\nfile = "m.bt"\nvoxel = 0.1', None, "obstacles[0].voxel: unknown field"),
    "points without voxel": ('type = "points"\nfile = "p.npy"', None, "obstacles[0].voxel: missing required field"),
    "voxel not positive": ('type = "points"\nfile = "p.npy"\nvoxel = 0', None, "obstacles[0].voxel: must be > 0"),
    "points of the wrong shape": ('type = "points"\nfile = "p.npy"\nvoxel = 0.1', b"shape", "expected an (n, 3) array"),
    "points in an unknown format": (
        'type = "points"\nfile = "p.xyz"\nvoxel = 0.1',
        b"1 2 3\n",
        "expected a point cloud",
    ),
    "compressed pcd": (
        'type = "points"\nfile = "p.pcd"\nvoxel = 0.1',
        b"FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nPOINTS 1\nDATA binary_compressed\n",
        "binary_compressed is not read",
    ),
    "pcd without z": ('type = "points"\nfile = "p.pcd"\nvoxel = 0.1', b"FIELDS x y\nDATA ascii\n", "no x, y and z"),
    "short binary pcd": (
        'type = "points"\nfile = "p.pcd"\nvoxel = 0.1',
        b"FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nPOINTS 10\nDATA binary\n" + bytes(12),
        "10 points announced",
    ),
}


def bad_map_scene(folder: Path, case: str) -> Path:
    table, data, _ = BAD_MAPS[case]
    name = table.split('file = "')[1].split('"')[0]
    if data == b"shape":
        np.save(folder / name, np.zeros((4, 2)))
    elif data is not None:
        (folder / name).write_bytes(data)
    elif case in ("unknown field", "points without voxel", "voxel not positive"):
        write_map(folder / "m.bt")
        np.save(folder / "p.npy", POINTS[:3])
    scene = folder / "scene.toml"
    scene.write_text(scene_text(table))
    return scene


@pytest.mark.parametrize("case", sorted(BAD_MAPS))
def test_a_bad_map_is_one_line_and_exit_2(tmp_path: Path, case: str, capsys: pytest.CaptureFixture) -> None:
    folder = tmp_path / "scenes"
    folder.mkdir()
    write_map(tmp_path / "m.bt")  # beside the scene's folder, for the case that reaches outside it
    scene = bad_map_scene(folder, case)
    assert main(["scene", str(scene)]) == 2
    out, err = capsys.readouterr()
    lines = err.strip().splitlines()
    assert out == "" and len(lines) == 1, err
    assert str(scene) in lines[0] and "obstacles[0]" in lines[0] and BAD_MAPS[case][2] in lines[0]


def test_a_truncated_map_is_one_line_with_octomaps_words(tmp_path: Path, capfd: pytest.CaptureFixture) -> None:
    """OctoMap's own report (on the process's stderr, from C++) goes into the line, and nowhere else."""
    data = write_map(tmp_path / "full.bt").read_bytes()
    (tmp_path / "m.bt").write_bytes(data[: len(data) - 3])
    scene = tmp_path / "scene.toml"
    scene.write_text(scene_text('type = "octomap"\nfile = "m.bt"'))
    assert main(["scene", str(scene)]) == 2
    out, err = capfd.readouterr()
    lines = err.strip().splitlines()
    assert out == "" and len(lines) == 1, err
    assert "cannot read OctoMap file" in lines[0] and "mismatch" in lines[0]


def test_without_pyoctomap_the_line_names_the_extra(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    write_map(tmp_path / "m.bt")
    monkeypatch.setitem(sys.modules, "pyoctomap", None)  # import pyoctomap then raises ImportError
    with pytest.raises(
        SceneError, match=r"needs pyoctomap, of the optional extra maps: pip install 'kat_ompl\[maps\]'"
    ):
        load(tmp_path, 'type = "octomap"\nfile = "m.bt"')
