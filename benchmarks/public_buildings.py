"""Public indoor environments as kat scenes: OMPL.app's Home, Apartment and cubicles (issue: buildings benchmark).

OMPL.app (github.com/ompl/omplapp) ships rigid-body problems in ``resources/3D``: an environment mesh
``<name>_env.dae`` (COLLADA from SketchUp) and a problem file ``<name>.cfg`` (start, goal, the volume the
robot may use). This script converts each into a scene file for the quadrotor:

* the mesh is read with trimesh (``pip install pycollada`` for COLLADA), turned z-up as OMPL.app sees it
  (Assimp's COLLADA loader rotates a ``Z_UP`` file by (x, y, z) -> (x, z, -y), and the ``.cfg`` coordinates
  are in that frame: the floors come out horizontal at z = 0 and the ``.cfg`` volume holds the mesh), scaled
  from inches to metres (SketchUp's unit; ``--unit``), cleaned of degenerate triangles and written as a
  binary STL beside the scene (an open mesh: the models are surfaces, not solids);
* the bounds are the ``.cfg`` volume, in metres;
* start and goal are hover poses at the ``.cfg`` start and goal positions (the yaw is the ``.cfg`` rotation
  when its axis is vertical, else 0), provided the 0.50 x 0.50 x 0.12 m box is valid there with at least
  0.3 m clearance by the package's collision checker; otherwise the nearest pose that is (searched on a
  5 cm grid up to 1 m away) is used, and the script says so.

The OMPL.app files are not part of this repository: point the script at a checkout (or any folder holding
``resources/3D``, ``3D`` or the files themselves) and keep the output out of git (the default output
folder ``benchmarks/public/`` is meant to be ignored)::

    python benchmarks/public_buildings.py /tmp/omplapp [--out benchmarks/public] [--envs Home,Apartment]

Each scene is loaded back with ``kat_ompl.load_scene`` before the script reports it.
"""

from __future__ import annotations

import argparse
import configparser
import importlib.util
import math
import re
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import trimesh

from kat_ompl.files import write_atomic
from kat_ompl.world.buildings import MIN_CLEARANCE, ROBOT_BOX
from kat_ompl.world.collision import CollisionChecker
from kat_ompl.world.geometry import RobotGeometry, quaternion_from_rpy_deg
from kat_ompl.world.obstacles import MeshObstacle
from kat_ompl.world.scene import load_scene

ROOT = Path(__file__).resolve().parent.parent
DEFAULT_OUT = ROOT / "benchmarks" / "public"
INCH = 0.0254
"""Metres per inch: the unit of OMPL.app's SketchUp models and of their ``.cfg`` files."""
ENVIRONMENTS = {"Home": "Home.cfg", "Apartment": "Apartment.cfg", "cubicles": "cubicles.cfg"}
"""Environment name -> its problem file in ``resources/3D``."""
UP_AXIS_ROTATION = {
    "Z_UP": np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]]),
    "X_UP": np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]),
    "Y_UP": np.eye(3),
}
"""Assimp's COLLADA up-axis correction (what OMPL.app applies when it loads a model), by ``<up_axis>``."""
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


def read_problem(cfg: Path) -> dict[str, str]:
    """The ``[problem]`` section of an OMPL.app problem file (its other sections repeat keys: read loosely)."""
    parser = configparser.ConfigParser(strict=False, interpolation=None)
    parser.read(cfg)
    return dict(parser["problem"])


def load_environment(dae: Path, unit: float) -> trimesh.Trimesh:
    """The environment mesh in metres, z up, in the frame of the ``.cfg`` coordinates."""
    if importlib.util.find_spec("collada") is None:
        raise SystemExit(f"public_buildings.py: reading {dae.name} needs pycollada: pip install pycollada")
    mesh = trimesh.load(dae, force="mesh")
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise SystemExit(f"public_buildings.py: {dae} holds no triangles")
    match = re.search(r"<up_axis>\s*(\w+)\s*</up_axis>", dae.read_text(errors="replace")[:20000])
    up = match.group(1) if match else "Y_UP"  # COLLADA's default
    transform = np.eye(4)
    transform[:3, :3] = UP_AXIS_ROTATION[up] * unit
    mesh.apply_transform(transform)
    mesh.update_faces(mesh.nondegenerate_faces())
    mesh.remove_unreferenced_vertices()
    return mesh


