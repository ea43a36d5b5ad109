"""Trajectory files: one CSV row per state and a JSON description beside it, written and read back checked.

``traj.csv`` has the header ``t,x,y,z,qw,qx,qy,qz,vx,vy,vz,wx,wy,wz,f1,f2,f3,f4,dt``
(SI units; quaternion body to world; ``v`` in the world frame, ``w`` in the
body frame; ``f1..f4`` the rotor thrusts applied from this row's state for
``dt`` seconds; the last row has zero thrusts and ``dt = 0``). ``traj.json``
holds the model (mass, inertia, arm length, torque coefficient, gravity
vector, thrust bounds, mixer), the robot's collision geometry, the scene
path, the seed, the stage times and the window passage times, plus what the
planner reports: enough for another simulator to re-fly the path
(``tests/test_cli_plan.py`` does).

A :class:`Plan` is the pair in memory; :func:`write_plan` writes it (both
files to temporary files first, renamed only when both are complete, so a
failed run never leaves a half-written file or a CSV without its JSON) and
:func:`read_plan` reads it back with its scene, raising
:class:`~kat_ompl.errors.TrajectoryError` that names the file and the field
for anything missing, malformed or cut off.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import json
import math
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from ompl import control as oc

from ..dynamics.model import QuadrotorModel
from ..dynamics.spaces import state_to_array
from ..errors import KATError, TrajectoryError
from ..files import replacing
from ..world.scene import Scene, load_scene

if TYPE_CHECKING:
    from ..planners.kat import KAT

__all__ = [
    "CONVENTIONS",
    "HEADER",
    "PASSAGE_KEY",
    "Plan",
    "Trajectory",
    "csv_text",
    "read_csv",
    "read_object",
    "read_plan",
    "robot_geometry",
    "write_plan",
]


HEADER = ["t", "x", "y", "z", "qw", "qx", "qy", "qz", "vx", "vy", "vz", "wx", "wy", "wz", "f1", "f2", "f3", "f4", "dt"]

CONVENTIONS = (
    "SI units; quaternion [w,x,y,z] body to world; v world frame; w body frame; "
    "z up, gravity -z; f1..f4 held for dt from the row's state"
)
"""The ``conventions`` text of every ``traj.json``."""

PASSAGE_KEY = "passage_times"
"""The JSON key of the window passage times; files of version 0.2.0 and older call it ``window_passage_times``."""

_OLD_PASSAGE_KEY = "window_passage_times"
_OWN_KEYS = ("csv", "scene", "scene_name", "seed", "model", "robot", "stage_times", PASSAGE_KEY, "conventions")
"""The JSON fields :class:`Plan` holds in its own attributes (or derives from the scene); the rest are ``details``."""


@dataclasses.dataclass(frozen=True)
class Trajectory:
    """A flown path.

    Attributes
    ----------
    states : (n, 13) float
    controls : (n - 1, 4) float
        Rotor thrusts [N] applied from ``states[k]`` for ``durations[k]``.
    durations : (n - 1,) float
        [s]
    """

    states: np.ndarray
    controls: np.ndarray
    durations: np.ndarray

    @property
    def times(self) -> np.ndarray:
        """(n,) float time of each state [s]."""
        return np.concatenate([[0.0], np.cumsum(self.durations)])

    @classmethod
    def from_path(cls, path: oc.PathControl) -> Trajectory:
        """Read an ``oc.PathControl`` of the quadrotor spaces."""
        n = path.getStateCount()
        states = np.array([state_to_array(path.getState(i)) for i in range(n)])
        controls = np.array([[path.getControl(k)[i] for i in range(4)] for k in range(n - 1)]).reshape(-1, 4)
        durations = np.array([path.getControlDuration(k) for k in range(n - 1)])
        return cls(states, controls, durations)


@dataclasses.dataclass(frozen=True, eq=False)
class Plan:
    """A planned flight: the trajectory, its scene and what ``traj.json`` says of it.

    Attributes
    ----------
    trajectory : Trajectory
    scene : Scene
        The scene planned in; its robot is the flight's robot.
    scene_path : Path
        The scene file (as read: the JSON's, found as :func:`read_plan` says, or the one given).
    model : QuadrotorModel
        The model the plan was made with (read from the JSON, not from the scene).
    passage_times : (m,) float
        Window passage times [s], in window order.
    seed : int or None
        The planner's seed.
    stage_times : dict of str to float
        Time of each planning stage [s].
    details : dict
        The JSON's other fields (``kat plan`` writes its report there: escape speeds, clearances,
        options; docs/usage.md).
    json_path : Path or None
        The ``traj.json`` read; ``None`` for a plan made in memory.
    """

    trajectory: Trajectory
    scene: Scene
    scene_path: Path
    model: QuadrotorModel
    passage_times: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0))
    seed: int | None = None
    stage_times: Mapping[str, float] = dataclasses.field(default_factory=dict)
    details: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    json_path: Path | None = None

    @classmethod
    def from_kat(cls, trajectory: Trajectory, planner: KAT, scene: Scene, scene_path: Path, seed: int) -> Plan:
        """The plan of ``planner``'s last solve, its report in ``details``, as ``kat plan --out`` writes it.

        Parameters
        ----------
        trajectory : Trajectory
            The solution path (``Trajectory.from_path(ss.getSolutionPath())``).
        planner : KAT
            The planner that found it: its report's passage and stage times, escape speeds, clearances
            and flight figures, its integration step and its options go into the plan.
        scene, scene_path, seed
            As the attributes of the same names.
        """
        r = planner.report
        details = {
            "integration": {"method": "classical RK4, thrusts held for dt", "step": planner.integration_step()},
            "escape_speeds": r.escape_speeds,
            "path_duration": r.path_duration,
            "lower_bound": r.lower_bound,
            "duration_ratio": r.duration_ratio,
            "safety_margin": r.safety_margin,
            "certified": r.certified,
            "min_clearance": r.min_clearance,
            "min_clearance_time": r.min_clearance_time,
            "certified_clearance": r.certified_clearance,
            "window_clearances": r.window_clearances,
            "max_speed": r.max_speed,
            "max_tilt_deg": r.max_tilt_deg,
            "consistency_max_mismatch": r.consistency_error,
            "kat_options": planner.settings(),
        }
        times = np.array(r.passage_times, dtype=float)
        return cls(trajectory, scene, scene_path, scene.model, times, seed, dict(r.stage_times), details)

    def json_fields(self) -> dict[str, Any]:
        """The contents of ``traj.json`` but the CSV's name."""
        clash = sorted(set(self.details) & set(_OWN_KEYS))
        if clash:
            raise ValueError(f"Plan.details may not hold the plan's own fields: {', '.join(clash)}")
        return {
            "scene": str(self.scene_path),
            "scene_name": self.scene.name,
            "seed": self.seed,
            "model": self.model.as_dict(),
            "robot": robot_geometry(self.scene),
            "stage_times": dict(self.stage_times),
            PASSAGE_KEY: [float(t) for t in self.passage_times],
            **self.details,
            "conventions": CONVENTIONS,
        }


