"""The quadrotor rigid-body model: parameters, rotor mixer, equations of motion, RK4.

Conventions (``docs/model.md``): world frame z-up, gravity along ``-z``; body
frame with thrust along ``+b3``; state vector
``s = [x y z qw qx qy qz vx vy vz wx wy wz]`` with the quaternion rotating body
to world (scalar first), the linear velocity in the world frame and the angular
velocity in the body frame; SI units throughout.

The paper (Guo et al., "A Kinodynamic Aggressive Trajectory Planner for Narrow
Passages", section "Dynamic model", after Loianno et al. 2017) writes the model
z-down. Here it is z-up: the body frame is the paper's one turned by 180° about
``b1``, so with the rotors in the same places (rotor 1 on ``+b1``, rotor 3 on
``-b1``, rotor 2 on the paper's ``+b2`` which is ``-b2`` here, rotor 4 opposite)
the rows of ``M2`` and ``M3`` of the paper's mixer change sign.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterator

import numpy as np

from ..errors import DynamicsError
from ..typed import Vector

__all__ = [
    "BODY_RATE",
    "CONTROL_DIM",
    "DEFAULT_INTEGRATION_STEP",
    "POSITION",
    "QUATERNION",
    "VELOCITY",
    "QuadrotorModel",
    "STATE_DIM",
    "derivative",
    "integrate",
    "integrate_pieces",
    "rk4_step",
]


STATE_DIM = 13
"""A state is ``(x, y, z, qw, qx, qy, qz, vx, vy, vz, wx, wy, wz)``: these slices name its parts."""
POSITION = slice(0, 3)
"""Position [m], world frame."""
QUATERNION = slice(3, 7)
"""Attitude quaternion ``[w, x, y, z]``, body to world."""
VELOCITY = slice(7, 10)
"""Linear velocity [m/s], world frame."""
BODY_RATE = slice(10, 13)
"""Body rate [rad/s], body frame."""
DEFAULT_INTEGRATION_STEP = 0.005
"""RK4 step [s] of the propagator and of KAT's rollouts unless one is given."""
CONTROL_DIM = 4


