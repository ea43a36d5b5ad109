"""Public indoor environments as kat scenes: 14 buildings from 7 public repositories (issue 20's building suite).

Each environment of :data:`ENVIRONMENTS` comes from a public GitHub repository (its licence is in the table
and in ``docs/benchmarks.md``) and becomes a scene file for the quadrotor, in one of two ways:

``omplapp``
    an OMPL.app problem (``resources/3D/<name>.cfg`` and its COLLADA environment, in inches) with the tables
    ``kat import omplapp`` makes (``kat_ompl.world.omplapp``: the mesh turned as OMPL.app turns it, bounds =
    the ``.cfg`` volume, start and goal = the ``.cfg`` positions, yaw = the ``.cfg`` rotation when its axis is
    vertical, else 0);
``sdf``
    a Gazebo world (or one model's ``model.sdf``) read by ``benchmarks/sdf_worlds.py``: every model's collision
    geometry (else its visual geometry) placed as the world places it, COLLADA scaled by its unit; bounds, start
    and goal are the table's, chosen by hand from a floor plan of the world at hover height, in two different rooms (the
    bounds stop below the top of the walls, so that no route leaves over them, and inside the outer walls).

The mesh is written as a binary STL in metres beside the scene (one open triangle mesh: the models are
surfaces and primitives together), which every run then reads much faster than the source files. Start and
goal are kept where the 0.50 x 0.50 x 0.12 m box is valid with at least 0.3 m clearance by the package's
collision checker; otherwise the nearest pose that is (searched on a 5 cm grid up to 1 m away) is used, and
the scene's comments say so. Then OMPL's geometric RRTConnect (the suite's feasibility reference, run as
``benchmarks/buildings.py`` runs it, in its own process with seed 1) must connect them within
``--check-time`` (30 s): the scene's last comment gives its route length beside the straight distance, and
whether the straight segment is blocked. An environment that fails a check leaves no scene file.

The repositories are not part of this one: clone each into one folder under its own name (``git clone
https://github.com/OWNER/NAME SRC/NAME``; ``--list`` prints the environments and their repositories) and keep
the output out of git (the default output folder ``benchmarks/public/`` is ignored)::

    python benchmarks/public_buildings.py SRC [--out benchmarks/public] [--envs aws_small_house,omplapp_home]

An environment whose repository is not under ``SRC`` is skipped with a message (``SRC`` may also be an
OMPL.app checkout itself, as this script's first version took). Each scene is loaded back with
``kat_ompl.load_scene`` before the script reports it.
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import trimesh

from kat_ompl.errors import KATError
from kat_ompl.files import write_atomic
from kat_ompl.world.buildings import MIN_CLEARANCE, ROBOT_BOX
from kat_ompl.world.collision import CollisionChecker
from kat_ompl.world.geometry import RobotGeometry, quaternion_from_rpy_deg
from kat_ompl.world.meshes import read_mesh, unit_argument
from kat_ompl.world.obstacles import MeshObstacle, Obstacle
from kat_ompl.world.omplapp import (
    DEFAULT_UNIT,
    ROTATION_NOTE,
    OmplappProblem,
    omplapp_scene,
    read_problem,
    scene_toml,
)
from kat_ompl.world.scene import Scene, load_scene

sys.path.insert(0, str(Path(__file__).resolve().parent))
from buildings import launch  # noqa: E402 - a sibling script, not a package
from sdf_worlds import read_world, world_mesh  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
DEFAULT_OUT = ROOT / "benchmarks" / "public"
SEARCH_STEP = 0.05
SEARCH_RADIUS = 1.0
CHECK_TIME = 30.0
"""RRTConnect's time [s] to connect start and goal before a scene is written."""

Vec3 = tuple[float, float, float]


@dataclass(frozen=True)
class Environment:
    """One public environment: where its files are and how it becomes a scene.

    Attributes
    ----------
    name : str
        The scene's name and file stem.
    repo : str
        The GitHub repository (``owner/name``) holding the files; cloned as ``SRC/name``.
    licence : str
        The repository's licence, as it states it.
    kind : str
        ``"omplapp"`` or ``"sdf"``.
    file : str
        Inside the repository: the ``.cfg``, or the world (or a ``model.sdf``).
    rooms : str
        Where start and goal are, in words.
    models : tuple of str
        Inside the repository: the folders of model folders (``GAZEBO_MODEL_PATH``) of an ``sdf`` world.
    low, high : 3 floats or None
        The scene's bounds [m] (``sdf``; an ``omplapp`` problem's come from its ``.cfg``).
    start, goal : 3 floats or None
        Hover positions [m], yaw 0 (``sdf``).
    skip_missing : bool
        Leave out the included models that are not in the repository (``sdf``; they are listed in the scene).
    """

    name: str
    repo: str
    licence: str
    kind: str
    file: str
    rooms: str
    models: tuple[str, ...] = ()
    low: Vec3 | None = None
    high: Vec3 | None = None
    start: Vec3 | None = None
    goal: Vec3 | None = None
    skip_missing: bool = False