def yaw_deg(problem: dict[str, str], which: str) -> float:
    """The ``.cfg`` rotation of ``start`` or ``goal`` as a yaw [deg] when its axis is vertical, else 0."""
    theta = float(problem.get(f"{which}.theta", 0.0))
    axis = np.array([float(problem.get(f"{which}.axis.{c}", 0.0)) for c in "xyz"])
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


def _vec(values: np.ndarray | list[float]) -> str:
    return "[" + ", ".join(repr(round(float(v), 4) + 0.0) for v in values) + "]"


def convert(name: str, resources: Path, out: Path, unit: float) -> Converted:
    """Write ``out/omplapp_<name>.toml`` and its mesh ``omplapp_<name>_env.stl``; return what was done."""
    cfg = resources / ENVIRONMENTS[name]
    problem = read_problem(cfg)
    dae = resources / problem["world"].strip()
    mesh = load_environment(dae, unit)
    scene_name = f"omplapp_{name.lower()}"
    stl = out / f"{scene_name}_env.stl"
    data = mesh.export(file_type="stl")
    assert isinstance(data, bytes)
    write_atomic(stl, data)
    loaded = trimesh.load(stl, force="mesh")
    assert isinstance(loaded, trimesh.Trimesh)
    checker = CollisionChecker([MeshObstacle(source_mesh=loaded)], RobotGeometry(box_size=np.array(ROBOT_BOX)))
    low = np.array([float(problem[f"volume.min.{c}"]) for c in "xyz"]) * unit
    high = np.array([float(problem[f"volume.max.{c}"]) for c in "xyz"]) * unit
    notes: list[str] = []
    poses = {}
    for which in ("start", "goal"):
        position = np.array([float(problem[f"{which}.{c}"]) for c in "xyz"]) * unit
        yaw = yaw_deg(problem, which)
        pose, note = hover_pose(checker, position, yaw, low, high)
        poses[which] = (pose, yaw)
        clearance = checker.clearance(pose, quaternion_from_rpy_deg(0.0, 0.0, yaw))
        notes.append(f"{which} {note or 'at the .cfg position'}, clearance {clearance:.3f} m")
    text = [
        f"# OMPL.app's {name} environment ({cfg.name}, {dae.name}) for the quadrotor, converted by",
        "# benchmarks/public_buildings.py: mesh z-up in metres (from inches), bounds = the .cfg volume,",
        "# start and goal = the .cfg positions as hover poses (" + "; ".join(notes) + ").",
        f'name = "{scene_name}"',
        "",
        "[bounds]",
        f"low = {_vec(low)}",
        f"high = {_vec(high)}",
        "",
        "[robot]",
        f"box = {_vec(list(ROBOT_BOX))}",
    ]
    for which, (pose, yaw) in poses.items():
        text += ["", f"[{which}]", f"position = {_vec(pose)}", f"yaw_deg = {yaw!r}"]
    text += ["tolerance = 0.25", "", "[[obstacles]]", 'type = "mesh"', f'file = "{stl.name}"']
    path = out / f"{scene_name}.toml"
    write_atomic(path, "\n".join(text) + "\n")
    load_scene(path)  # validates bounds, poses and the mesh
    return Converted(scene_name, path, len(mesh.faces), notes)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("resources", type=Path, help="OMPL.app checkout or a folder with its resources/3D files")
    p.add_argument("--out", type=Path, default=DEFAULT_OUT, help=f"output folder, default {DEFAULT_OUT}")
    p.add_argument("--envs", default=",".join(ENVIRONMENTS), help="comma-separated environments, default all")
    p.add_argument("--unit", type=float, default=INCH, help="metres per model unit, default 0.0254 (inch)")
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
        done = convert(name, resources, args.out, args.unit)
        scene = load_scene(done.scene)
        extent = " x ".join(f"{v:.2f}" for v in scene.bounds_high - scene.bounds_low)
        print(f"{done.name}: {done.scene} ({done.triangles} triangles, bounds {extent} m); " + "; ".join(done.notes))
    return 0


if __name__ == "__main__":
    sys.exit(main())
