"""Trajectory files: one CSV row per state and a JSON description beside it.

``traj.csv`` has the header ``t,x,y,z,qw,qx,qy,qz,vx,vy,vz,wx,wy,wz,f1,f2,f3,f4,dt``
(SI units; quaternion body to world; ``v`` in the world frame, ``w`` in the
body frame; ``f1..f4`` the rotor thrusts applied from this row's state for
``dt`` seconds; the last row has zero thrusts and ``dt = 0``). ``traj.json``
holds the model (mass, inertia, arm length, torque coefficient, gravity
vector, thrust bounds, mixer), the robot's collision geometry, the scene
path, the seed, the stage timings and the window passages: enough for
another simulator to re-fly the path (``tests/test_cli_plan.py`` does).
Both files are written to a temporary file first and renamed, so a failed
run never leaves a half-written file.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import json
from pathlib import Path
from typing import Any

import numpy as np
from ompl import control as oc

from ..dynamics.spaces import state_to_array
from ..files import replacing

__all__ = ["HEADER", "Trajectory", "csv_text", "read_csv", "write_files"]


HEADER = ["t", "x", "y", "z", "qw", "qx", "qy", "qz", "vx", "vy", "vz", "wx", "wy", "wz", "f1", "f2", "f3", "f4", "dt"]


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


def read_csv(path: str | Path) -> Trajectory:
    """Read a trajectory CSV written by :func:`csv_text`."""
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    return Trajectory(states=data[:, 1:14], controls=data[:-1, 14:18], durations=data[:-1, 18])


def write_files(csv_path: Path, traj: Trajectory, meta: dict[str, Any]) -> Path:
    """Write ``csv_path`` and the JSON beside it (same stem); return the JSON path.

    Both go to temporary files first and are renamed only when both are
    complete, so a failure or an interruption leaves neither (never a CSV
    without its JSON).
    """
    json_path = csv_path.with_suffix(".json")
    meta = dict(meta, csv=csv_path.name)
    with replacing(csv_path) as csv_tmp, replacing(json_path) as json_tmp:
        csv_tmp.write_text(csv_text(traj))
        json_tmp.write_text(json.dumps(meta, indent=2) + "\n")
    return json_path
