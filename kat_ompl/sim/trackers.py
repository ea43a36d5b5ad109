"""The controllers ``kat fly --controller NAME`` can fly a plan with: this package's, and RotorPy's ``SE3Control``.

``kat`` (the default) is :class:`~kat_ompl.sim.controller.TrackingController`
with :class:`~kat_ompl.sim.controller.TrackingGains`: the planned rotor
thrusts fed forward, geometric feedback, path following, the passage hold and
the wind observer.

``se3`` is RotorPy's own geometric controller
(``rotorpy.controllers.quadrotor_control.SE3Control``, Lee, Leok and
McClamroch 2010, with RotorPy's gains), as a user's autopilot would fly the
plan: it follows the plan's clock (no path following, no passage hold) through
RotorPy's flat-output interface, which takes a position, velocity,
acceleration and heading (jerk and snap are not used by it). From the
planned state and thrusts at each step (:class:`SE3Tracker`):

* ``x``, ``x_dot``: the planned position and velocity;
* ``x_ddot = f_r R_r e3 / m - g e3``: the planned acceleration, from the
  planned collective thrust ``f_r`` (fed ``thrust_lead`` ahead, as for
  ``kat``) and attitude ``R_r``; with no error ``SE3Control`` then asks for
  exactly the planned collective thrust and thrust axis;
* ``yaw``: the heading of the horizontal direction in the plane of the planned
  ``b1`` and ``b3`` axes, so that ``SE3Control``'s desired attitude is the
  planned one when its thrust axis is (the heading of ``b1`` where ``b2`` is
  vertical); ``yaw_dot``: the vertical part of the planned angular velocity in
  the world frame.

``SE3Control`` has no body-rate or moment feed-forward beyond ``yaw_dot``: a
plan's fast attitude manoeuvres reach it only through its attitude error. It
knows the nominal model (RotorPy parameters of the planning model), as ``kat``
does. Its rotor thrusts are sent as they are; the simulated rotors clip their
speeds to their range.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..dynamics.model import BODY_RATE, QUATERNION, VELOCITY, QuadrotorModel
from ..dynamics.rotations import quat_to_matrix
from ..errors import SimulationError
from .controller import E3, TrackingController, TrackingGains
from .vehicle import import_rotorpy, rotorpy_params

__all__ = ["CONTROLLERS", "SE3Tracker", "Tracker", "controller_record", "make_tracker", "se3_flat_output"]


CONTROLLERS = ("kat", "se3")
"""Names ``kat fly --controller`` takes; the first is the default."""


def se3_flat_output(model: QuadrotorModel, ref: np.ndarray, u_ref: np.ndarray) -> dict[str, Any]:
    """RotorPy's flat output for the planned state ``ref`` (13,) and rotor thrusts ``u_ref`` (4,) [N].

    Keys ``x`` [m], ``x_dot`` [m/s], ``x_ddot`` [m/s^2], ``x_dddot``, ``x_ddddot`` (zero), ``yaw``
    [rad] and ``yaw_dot`` [rad/s], as in the module docstring.
    """
    r_ref = quat_to_matrix(ref[QUATERNION])
    b1, b2, b3 = r_ref[:, 0], r_ref[:, 1], r_ref[:, 2]
    heading = np.cross(b2, E3)  # horizontal, in the plane of b1 and b3
    if float(np.linalg.norm(heading)) < 1e-6:
        heading = b1
    elif float(heading @ b1) < 0.0:
        heading = -heading
    accel = float(np.sum(u_ref)) * b3 / model.mass - model.gravity * E3
    return {
        "x": ref[0:3].copy(),
        "x_dot": ref[VELOCITY].copy(),
        "x_ddot": accel,
        "x_dddot": np.zeros(3),
        "x_ddddot": np.zeros(3),
        "yaw": math.atan2(float(heading[1]), float(heading[0])),
        "yaw_dot": float((r_ref @ ref[BODY_RATE])[2]),
    }


class SE3Tracker:
    """RotorPy's ``SE3Control`` fed the plan (module docstring).

    Parameters
    ----------
    model : QuadrotorModel
        The planning model; ``SE3Control`` gets its RotorPy parameters.
    """

    follows_path = False

    def __init__(self, model: QuadrotorModel) -> None:
        import_rotorpy()
        from rotorpy.controllers.quadrotor_control import SE3Control

        self.model = model
        self.control = SE3Control(rotorpy_params(model))

    def thrusts(self, s: np.ndarray, ref: np.ndarray, u_ref: np.ndarray, *unused: Any) -> tuple[float, ...]:
        """Rotor thrusts [N] ``SE3Control`` commands at state ``s`` (13,) for the plan ``ref``, ``u_ref``.

        Further arguments (:meth:`TrackingController.thrusts`'s predicted wrench and axis weight) are
        not used: ``SE3Control`` has no such inputs.
        """
        state = {"x": s[0:3], "v": s[VELOCITY], "q": np.r_[s[4:7], s[3]], "w": s[BODY_RATE]}
        out = self.control.update(0.0, state, se3_flat_output(self.model, ref, u_ref))
        return tuple(float(f) for f in out["cmd_motor_thrusts"])

    def record(self) -> dict[str, Any]:
        """Its gains, for ``fly.json``."""
        c = self.control
        return {
            "kp_pos": [float(k) for k in c.kp_pos],
            "kd_pos": [float(k) for k in c.kd_pos],
            "kp_att": float(c.kp_att),
            "kd_att": float(c.kd_att),
        }


Tracker = TrackingController | SE3Tracker
"""What a trial flies with: rotor thrusts from ``thrusts(s, ref, u_ref, external, axis_weight)``, and
whether it re-times the plan along its path (``follows_path``)."""


def make_tracker(name: str, model: QuadrotorModel, gains: TrackingGains, period: float) -> Tracker:
    """The controller called ``name`` (:data:`CONTROLLERS`) for a plan of ``model``, called every ``period`` [s].

    Raises
    ------
    SimulationError
        An unknown name (one line naming ``--controller`` and the names known).
    """
    if name == "kat":
        return TrackingController(model, gains, period)
    if name == "se3":
        return SE3Tracker(model)
    raise SimulationError(f"--controller: got {name!r}, known: {', '.join(CONTROLLERS)}")


def controller_record(name: str, model: QuadrotorModel, gains: TrackingGains) -> dict[str, Any]:
    """The controller's name, what it is, and its gains, as ``fly.json`` records them."""
    if name == "se3":
        details = SE3Tracker(model).record()
        what = "rotorpy.controllers.quadrotor_control.SE3Control (planned position, velocity, acceleration, heading)"
        return {"name": name, "type": what, "thrust_lead": gains.thrust_lead, **details}
    make_tracker(name, model, gains, 0.001)  # refuses an unknown name
    return {"name": name, "type": "TrackingController (planned thrusts fed forward)", **gains.as_dict()}