@dataclasses.dataclass(frozen=True)
class QuadrotorModel:
    """Physical parameters of a quadrotor.

    Defaults are the AscTec Hummingbird as modelled in the RotorS simulator
    (Furrer et al., "RotorS - A Modular Gazebo MAV Simulator Framework", 2016,
    ``hummingbird.xacro``): body 0.68 kg plus four 0.009 kg rotors, arm 0.17 m,
    inertia diag(0.007, 0.007, 0.012) kg m^2, moment constant 0.016 m, motor
    constant 8.54858e-6 N s^2 and maximum rotor speed 838 rad/s, which gives
    6.0 N per rotor and a thrust-to-weight ratio of 3.4.

    Attributes
    ----------
    mass : float
        Total mass [kg].
    inertia : (3,) float
        Diagonal of the inertia matrix in the body frame [kg m^2].
    arm_length : float
        Distance ``d`` from the centre to each rotor axis [m].
    torque_coefficient : float
        ``c``: yaw reaction torque per newton of rotor thrust [m].
    gravity : float
        Magnitude of gravity [m/s^2], acting along ``-z`` of the world.
    min_thrust, max_thrust : float
        Bounds on each rotor's thrust [N].
    """

    mass: float = 0.716
    inertia: tuple[float, float, float] = (0.007, 0.007, 0.012)
    arm_length: float = 0.17
    torque_coefficient: float = 0.016
    gravity: float = 9.81
    min_thrust: float = 0.0
    max_thrust: float = 6.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "inertia", tuple(float(v) for v in self.inertia))
        checks = {
            "mass": self.mass,
            "arm_length": self.arm_length,
            "torque_coefficient": self.torque_coefficient,
            "gravity": self.gravity,
            "max_thrust": self.max_thrust,
        }
        for name, value in checks.items():
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise DynamicsError(f"model.{name}: must be a finite number > 0, got {value!r}")
        if len(self.inertia) != 3 or not all(math.isfinite(v) and v > 0 for v in self.inertia):
            raise DynamicsError(f"model.inertia: must be three finite numbers > 0, got {self.inertia!r}")
        if not (math.isfinite(self.min_thrust) and 0 <= self.min_thrust < self.max_thrust):
            raise DynamicsError(
                f"model.min_thrust: must be finite with 0 <= min_thrust < max_thrust "
                f"({self.max_thrust}), got {self.min_thrust!r}"
            )
        if 4 * self.max_thrust <= self.mass * self.gravity:
            raise DynamicsError(
                f"model.max_thrust: 4 x {self.max_thrust} N cannot lift "
                f"{self.mass} kg x {self.gravity} m/s^2; the quadrotor could not hover"
            )
        if 4 * self.min_thrust >= self.mass * self.gravity:
            raise DynamicsError(
                f"model.min_thrust: 4 x {self.min_thrust} N exceeds the weight; the quadrotor could not hover"
            )

    @property
    def hover_thrust(self) -> float:
        """Thrust of each rotor at hover [N]."""
        return self.mass * self.gravity / 4.0

    @property
    def thrust_to_weight(self) -> float:
        """Ratio of the maximum total thrust to the weight."""
        return 4.0 * self.max_thrust / (self.mass * self.gravity)

    @property
    def mixer(self) -> np.ndarray:
        """(4, 4) float: ``[f, M1, M2, M3] = mixer @ [f1, f2, f3, f4]`` (z-up body frame)."""
        d, c = self.arm_length, self.torque_coefficient
        return np.array([[1.0, 1.0, 1.0, 1.0], [0.0, -d, 0.0, d], [-d, 0.0, d, 0.0], [c, -c, c, -c]])

    @property
    def rotor_positions(self) -> np.ndarray:
        """(4, 3) float: rotor centres in the body frame [m] (rotor 2 on ``-b2``, rotor 4 on ``+b2``)."""
        d = self.arm_length
        return np.array([[d, 0, 0], [0, -d, 0], [-d, 0, 0], [0, d, 0]], dtype=float)

    def wrench(self, thrusts: Vector) -> tuple[float, float, float, float]:
        """Total thrust and body moments ``(f, M1, M2, M3)`` from rotor thrusts ``(f1..f4)``."""
        f1, f2, f3, f4 = thrusts
        d, c = self.arm_length, self.torque_coefficient
        return (f1 + f2 + f3 + f4, d * (f4 - f2), d * (f3 - f1), c * (f1 - f2 + f3 - f4))

    def rotor_thrusts(self, f: float, m1: float, m2: float, m3: float) -> tuple[float, float, float, float]:
        """Inverse of :meth:`wrench` (no saturation)."""
        d, c = self.arm_length, self.torque_coefficient
        a, b, y = m1 / (2 * d), m2 / (2 * d), m3 / (4 * c)
        q = f / 4.0
        return (q - b + y, q - a - y, q + b + y, q + a - y)

    def as_dict(self) -> dict[str, object]:
        """Plain description for trajectory files: parameters, gravity vector and mixer."""
        out: dict[str, object] = dataclasses.asdict(self)
        out["inertia"] = list(self.inertia)
        out["gravity_vector"] = [0.0, 0.0, -self.gravity]
        out["mixer"] = self.mixer.tolist()
        out["mixer_order"] = "[f, M1, M2, M3] = mixer @ [f1, f2, f3, f4]"
        out["rotor_positions"] = self.rotor_positions.tolist()
        return out


def derivative(model: QuadrotorModel, s: Vector, u: Vector) -> list[float]:
    """Time derivative of the state under constant rotor thrusts.

    Parameters
    ----------
    model : QuadrotorModel
    s : (13,) float
        State ``[x y z qw qx qy qz vx vy vz wx wy wz]``.
    u : (4,) float
        Rotor thrusts ``f1..f4`` [N] (not clipped here).

    Returns
    -------
    list of 13 float
        ``ds/dt``: ``p' = v``, ``v' = (f/m) R e3 - g e3``, ``q' = q (x) (0, w) / 2``,
        ``J w' = M - w x J w``.
    """
    return _rates(s, *_constants(model, u))


_Constants = tuple[float, float, float, float, float, float, float, float]


def _constants(model: QuadrotorModel, u: Vector) -> _Constants:
    """What :func:`_rates` needs, as Python floats: ``(f/m, M1, M2, M3, Jx, Jy, Jz, g)`` of the model and thrusts."""
    f, m1, m2, m3 = model.wrench([float(v) for v in u])
    jx, jy, jz = model.inertia
    return f / model.mass, m1, m2, m3, jx, jy, jz, model.gravity