def _omplapp(name: str, rooms: str) -> Environment:
    licence = "Rice University Software Distribution License"
    return Environment(f"omplapp_{name.lower()}", "ompl/omplapp", licence, "omplapp", f"{name}.cfg", rooms)


_GAZEBO_REPOS: dict[str, tuple[str, str, tuple[str, ...], bool]] = {
    "aws_house": ("aws-robotics/aws-robomaker-small-house-world", "MIT No Attribution (MIT-0)", ("models",), False),
    "aws_hospital": ("aws-robotics/aws-robomaker-hospital-world", "MIT No Attribution (MIT-0)", ("models",), True),
    "gazebo": ("osrf/gazebo_models", "CC BY 3.0 (the repository's LICENSE; author Nate Koenig)", (".",), False),
    "collection": (
        "leonhartyao/gazebo_models_worlds_collection",
        "GPL-3.0 (the collection); the office model is Clearpath Robotics' cpr_office_gazebo, BSD-3-Clause",
        ("models",),
        False,
    ),
    "pal": ("pal-robotics/pal_gazebo_worlds", "Apache-2.0", ("models",), True),
    "turtlebot3": ("ROBOTIS-GIT/turtlebot3_simulations", "Apache-2.0", ("turtlebot3_gazebo/models",), True),
}
"""Key -> the repository of Gazebo worlds, its licence, its model folders and whether models it lacks are skipped."""


def _sdf(name: str, key: str, file: str, rooms: str, low: Vec3, high: Vec3, start: Vec3, goal: Vec3) -> Environment:
    repo, licence, models, skip = _GAZEBO_REPOS[key]
    return Environment(name, repo, licence, "sdf", file, rooms, models, low, high, start, goal, skip)


ENVIRONMENTS = {
    e.name: e
    for e in (
        _omplapp("Home", "the .cfg's start and goal, rooms 10 m apart"),
        _omplapp("Apartment", "the .cfg's start and goal, two rooms of an apartment"),
        _omplapp("cubicles", "the .cfg's start and goal, an office floor of cubicles"),
        _sdf(
            "aws_small_house",
            "aws_house",
            "worlds/small_house.world",
            "bedroom (west) -> kitchen (east), across the living room",
            (-9.3, -5.5, 0.2),
            (9.3, 5.5, 2.7),
            (-6.5, -3.5, 1.2),
            (7.5, -2.5, 1.2),
        ),
        _sdf(
            "aws_hospital",
            "aws_hospital",
            "worlds/hospital.world",
            "a room by the north-west entrance -> a room on the west side, along the main corridor",
            (-12.4, -34.9, 0.2),
            (12.4, 21.8, 2.7),
            (-9.0, 13.5, 1.2),
            (-10.5, -1.5, 1.2),
        ),
        _sdf(
            "gazebo_willowgarage",
            "gazebo",
            "willowgarage/model.sdf",
            "the south-west wing (the bounds): an office -> the room east of it, through the corridor",
            (-9.0, -20.8, 0.2),
            (14.0, -5.0, 2.6),
            (1.25, -10.6, 1.2),
            (8.0, -10.0, 1.2),
        ),
        _sdf(
            "cpr_office",
            "collection",
            "worlds/office_cpr.world",
            "the south-west wing -> the north room, through the central offices",
            (-14.9, -12.1, 0.2),
            (28.9, 13.2, 2.3),
            (-7.0, -8.0, 1.2),
            (13.0, 9.0, 1.2),
        ),
        _sdf(
            "cpr_office_construction",
            "collection",
            "worlds/office_cpr_construction.world",
            "the same office under construction: the south-west wing -> the north room",
            (-14.9, -12.1, 0.2),
            (28.9, 13.2, 2.3),
            (-7.0, -8.0, 1.2),
            (13.0, 9.0, 1.2),
        ),
        _sdf(
            "pal_office",
            "pal",
            "worlds/pal_office.world",
            "a south-west office -> another south office, through the hall",
            (-14.4, -13.3, 0.2),
            (12.4, 11.3, 2.5),
            (-5.5, -9.0, 1.2),
            (2.0, -8.0, 1.2),
        ),
        _sdf(
            "pal_home",
            "pal",
            "worlds/home.world",
            "the north-west room -> the south room, through two doors",
            (-9.8, -13.9, 0.2),
            (5.3, 3.4, 2.3),
            (-8.5, 1.5, 1.2),
            (-1.0, -12.0, 1.2),
        ),
        _sdf(
            "pal_small_office",
            "pal",
            "worlds/small_office.world",
            "the north room -> the south room, through the door of the wall between them",
            (-5.0, -13.0, 0.2),
            (5.0, 2.0, 1.8),
            (3.5, 0.0, 1.0),
            (-3.0, -10.0, 1.0),
        ),
        _sdf(
            "pal_simple_office",
            "pal",
            "worlds/simple_office.world",
            "the south room -> the north room, through the door of the wall between them",
            (-5.0, -5.0, 0.2),
            (5.0, 10.0, 1.8),
            (-3.0, -2.0, 1.0),
            (3.0, 8.0, 1.0),
        ),
        _sdf(
            "pal_reemc_indoor",
            "pal",
            "worlds/reemc_indoor.world",
            "the large hall -> the inner room, through its door",
            (-9.3, -11.2, 0.2),
            (9.3, 5.4, 2.3),
            (-6.0, 2.0, 1.2),
            (0.0, -9.0, 1.2),
        ),
        _sdf(
            "turtlebot3_house",
            "turtlebot3",
            "turtlebot3_gazebo/worlds/turtlebot3_house.world",
            "the north-west room -> the south-east room",
            (-7.5, -5.3, 0.2),
            (7.5, 5.3, 2.3),
            (-6.2, 3.0, 1.2),
            (6.3, -3.0, 1.2),
        ),
    )
}
"""Scene name -> environment, in the suite's order."""