def robot_geometry(scene: Scene) -> dict[str, Any]:
    """The ``robot`` field of ``traj.json``: the scene robot's box size [m], or its mesh file, the file's
    ``unit`` (metres per file unit) and ``up_axis`` as the scene gave them, and its ``scale``."""
    robot = scene.robot
    if robot.box_size is not None:
        return {"type": "box", "size": [float(v) for v in robot.box_size], "frame": "body, centred"}
    return {
        "type": "mesh",
        "file": str(robot.mesh_file),
        "unit": robot.unit,
        "up_axis": robot.up_axis,
        "scale": robot.scale,
        "frame": "body",
    }


def csv_text(traj: Trajectory) -> str:
    """The CSV file's text."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(HEADER)
    t = traj.times
    for k, s in enumerate(traj.states):
        if k < len(traj.controls):
            u, dt = traj.controls[k], traj.durations[k]
        else:
            u, dt = np.zeros(4), 0.0
        w.writerow([repr(float(v)) for v in (t[k], *s, *u, dt)])
    return buf.getvalue()


def write_plan(csv_path: Path, plan: Plan) -> Path:
    """Write ``plan`` as ``csv_path`` and the JSON beside it (same stem); return the JSON path.

    Both go to temporary files first and are renamed only when both are
    complete, so a failure or an interruption leaves neither (never a CSV
    without its JSON).

    Raises
    ------
    TypeError
        A value of ``plan.details`` that JSON cannot hold (nothing is written).
    """
    json_path = csv_path.with_suffix(".json")
    meta = dict(plan.json_fields(), csv=csv_path.name)
    with replacing(csv_path) as csv_tmp, replacing(json_path) as json_tmp:
        csv_tmp.write_text(csv_text(plan.trajectory))
        json_tmp.write_text(json.dumps(meta, indent=2) + "\n")
    return json_path


def _number(path: Path, line: int, column: str, cell: str) -> float:
    try:
        value = float(cell)
    except ValueError:
        raise TrajectoryError(f"{path}: line {line}: {column}: not a number: {cell!r}") from None
    if not math.isfinite(value):
        raise TrajectoryError(f"{path}: line {line}: {column}: not finite: {cell}")
    return value


def read_csv(path: str | Path) -> Trajectory:
    """Read a trajectory CSV written by :func:`write_plan`, checked.

    Raises
    ------
    TrajectoryError
        A missing or unreadable file, another header, a row of the wrong length (a file cut off in
        a row), a cell that is not a finite number, ``dt <= 0`` on a row but the last, a last row
        with ``dt != 0`` (a file cut off after a row), or a ``t`` that does not follow from the
        ``dt`` above it (rows missing). The message names the file, the line and the column.
    """
    path = Path(path)
    try:
        with open(path, encoding="utf-8", newline="") as f:
            lines = list(csv.reader(f))
    except OSError as exc:
        raise TrajectoryError(f"{path}: cannot read: {exc.strerror or exc}") from None
    except (UnicodeDecodeError, csv.Error):
        raise TrajectoryError(f"{path}: not a trajectory CSV (not text)") from None
    if not lines or lines[0] != HEADER:
        raise TrajectoryError(f"{path}: line 1: expected the header {','.join(HEADER)}")
    rows = []
    for line, cells in enumerate(lines[1:], start=2):
        if len(cells) != len(HEADER):
            raise TrajectoryError(
                f"{path}: line {line}: expected {len(HEADER)} values, got {len(cells)} (is the file cut off?)"
            )
        rows.append([_number(path, line, c, cell) for c, cell in zip(HEADER, cells, strict=True)])
    if len(rows) < 2:
        raise TrajectoryError(f"{path}: a trajectory needs at least 2 rows below the header, got {len(rows)}")
    data = np.array(rows)
    dt = data[:, -1]
    bad = np.flatnonzero(dt[:-1] <= 0.0)
    if len(bad):
        raise TrajectoryError(f"{path}: line {bad[0] + 2}: dt: must be > 0 on every row but the last, got {dt[bad[0]]}")
    if dt[-1] != 0.0:
        raise TrajectoryError(
            f"{path}: line {len(data) + 1}: dt: the last row must have dt = 0, got {dt[-1]} (is the file cut off?)"
        )
    traj = Trajectory(states=data[:, 1:14], controls=data[:-1, 14:18], durations=dt[:-1])
    off = np.flatnonzero(~np.isclose(data[:, 0], traj.times, rtol=1e-9, atol=1e-9))
    if len(off):
        k = off[0]
        raise TrajectoryError(
            f"{path}: line {k + 2}: t: {data[k, 0]} does not follow from the dt above it "
            f"({traj.times[k]}; rows missing?)"
        )
    return traj


def read_object(path: Path, what: str) -> dict[str, Any]:
    """The JSON object in ``path``; ``what`` says which file was expected (``"as written by kat fly --out"``).

    Raises
    ------
    TrajectoryError
        An unreadable file, not JSON, or not an object.
    """
    try:
        meta = json.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise TrajectoryError(f"{path}: cannot read: {exc.strerror or exc}") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise TrajectoryError(f"{path}: not valid JSON: {exc}") from None
    if not isinstance(meta, dict):
        raise TrajectoryError(f"{path}: expected a JSON object {what}")
    return meta


def _scene_file(json_path: Path, given: str) -> Path:
    """The scene file named in the JSON: as given (relative to the current folder), else beside the JSON."""
    path = Path(given)
    for candidate in (path, json_path.parent / path):
        if candidate.is_file():
            return candidate
    raise TrajectoryError(
        f"{json_path}: scene: file {given} not found (looked in the current folder and beside the JSON); "
        "give it with --scene"
    )


def _check_robot(json_path: Path, meta: dict[str, Any], scene: Scene) -> None:
    """The JSON's robot must be the scene's robot (the scene file may have changed since planning).

    A box robot: the same size. A mesh robot: a file of the same name, read with the same ``unit``,
    ``up_axis`` and ``scale`` (each compared when the JSON has it: files of version 0.2.0 and older
    have no ``unit`` or ``up_axis``).
    """
    robot = meta.get("robot")
    if not isinstance(robot, dict) or robot.get("type") not in ("box", "mesh"):
        return
    ours = robot_geometry(scene)
    if robot["type"] != ours["type"]:
        same = False
    elif ours["type"] == "box":
        size = robot.get("size")
        numbers = isinstance(size, list) and len(size) == 3 and all(_is_number(v) for v in size)
        same = numbers and bool(np.allclose(np.array(size, dtype=float), ours["size"]))
    else:
        same = Path(str(robot.get("file"))).name == Path(ours["file"]).name
        same = same and all(robot[k] == ours[k] for k in _MESH_READING if k in robot)
    if not same:
        raise TrajectoryError(
            f"{json_path}: robot: the flight's robot ({_robot_text(robot)}) is not the scene's robot "
            f"({_robot_text(ours)}); the scene file changed since planning"
        )


_MESH_READING = ("unit", "up_axis", "scale")
"""The fields of a mesh robot in ``traj.json`` that say how its file was read."""


def _robot_text(robot: Mapping[str, Any]) -> str:
    """A ``robot`` field of ``traj.json`` in a message: ``box [l, w, h]`` or ``mesh FILE, unit U, ...``."""
    if robot.get("type") == "box":
        return f"box {robot.get('size')}"
    return "mesh " + ", ".join(f"{k} {robot[k]}" for k in ("file", *_MESH_READING) if k in robot)


def _model(json_path: Path, raw: object) -> QuadrotorModel:
    names = [f.name for f in dataclasses.fields(QuadrotorModel)]
    if not isinstance(raw, dict) or any(n not in raw for n in names):
        raise TrajectoryError(f"{json_path}: model: expected the fields {', '.join(names)}")
    fields: dict[str, Any] = {n: tuple(raw[n]) if n == "inertia" else raw[n] for n in names}
    try:
        return QuadrotorModel(**fields)
    except (TypeError, KATError) as exc:
        raise TrajectoryError(f"{json_path}: model: {exc}") from None


def _is_number(v: object) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _passage_times(json_path: Path, meta: dict[str, Any]) -> np.ndarray:
    key = PASSAGE_KEY if PASSAGE_KEY in meta else _OLD_PASSAGE_KEY
    raw = meta.get(key, [])
    if not isinstance(raw, list) or not all(_is_number(t) for t in raw):
        raise TrajectoryError(f"{json_path}: {key}: expected a list of numbers [s]")
    return np.array(raw, dtype=float)


def read_plan(json_path: str | Path, scene_path: str | Path | None = None) -> Plan:
    """Read ``traj.json``, the CSV it names and the scene.

    Parameters
    ----------
    json_path : str or Path
        A JSON written by :func:`write_plan` (``kat plan --out``).
    scene_path : str or Path, optional
        The scene file; default the JSON's ``scene``, looked up relative to
        the current folder, then to the JSON's folder.

    Raises
    ------
    TrajectoryError
        A missing or malformed JSON or CSV (see :func:`read_csv`), a missing scene file, or a scene
        whose robot is not the flight's.
    SceneError
        A malformed scene file.
    """
    json_path = Path(json_path)
    meta = read_object(json_path, "as written by kat plan --out")
    for key in ("csv", "scene"):
        if not isinstance(meta.get(key), str) or not meta[key]:
            raise TrajectoryError(
                f"{json_path}: missing field {key!r} (is this a traj.json written by kat plan --out?)"
            )
    model = _model(json_path, meta.get("model"))
    passage_times = _passage_times(json_path, meta)
    seed = meta.get("seed")
    if seed is not None and (not isinstance(seed, int) or isinstance(seed, bool)):
        raise TrajectoryError(f"{json_path}: seed: expected an integer, got {seed!r}")
    stages = meta.get("stage_times", {})
    if not isinstance(stages, dict) or not all(_is_number(v) for v in stages.values()):
        raise TrajectoryError(f"{json_path}: stage_times: expected an object of numbers [s]")
    csv_path = json_path.parent / meta["csv"]
    if not csv_path.is_file():
        raise TrajectoryError(f"{json_path}: csv: cannot read its trajectory {csv_path}: no such file")
    traj = read_csv(csv_path)
    scene_file = Path(scene_path) if scene_path is not None else _scene_file(json_path, meta["scene"])
    scene = load_scene(scene_file)
    _check_robot(json_path, meta, scene)
    details = {k: v for k, v in meta.items() if k not in (*_OWN_KEYS, _OLD_PASSAGE_KEY)}
    return Plan(traj, scene, scene_file, model, passage_times, seed, stages, details, json_path)