def _rates(
    s: Vector, a: float, m1: float, m2: float, m3: float, jx: float, jy: float, jz: float, g: float
) -> list[float]:
    """:func:`derivative` with the wrench and the model's constants worked out once per step."""
    _, _, _, qw, qx, qy, qz, vx, vy, vz, wx, wy, wz = s
    # R e3 (third column of the rotation matrix of q)
    b3x = 2.0 * (qx * qz + qw * qy)
    b3y = 2.0 * (qy * qz - qw * qx)
    b3z = 1.0 - 2.0 * (qx * qx + qy * qy)
    return [
        vx,
        vy,
        vz,
        0.5 * (-qx * wx - qy * wy - qz * wz),
        0.5 * (qw * wx + qy * wz - qz * wy),
        0.5 * (qw * wy + qz * wx - qx * wz),
        0.5 * (qw * wz + qx * wy - qy * wx),
        a * b3x,
        a * b3y,
        a * b3z - g,
        (m1 - (jz - jy) * wy * wz) / jx,
        (m2 - (jx - jz) * wz * wx) / jy,
        (m3 - (jy - jx) * wx * wy) / jz,
    ]


def rk4_step(model: QuadrotorModel, s: Vector, u: Vector, h: float) -> list[float]:
    """One classical Runge-Kutta step of length ``h`` (negative for backward time); renormalizes q."""
    return _rk4(s, _constants(model, u), h)


def _rk4(s: Vector, c: _Constants, h: float) -> list[float]:
    """:func:`rk4_step` given :func:`_constants`.

    :func:`_rates` written out for the four stages, in scalars: the same arithmetic in the same
    order, so the same numbers, without a list per stage (the positions of the intermediate
    stages are not formed: the rates do not depend on them).
    """
    a, m1, m2, m3, jx, jy, jz, g = c
    x, y, z, qw, qx, qy, qz, vx, vy, vz, wx, wy, wz = s
    jzy, jxz, jyx = jz - jy, jx - jz, jy - jx
    hh = 0.5 * h
    # k1 = rates(s)
    q1w = 0.5 * (-qx * wx - qy * wy - qz * wz)
    q1x = 0.5 * (qw * wx + qy * wz - qz * wy)
    q1y = 0.5 * (qw * wy + qz * wx - qx * wz)
    q1z = 0.5 * (qw * wz + qx * wy - qy * wx)
    v1x = a * (2.0 * (qx * qz + qw * qy))
    v1y = a * (2.0 * (qy * qz - qw * qx))
    v1z = a * (1.0 - 2.0 * (qx * qx + qy * qy)) - g
    w1x = (m1 - jzy * wy * wz) / jx
    w1y = (m2 - jxz * wz * wx) / jy
    w1z = (m3 - jyx * wx * wy) / jz
    # k2 = rates(s + h/2 k1)
    pw, px, py, pz = qw + hh * q1w, qx + hh * q1x, qy + hh * q1y, qz + hh * q1z
    ux, uy, uz = vx + hh * v1x, vy + hh * v1y, vz + hh * v1z
    ox, oy, oz = wx + hh * w1x, wy + hh * w1y, wz + hh * w1z
    q2w = 0.5 * (-px * ox - py * oy - pz * oz)
    q2x = 0.5 * (pw * ox + py * oz - pz * oy)
    q2y = 0.5 * (pw * oy + pz * ox - px * oz)
    q2z = 0.5 * (pw * oz + px * oy - py * ox)
    v2x = a * (2.0 * (px * pz + pw * py))
    v2y = a * (2.0 * (py * pz - pw * px))
    v2z = a * (1.0 - 2.0 * (px * px + py * py)) - g
    w2x = (m1 - jzy * oy * oz) / jx
    w2y = (m2 - jxz * oz * ox) / jy
    w2z = (m3 - jyx * ox * oy) / jz
    p2x, p2y, p2z = ux, uy, uz
    # k3 = rates(s + h/2 k2)
    pw, px, py, pz = qw + hh * q2w, qx + hh * q2x, qy + hh * q2y, qz + hh * q2z
    ux, uy, uz = vx + hh * v2x, vy + hh * v2y, vz + hh * v2z
    ox, oy, oz = wx + hh * w2x, wy + hh * w2y, wz + hh * w2z
    q3w = 0.5 * (-px * ox - py * oy - pz * oz)
    q3x = 0.5 * (pw * ox + py * oz - pz * oy)
    q3y = 0.5 * (pw * oy + pz * ox - px * oz)
    q3z = 0.5 * (pw * oz + px * oy - py * ox)
    v3x = a * (2.0 * (px * pz + pw * py))
    v3y = a * (2.0 * (py * pz - pw * px))
    v3z = a * (1.0 - 2.0 * (px * px + py * py)) - g
    w3x = (m1 - jzy * oy * oz) / jx
    w3y = (m2 - jxz * oz * ox) / jy
    w3z = (m3 - jyx * ox * oy) / jz
    p3x, p3y, p3z = ux, uy, uz
    # k4 = rates(s + h k3)
    pw, px, py, pz = qw + h * q3w, qx + h * q3x, qy + h * q3y, qz + h * q3z
    ux, uy, uz = vx + h * v3x, vy + h * v3y, vz + h * v3z
    ox, oy, oz = wx + h * w3x, wy + h * w3y, wz + h * w3z
    q4w = 0.5 * (-px * ox - py * oy - pz * oz)
    q4x = 0.5 * (pw * ox + py * oz - pz * oy)
    q4y = 0.5 * (pw * oy + pz * ox - px * oz)
    q4z = 0.5 * (pw * oz + px * oy - py * ox)
    v4x = a * (2.0 * (px * pz + pw * py))
    v4y = a * (2.0 * (py * pz - pw * px))
    v4z = a * (1.0 - 2.0 * (px * px + py * py)) - g
    w4x = (m1 - jzy * oy * oz) / jx
    w4y = (m2 - jxz * oz * ox) / jy
    w4z = (m3 - jyx * ox * oy) / jz
    h6 = h / 6.0
    rw = qw + h6 * (q1w + 2.0 * q2w + 2.0 * q3w + q4w)
    rx = qx + h6 * (q1x + 2.0 * q2x + 2.0 * q3x + q4x)
    ry = qy + h6 * (q1y + 2.0 * q2y + 2.0 * q3y + q4y)
    rz = qz + h6 * (q1z + 2.0 * q2z + 2.0 * q3z + q4z)
    n = math.sqrt(rw**2 + rx**2 + ry**2 + rz**2)
    return [
        x + h6 * (vx + 2.0 * p2x + 2.0 * p3x + ux),
        y + h6 * (vy + 2.0 * p2y + 2.0 * p3y + uy),
        z + h6 * (vz + 2.0 * p2z + 2.0 * p3z + uz),
        rw / n,
        rx / n,
        ry / n,
        rz / n,
        vx + h6 * (v1x + 2.0 * v2x + 2.0 * v3x + v4x),
        vy + h6 * (v1y + 2.0 * v2y + 2.0 * v3y + v4y),
        vz + h6 * (v1z + 2.0 * v2z + 2.0 * v3z + v4z),
        wx + h6 * (w1x + 2.0 * w2x + 2.0 * w3x + w4x),
        wy + h6 * (w1y + 2.0 * w2y + 2.0 * w3y + w4y),
        wz + h6 * (w1z + 2.0 * w2z + 2.0 * w3z + w4z),
    ]