@dataclass
class Converted:
    """One converted environment: its scene file, its size and how it was made."""

    name: str
    scene: Path
    size: str
    notes: list[str] = field(default_factory=list)


def checkout(src: Path, repo: str) -> Path | None:
    """The clone of ``repo`` under ``src`` (``src/name``; ``src`` itself for an OMPL.app checkout), else None."""
    name = repo.split("/")[1]
    if (src / name).is_dir():
        return src / name
    if name == "omplapp" and ((src / "resources" / "3D").is_dir() or (src / "3D").is_dir()):
        return src
    return None


def yaw_deg(problem: OmplappProblem, which: str) -> float:
    """The ``.cfg`` rotation of ``start`` or ``goal`` as a yaw [deg] when its axis is vertical, else 0."""
    theta = problem.rotations.get(f"{which}.theta", 0.0)
    axis = np.array([problem.rotations.get(f"{which}.axis.{c}", 0.0) for c in "xyz"])
    norm = float(np.linalg.norm(axis))
    if norm == 0 or abs(abs(axis[2]) / norm - 1.0) > 1e-6:
        return 0.0
    return round((math.degrees(theta) * math.copysign(1.0, axis[2]) + 180.0) % 360.0 - 180.0, 3)


def hover_pose(
    checker: CollisionChecker, position: np.ndarray, yaw: float, low: np.ndarray, high: np.ndarray
) -> tuple[np.ndarray, str]:
    """``position`` when the level robot is clear there by :data:`MIN_CLEARANCE`, else the nearest such pose.

    Returns the pose and a note ("" when the position was kept).
    """
    q = quaternion_from_rpy_deg(0.0, 0.0, yaw)
    here = checker.clearance(position, q)
    if here >= MIN_CLEARANCE and np.all(position >= low) and np.all(position <= high):
        return position, ""
    n = round(SEARCH_RADIUS / SEARCH_STEP)
    steps = np.arange(-n, n + 1) * SEARCH_STEP
    offsets = np.array([(x, y, z) for x in steps for y in steps for z in steps if x * x + y * y + z * z <= 1.0])
    offsets = offsets[np.argsort(np.linalg.norm(offsets, axis=1), kind="stable")]
    for d in offsets:
        p = np.round(position + d, 4)
        if np.all(p >= low) and np.all(p <= high) and checker.clearance(p, q) >= MIN_CLEARANCE:
            note = (
                f"moved {np.linalg.norm(d):.2f} m from {np.round(position, 3).tolist()} (clearance {here:.3f} m "
                f"there) to {p.tolist()}"
            )
            return p, note
    raise SystemExit(f"public_buildings.py: no valid hover pose within {SEARCH_RADIUS} m of {position.tolist()}")


