"""The planning model mapped onto a RotorPy multirotor, and one fixed-step integration of RotorPy's dynamics.

RotorPy (Folk et al., "RotorPy: A Python-based Multirotor Simulator with
Aerodynamics for Education and Research", 2023; ``pip install rotorpy``) is
z-up like this package, with the quaternion stored ``[x, y, z, w]`` (scalar
last, body to world, as ``scipy.spatial.transform.Rotation``), the velocity in
the world frame and the body rates in the body frame. Its state is a dict
``x, v, q, w, wind, rotor_speeds``.

The mapping (:func:`rotorpy_params`), checked by ``tests/test_fly.py``:

* mass and the diagonal inertia as they are;
* rotor ``i`` at this package's ``rotor_positions[i]`` (a "+" frame: rotor 1
  on ``+b1``, 2 on ``-b2``, 3 on ``-b1``, 4 on ``+b2``), thrust along ``+b3``;
* RotorPy's yaw torque is ``rotor_directions[i] * k_m * omega_i^2``; this
  model's is ``+c f`` for rotors 1 and 3 and ``-c f`` for 2 and 4, so
  ``rotor_directions = [1, -1, 1, -1]`` and ``k_m = c k_eta``; with these,
  RotorPy's allocation matrix ``f_to_TM`` equals :attr:`QuadrotorModel.mixer`;
* ``k_eta = max_thrust / omega_max^2`` with ``omega_max`` = 838 rad/s (the
  RotorS Hummingbird's maximum rotor speed, for which ``k_eta`` = 8.544e-6 N
  s^2 is RotorS's motor constant), and ``omega_min = sqrt(min_thrust / k_eta)``;
* the motor time constant ``tau_m`` [s]: 0 means ideal motors (the rotor speed
  is set to the command at every control step, as the planning model assumes);
* aerodynamics off unless asked for; when on, RotorPy's own Hummingbird
  coefficients (parasitic drag ``c_D``, rotor drag ``k_d``, induced inflow
  ``k_z``, translational lift ``k_h``), which the planning model ignores.

Integration: RotorPy's ``Multirotor.step`` calls ``scipy.integrate.solve_ivp``
once per step, about 2 ms of CPU per 1 ms step, which would make a 90 s flight
take three minutes. :func:`rk4_step` integrates RotorPy's own state derivative
(``Multirotor._s_dot_fn``: the same forces, moments, drag and motor model)
with one classical Runge-Kutta step instead, about 0.2 ms per step, and
renormalizes the quaternion as ``step`` does.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..dynamics.model import BODY_RATE, POSITION, VELOCITY, QuadrotorModel
from ..errors import SimulationError

__all__ = [
    "HUMMINGBIRD_AERO",
    "ROTOR_SPEED_MAX",
    "from_rotorpy",
    "import_rotorpy",
    "make_vehicle",
    "rk4_step",
    "rotorpy_params",
    "to_rotorpy",
]


ROTOR_SPEED_MAX = 838.0
"""Rotor speed at ``max_thrust`` [rad/s] (RotorS Hummingbird)."""

HUMMINGBIRD_AERO = {"c_Dx": 0.5e-2, "c_Dy": 0.5e-2, "c_Dz": 1e-2, "k_d": 1.19e-4, "k_z": 2.32e-4, "k_h": 3.39e-3}
"""RotorPy 3.0's Hummingbird aerodynamic coefficients (``rotorpy.vehicles.hummingbird_params``)."""


def import_rotorpy() -> Any:
    """The ``rotorpy.vehicles.multirotor`` module, or a one-line :class:`SimulationError` if RotorPy is missing."""
    try:
        from rotorpy.vehicles import multirotor
    except ImportError:
        raise SimulationError("kat fly needs RotorPy: pip install 'kat_ompl[sim]' (or pip install rotorpy)") from None
    return multirotor