def integrate(model: QuadrotorModel, s: Vector, u: Vector, duration: float, step: float) -> list[float]:
    """Integrate for ``duration`` seconds (negative: backward in time) with constant thrusts.

    The interval is split into ``ceil(|duration| / step)`` equal RK4 steps, so
    the result does not depend on how the caller chunks whole steps. The state
    is taken as Python floats (the same numbers as numpy's, whose scalar
    arithmetic costs three times as much), and so is the result.
    """
    if not (math.isfinite(duration) and math.isfinite(step) and step > 0):
        raise DynamicsError(f"integrate: need a finite duration and a step > 0, got {duration!r}, {step!r}")
    n = max(1, math.ceil(abs(duration) / step - 1e-9))
    h = float(duration) / n
    out = [float(v) for v in s]
    c = _constants(model, u)
    for _ in range(n):
        out = _rk4(out, c, h)
    return out


def integrate_pieces(
    model: QuadrotorModel, s: Vector, u: Vector, duration: float, pieces: int, step: float
) -> Iterator[list[float]]:
    """The states at ``duration * k / pieces`` for ``k = 1 .. pieces``, lazily, under constant thrusts.

    Each piece is integrated from the state before as :func:`integrate` integrates
    ``duration / pieces`` (the same RK4 steps, so the same numbers as ``pieces`` calls of it, the last
    of them the state at ``duration``), with the thrusts' wrench worked out once.
    """
    if not (math.isfinite(duration) and math.isfinite(step) and step > 0 and pieces >= 1):
        raise DynamicsError(
            f"integrate_pieces: need a finite duration, a step > 0 and pieces >= 1, got {duration!r}, {step!r}, "
            f"{pieces!r}"
        )
    piece = duration / pieces
    n = max(1, math.ceil(abs(piece) / step - 1e-9))
    h = float(piece) / n
    out = [float(v) for v in s]
    c = _constants(model, u)
    for _ in range(pieces):
        for _ in range(n):
            out = _rk4(out, c, h)
        yield out