def _write_stl(mesh: trimesh.Trimesh, path: Path) -> trimesh.Trimesh:
    """Write ``mesh`` as a binary STL and return it as read back (float32 vertices, as every run reads it)."""
    encoded = mesh.export(file_type="stl")
    assert isinstance(encoded, bytes)
    write_atomic(path, encoded)
    loaded = trimesh.load(path, force="mesh")
    assert isinstance(loaded, trimesh.Trimesh)
    return loaded


def _from_omplapp(env: Environment, repo: Path, out: Path, unit: str | float) -> tuple[dict[str, Any], list[str]]:
    """The scene tables of an OMPL.app problem (start and goal as the ``.cfg`` has them) and comment lines."""
    resources = next((f for f in (repo / "resources" / "3D", repo / "3D", repo) if (f / env.file).exists()), None)
    if resources is None:
        raise SystemExit(f"public_buildings.py: {env.name}: {env.file} not found under {repo}")
    problem = read_problem(resources / env.file)
    data, comments, _ = omplapp_scene(problem, out / f"{env.name}.toml", unit, ROBOT_BOX)
    world = data["obstacles"][0]
    mesh = read_mesh("world", problem.world, world["unit"], world["up_axis"])
    stl = out / f"{env.name}_env.stl"
    _write_stl(mesh, stl)
    data["obstacles"] = [{"type": "mesh", "file": stl.name, **{k: v for k, v in world.items() if k == "rpy_deg"}}]
    for which in ("start", "goal"):
        data[which]["yaw_deg"] = yaw_deg(problem, which)
    comments = [
        *(line for line in comments if ROTATION_NOTE not in line),  # this script keeps a vertical rotation's yaw
        f"The mesh as {stl.name} in metres, z up; yaw = the .cfg rotation where its axis is vertical.",
    ]
    return data, comments


def _tables(env: Environment, obstacle: dict[str, Any]) -> dict[str, Any]:
    assert env.low is not None and env.high is not None and env.start is not None and env.goal is not None
    return {
        "name": env.name,
        "bounds": {"low": list(env.low), "high": list(env.high)},
        "robot": {"box": list(ROBOT_BOX)},
        "start": {"position": list(env.start), "yaw_deg": 0.0},
        "goal": {"position": list(env.goal), "yaw_deg": 0.0},
        "obstacles": [obstacle],
    }


def _from_sdf(env: Environment, repo: Path, out: Path) -> tuple[dict[str, Any], list[str]]:
    """The scene tables of a Gazebo world (its mesh written as STL beside the scene) and comment lines."""
    world = read_world(repo / env.file, [repo / m for m in env.models], skip_missing=env.skip_missing)
    parts = world.parts
    stl = out / f"{env.name}_env.stl"
    mesh = _write_stl(world_mesh(world), stl)
    collision = sum(p.role == "collision" for p in parts)
    comments = [
        f"Gazebo world {env.file} of github.com/{env.repo} ({env.licence}), read by benchmarks/sdf_worlds.py:",
        f"{len(parts)} geometries placed ({collision} collision, {len(parts) - collision} visual where a link has no",
        f"collision), {len(mesh.faces)} triangles, written as {stl.name} in metres, z up.",
    ]
    left_out = sorted({s.rsplit(": ", 1)[-1] for s in world.skipped})
    if world.skipped:
        missing = sorted({s.split("model://")[1].split(":")[0] for s in world.skipped if "folder not found" in s})
        comments.append(f"Left out: {len(world.skipped)} item(s) ({', '.join(left_out)}).")
        if missing:
            comments.append(f"Models not in the repository (Gazebo's own, or fetched by Gazebo): {', '.join(missing)}.")
    comments += [f"Read otherwise than written: {note}." for note in sorted(set(world.notes))]
    return _tables(env, {"type": "mesh", "file": stl.name}), comments


def _obstacles(data: dict[str, Any], out: Path) -> list[Obstacle]:
    """The scene's one mesh obstacle (beside the scene), for the pose search."""
    table = data["obstacles"][0]
    loaded = trimesh.load(out / table["file"], force="mesh")
    assert isinstance(loaded, trimesh.Trimesh)
    return [
        MeshObstacle(source_mesh=loaded, quaternion=quaternion_from_rpy_deg(*table.get("rpy_deg", (0.0, 0.0, 0.0))))
    ]


