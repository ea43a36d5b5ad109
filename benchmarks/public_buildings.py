"""Public indoor environments as kat scenes: OMPL.app's Home, Apartment and cubicles (issue: buildings benchmark).

OMPL.app (github.com/ompl/omplapp) ships rigid-body problems in ``resources/3D``: an environment mesh
``<name>_env.dae`` (COLLADA from SketchUp) and a problem file ``<name>.cfg`` (start, goal, the volume the
robot may use). This script makes each into a scene file for the quadrotor with the tables
``kat import omplapp`` makes (``kat_ompl.world.omplapp``: the mesh in inches, turned as OMPL.app turns it,
bounds = the ``.cfg`` volume, start and goal = the ``.cfg`` positions as hover poses; ``pip install
'.[maps]'`` for COLLADA), with three changes for the benchmark:

* the mesh, read by the scene's own loader (``unit``, ``up_axis``), is written as a binary STL in metres
  beside the scene, which every run then reads much faster than the COLLADA file (an open mesh: the models
  are surfaces, not solids);
* the yaw of start and goal is the ``.cfg`` rotation when its axis is vertical, else 0;
* start and goal are kept where the 0.50 x 0.50 x 0.12 m box is valid with at least 0.3 m clearance by the
  package's collision checker; otherwise the nearest pose that is (searched on a 5 cm grid up to 1 m away)
  is used, and the script says so.

The OMPL.app files are not part of this repository: point the script at a checkout (or any folder holding
``resources/3D``, ``3D`` or the files themselves) and keep the output out of git (the default output
folder ``benchmarks/public/`` is meant to be ignored)::

    python benchmarks/public_buildings.py /tmp/omplapp [--out benchmarks/public] [--envs Home,Apartment]

Each scene is loaded back with ``kat_ompl.load_scene`` before the script reports it.
"""

from __future__ import annotations

import argparse
import math
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import trimesh

from kat_ompl.errors import KATError
from kat_ompl.files import write_atomic
from kat_ompl.world.buildings import MIN_CLEARANCE, ROBOT_BOX
from kat_ompl.world.collision import CollisionChecker
from kat_ompl.world.geometry import RobotGeometry, quaternion_from_rpy_deg
from kat_ompl.world.meshes import read_mesh, unit_argument
from kat_ompl.world.obstacles import MeshObstacle
from kat_ompl.world.omplapp import (
    DEFAULT_UNIT,
    ROTATION_NOTE,
    OmplappProblem,
    omplapp_scene,
    read_problem,
    scene_toml,
)
from kat_ompl.world.scene import load_scene

ROOT = Path(__file__).resolve().parent.parent
DEFAULT_OUT = ROOT / "benchmarks" / "public"
ENVIRONMENTS = {"Home": "Home.cfg", "Apartment": "Apartment.cfg", "cubicles": "cubicles.cfg"}
"""Environment name -> its problem file in ``resources/3D``."""
SEARCH_STEP = 0.05
SEARCH_RADIUS = 1.0


@dataclass
class Converted:
    """One converted environment: its scene file and how start and goal were found."""

    name: str
    scene: Path
    triangles: int
    notes: list[str]


def find_resources(root: Path) -> Path:
    """The folder holding the ``.cfg`` and ``_env.dae`` files: ``root/resources/3D``, ``root/3D`` or ``root``."""
    for folder in (root / "resources" / "3D", root / "3D", root):
        if (folder / "Home.cfg").exists() or any(folder.glob("*_env.dae")):
            return folder
    raise SystemExit(f"public_buildings.py: no OMPL.app resources (resources/3D/*.cfg, *_env.dae) under {root}")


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


def convert(name: str, resources: Path, out: Path, unit: str | float) -> Converted:
    """Write ``out/omplapp_<name>.toml`` and its mesh ``omplapp_<name>_env.stl``; return what was done."""
    cfg = resources / ENVIRONMENTS[name]
    problem = read_problem(cfg)
    scene_name = f"omplapp_{name.lower()}"
    path = out / f"{scene_name}.toml"
    data, comments, _ = omplapp_scene(problem, path, unit, ROBOT_BOX)
    world = data["obstacles"][0]
    mesh = read_mesh("world", problem.world, world["unit"], world["up_axis"])
    stl = out / f"{scene_name}_env.stl"
    encoded = mesh.export(file_type="stl")
    assert isinstance(encoded, bytes)
    write_atomic(stl, encoded)
    data["name"] = scene_name
    data["obstacles"] = [{"type": "mesh", "file": stl.name, **{k: v for k, v in world.items() if k == "rpy_deg"}}]
    loaded = trimesh.load(stl, force="mesh")
    assert isinstance(loaded, trimesh.Trimesh)
    checker = CollisionChecker([MeshObstacle(source_mesh=loaded)], RobotGeometry(box_size=np.array(ROBOT_BOX)))
    low, high = np.array(data["bounds"]["low"]), np.array(data["bounds"]["high"])
    notes: list[str] = []
    for which in ("start", "goal"):
        yaw = yaw_deg(problem, which)
        pose, note = hover_pose(checker, np.array(data[which]["position"]), yaw, low, high)
        data[which] = {"position": [round(float(v), 6) for v in pose], "yaw_deg": yaw}
        clearance = checker.clearance(pose, quaternion_from_rpy_deg(0.0, 0.0, yaw))
        notes.append(f"{which} {note or 'at the .cfg position'}, clearance {clearance:.3f} m")
    comments = [
        *(line for line in comments if ROTATION_NOTE not in line),  # this script keeps a vertical rotation's yaw
        f"Converted by benchmarks/public_buildings.py: the mesh as {stl.name} in metres, z up; yaw = the .cfg",
        "rotation where its axis is vertical; " + "; ".join(notes) + ".",
    ]
    write_atomic(path, scene_toml(data, comments))
    load_scene(path)  # validates bounds, poses and the mesh
    return Converted(scene_name, path, len(mesh.faces), notes)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("resources", type=Path, help="OMPL.app checkout or a folder with its resources/3D files")
    p.add_argument("--out", type=Path, default=DEFAULT_OUT, help=f"output folder, default {DEFAULT_OUT}")
    p.add_argument("--envs", default=",".join(ENVIRONMENTS), help="comma-separated environments, default all")
    p.add_argument("--unit", default=DEFAULT_UNIT, help=f"model unit (m, cm, mm, inch, metres), default {DEFAULT_UNIT}")
    args = p.parse_args(argv)
    resources = find_resources(args.resources)
    names = [n.strip() for n in args.envs.split(",") if n.strip()]
    unknown = [n for n in names if n not in ENVIRONMENTS]
    if unknown:
        raise SystemExit(f"public_buildings.py: --envs: unknown {unknown}; known: {', '.join(ENVIRONMENTS)}")
    args.out.mkdir(parents=True, exist_ok=True)
    for name in names:
        if not (resources / ENVIRONMENTS[name]).exists():
            print(f"{name}: skipped, {ENVIRONMENTS[name]} not in {resources}")
            continue
        try:
            done = convert(name, resources, args.out, unit_argument(args.unit))
        except KATError as exc:
            raise SystemExit(f"public_buildings.py: {exc}") from None
        scene = load_scene(done.scene)
        extent = " x ".join(f"{v:.2f}" for v in scene.bounds_high - scene.bounds_low)
        print(f"{done.name}: {done.scene} ({done.triangles} triangles, bounds {extent} m); " + "; ".join(done.notes))
    return 0


if __name__ == "__main__":
    sys.exit(main())