def rotorpy_params(
    model: QuadrotorModel,
    mass: float | None = None,
    inertia: tuple[float, float, float] | None = None,
    motor_time_constant: float = 0.0,
    aerodynamics: bool = False,
    rotor_speed_max: float = ROTOR_SPEED_MAX,
) -> dict[str, Any]:
    """RotorPy ``quad_params`` for a vehicle built like ``model``.

    Parameters
    ----------
    model : QuadrotorModel
        The planning model (geometry, thrust bounds, torque coefficient).
    mass : float, optional
        The simulated vehicle's mass [kg] (default ``model.mass``; a disturbance draws another).
    inertia : (3,) float, optional
        Its diagonal inertia [kg m^2] (default ``model.inertia``).
    motor_time_constant : float
        First-order rotor speed lag [s]; 0 for ideal motors.
    aerodynamics : bool
        Whether RotorPy's Hummingbird drag and lift coefficients apply (else all zero).
    rotor_speed_max : float
        Rotor speed giving ``model.max_thrust`` [rad/s].

    Returns
    -------
    dict
        Keys as in ``rotorpy.vehicles.hummingbird_params.quad_params``.
    """
    jx, jy, jz = model.inertia if inertia is None else inertia
    k_eta = model.max_thrust / rotor_speed_max**2
    aero = HUMMINGBIRD_AERO if aerodynamics else dict.fromkeys(HUMMINGBIRD_AERO, 0.0)
    positions = model.rotor_positions
    return {
        "mass": float(model.mass if mass is None else mass),
        "Ixx": float(jx),
        "Iyy": float(jy),
        "Izz": float(jz),
        "Ixy": 0.0,
        "Iyz": 0.0,
        "Ixz": 0.0,
        "num_rotors": 4,
        "rotor_radius": 0.1,
        "rotor_pos": {f"r{i + 1}": positions[i].copy() for i in range(4)},
        "rotor_directions": np.array([1.0, -1.0, 1.0, -1.0]),
        "rI": np.zeros(3),
        **aero,
        "k_flap": 0.0,
        "k_eta": k_eta,
        "k_m": model.torque_coefficient * k_eta,
        # RotorPy divides by tau_m; an infinite one freezes the rotor speed between the steps that set it
        "tau_m": motor_time_constant if motor_time_constant > 0 else math.inf,
        "rotor_speed_min": math.sqrt(model.min_thrust / k_eta),
        "rotor_speed_max": rotor_speed_max,
        "motor_noise_std": 0.0,
    }


def make_vehicle(params: dict[str, Any], aerodynamics: bool) -> Any:
    """A ``rotorpy.vehicles.multirotor.Multirotor`` commanded by rotor speeds, without ground contact."""
    multirotor = import_rotorpy()
    return multirotor.Multirotor(params, control_abstraction="cmd_motor_speeds", aero=aerodynamics)


def to_rotorpy(s: np.ndarray, rotor_speeds: np.ndarray, wind: np.ndarray) -> np.ndarray:
    """RotorPy's packed state ``[x v q(xyzw) w wind rotor_speeds]`` (20,) from a state ``[x q(wxyz) v w]`` (13,)."""
    out = np.empty(20)
    out[0:3] = s[POSITION]
    out[3:6] = s[VELOCITY]
    out[6:9] = s[4:7]  # the quaternion's vector part, then its scalar part
    out[9] = s[3]
    out[10:13] = s[BODY_RATE]
    out[13:16] = wind
    out[16:20] = rotor_speeds
    return out


def from_rotorpy(r: np.ndarray) -> np.ndarray:
    """The state ``[x y z qw qx qy qz vx vy vz wx wy wz]`` (13,) of RotorPy's packed state (20,)."""
    return np.concatenate([r[0:3], r[9:10], r[6:9], r[3:6], r[10:13]])


def rk4_step(vehicle: Any, r: np.ndarray, cmd_speeds: np.ndarray, h: float) -> np.ndarray:
    """One Runge-Kutta step of RotorPy's dynamics.

    Parameters
    ----------
    vehicle : rotorpy.vehicles.multirotor.Multirotor
    r : (20,) float
        Packed RotorPy state; its wind entries are held over the step.
    cmd_speeds : (4,) float
        Commanded rotor speeds [rad/s] (clipped to the rotor's range, as ``Multirotor.step`` does).
    h : float
        Step [s].

    Returns
    -------
    (20,) float
        The state after ``h``, quaternion renormalized, rotor speeds clipped.
    """
    cmd = np.clip(cmd_speeds, vehicle.rotor_speed_min, vehicle.rotor_speed_max)
    f = vehicle._s_dot_fn
    k1 = f(0.0, r, cmd)
    k2 = f(0.0, r + 0.5 * h * k1, cmd)
    k3 = f(0.0, r + 0.5 * h * k2, cmd)
    k4 = f(0.0, r + h * k3, cmd)
    out = r + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    out[6:10] /= np.linalg.norm(out[6:10])
    out[16:20] = np.clip(out[16:20], vehicle.rotor_speed_min, vehicle.rotor_speed_max)
    return out