def convert(env: Environment, repo: Path, out: Path, unit: str | float, check_time: float) -> Converted:
    """Write ``out/<name>.toml`` and its mesh or map; return what was done.

    Raises
    ------
    SystemExit
        No valid hover pose near start or goal, or RRTConnect does not connect them in ``check_time``
        (nothing but the mesh or map is written).
    """
    if env.kind == "omplapp":
        data, comments = _from_omplapp(env, repo, out, unit)
    else:
        data, comments = _from_sdf(env, repo, out)
    checker = CollisionChecker(_obstacles(data, out), RobotGeometry(box_size=np.array(ROBOT_BOX)))
    low, high = np.array(data["bounds"]["low"]), np.array(data["bounds"]["high"])
    notes: list[str] = []
    for which in ("start", "goal"):
        yaw = data[which]["yaw_deg"]
        pose, note = hover_pose(checker, np.array(data[which]["position"], float), yaw, low, high)
        data[which] = {"position": [round(float(v), 6) for v in pose], "yaw_deg": yaw}
        clearance = checker.clearance(pose, quaternion_from_rpy_deg(0.0, 0.0, yaw))
        notes.append(f"{which} {note or 'as given'}, clearance {clearance:.3f} m")
    path = out / f"{env.name}.toml"
    text = scene_toml(data, [*comments, f"Start and goal: {env.rooms}; " + "; ".join(notes) + "."])
    scene = Scene.from_dict(tomllib.loads(text), path)
    write_atomic(path, text)
    with tempfile.TemporaryDirectory() as folder:  # RRTConnect in its own process, seeded as the suite's runs
        job = {"env": env.name, "seed": 1, "planner": "rrtconnect", "scene": str(path.resolve()), "time": check_time}
        route = launch({**job, "check_margin": 0.0, "folder": folder, "result": str(Path(folder) / "result.json")})
    if not route.get("solved"):
        path.unlink()
        why = route.get("error") or f"no route in {check_time:g} s"
        raise SystemExit(f"public_buildings.py: {env.name}: RRTConnect does not connect start and goal: {why}")
    straight = float(np.linalg.norm(scene.goal.position - scene.start.position))
    blocked = "blocked" if route["straight_blocked"] else "free"
    check = (
        f"RRTConnect (seed 1) connects them in {route['plan_time']:.2f} s: a route of {route['route_length']:.1f} m "
        f"for {straight:.1f} m straight (the straight segment is {blocked})."
    )
    write_atomic(path, text + f"# {check}\n")
    load_scene(path)  # validates bounds, poses and the mesh as every run reads them
    return Converted(env.name, path, f"{len(scene.mesh().faces)} triangles", [*notes, check])


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("src", type=Path, nargs="?", help="folder holding a clone of each repository, as SRC/NAME")
    p.add_argument("--out", type=Path, default=DEFAULT_OUT, help=f"output folder, default {DEFAULT_OUT}")
    p.add_argument("--envs", default=",".join(ENVIRONMENTS), help="comma-separated environments, default all")
    p.add_argument(
        "--unit", default=DEFAULT_UNIT, help=f"OMPL.app's model unit (m, cm, mm, inch), default {DEFAULT_UNIT}"
    )
    p.add_argument(
        "--check-time", type=float, default=CHECK_TIME, help=f"RRTConnect's time [s], default {CHECK_TIME:g}"
    )
    p.add_argument("--list", action="store_true", help="print the environments and their repositories, and stop")
    args = p.parse_args(argv)
    if args.list:
        for env in ENVIRONMENTS.values():
            print(f"{env.name}: https://github.com/{env.repo} {env.file} ({env.licence}); {env.rooms}")
        return 0
    if args.src is None:
        p.error("the folder of clones (SRC) is required")
    names = [n.strip() for n in args.envs.split(",") if n.strip()]
    unknown = [n for n in names if n not in ENVIRONMENTS]
    if unknown:
        p.error(f"--envs: unknown {unknown}; known: {', '.join(ENVIRONMENTS)}")
    args.out.mkdir(parents=True, exist_ok=True)
    for name in names:
        env = ENVIRONMENTS[name]
        repo = checkout(args.src, env.repo)
        if repo is None:
            print(f"{name}: skipped, no clone of {env.repo} at {args.src / env.repo.split('/')[1]}")
            continue
        try:
            done = convert(env, repo, args.out, unit_argument(args.unit), args.check_time)
        except KATError as exc:
            raise SystemExit(f"public_buildings.py: {name}: {exc}") from None
        scene = load_scene(done.scene)
        extent = " x ".join(f"{v:.2f}" for v in scene.bounds_high - scene.bounds_low)
        print(f"{done.name}: {done.scene} ({done.size}, bounds {extent} m); " + "; ".join(done.notes), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
