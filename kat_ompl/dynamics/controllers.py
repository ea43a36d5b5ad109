"""Forward and time-reversed stabilizing controllers, and a tracking controller.

The paper's controllers (section "Dynamic model", modified from Loianno et
al. 2017) drive the quadrotor from an aggressive state to a still state:
``C_f`` forward in time, ``C_b`` when the dynamics are integrated backward in
time. Here both are a geometric SO(3) controller in the style of Lee, Leok and
McClamroch (2010), z-up:

* desired force ``F = m g e3 - k_v (v - v_d) - k_x (p - p_d) + m a_d``, its
  horizontal part limited to ``max_tilt`` and its norm to the rotors' reach;
* desired attitude ``R_d = [b1_d, b3_d x b1_d, b3_d]`` with ``b3_d = F / |F|``
  and the heading of ``b1_d`` kept (stabilization) or commanded (tracking);
* ``f = F . R e3``, ``M = -k_R e_R - k_W W + W x J W`` with
  ``e_R = vee(R_d^T R - R^T R_d) / 2``;
* rotor thrusts from the mixer with prioritized saturation: roll/pitch moment
  first, then collective thrust, then yaw moment, every rotor inside its bounds.

Time reversal. With ``tau = -t`` the rigid body obeys the same equations in the
variables ``(p, R, -v, -W)``: ``dp/dtau = -v``, ``d(-v)/dtau = f R e3 / m - g e3``,
``dR/dtau = R hat(-W)``, ``J d(-W)/dtau = M - (-W) x J (-W)``. So
``C_b(p, R, v, W) = C_f(p, R, -v, -W)`` makes the backward closed loop of a
state exactly the forward closed loop of the mirrored state, and it converges
wherever ``C_f`` does. The paper writes ``M_b = k_W e_W - W x J W - Y(...) e3``:
the gyroscopic term keeps its sign under time reversal (it is quadratic in W)
and so does the attitude-proportional term; only the terms odd in ``v`` and
``W`` flip. This is one of the notation fixes listed in ``docs/model.md``.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from ..errors import DynamicsError
from ..options import Options, option
from ..typed import Vector
from .model import BODY_RATE, QUATERNION, VELOCITY, QuadrotorModel
from .rotations import cross, matrix_quaternion, norm3, quat_to_matrix

__all__ = ["ControllerGains", "E3", "GeometricController", "allocate", "headroom_model", "mirror"]


E3 = np.array([0.0, 0.0, 1.0])


@dataclasses.dataclass(frozen=True)
class ControllerGains(Options):
    """Gains of the geometric controller, as frequencies so they scale with the model.

    ``k_R = J w_att^2``, ``k_W = 2 zeta_att J w_att``, stabilization
    ``k_v = m / tau_v``; tracking ``k_x = m w_pos^2``, ``k_v = 2 zeta_pos m w_pos``.
    """

    owner = "controller"
    attitude_frequency: float = option(16.0, "attitude loop natural frequency [rad/s]", 0.0, 200.0, low_open=True)
    attitude_damping: float = option(0.9, "attitude loop damping ratio", 0.0, 5.0, low_open=True)
    velocity_time_constant: float = option(
        0.35, "velocity loop time constant when stabilizing [s]", 0.0, 10.0, low_open=True
    )
    position_frequency: float = option(
        5.0, "position loop natural frequency when tracking [rad/s]", 0.0, 50.0, low_open=True
    )
    position_damping: float = option(1.0, "position loop damping ratio when tracking", 0.0, 5.0, low_open=True)
    max_tilt_deg: float = option(60.0, "largest tilt the force command asks for [deg]", 0.0, 89.0, low_open=True)


def mirror(s: Vector) -> list[float]:
    """The time-reversal mirror of a state: same pose, velocities negated."""
    out = list(s)
    for i in range(7, 13):
        out[i] = -out[i]
    return out


def allocate(model: QuadrotorModel, f: float, moment: Vector) -> tuple[float, float, float, float]:
    """Rotor thrusts realizing ``(f, M)`` as far as the rotor bounds allow.

    Priority: roll and pitch moments (scaled down if they alone exceed the
    thrust range), then the collective thrust (moved into the feasible
    interval), then the yaw moment (clipped to the headroom left). The moment is
    taken as Python floats (the same numbers as numpy's, in cheaper arithmetic).
    """
    lo, hi = model.min_thrust, model.max_thrust
    m1, m2, m3 = map(float, moment)
    r = model.rotor_thrusts(0.0, m1, m2, 0.0)
    span = max(r) - min(r)
    if span > hi - lo:
        k = (hi - lo) / span
        r = (k * r[0], k * r[1], k * r[2], k * r[3])
    q = min(max(f / 4.0, lo - min(r)), hi - max(r))
    base = [q + v for v in r]
    y = m3 / (4.0 * model.torque_coefficient)
    signs = (1.0, -1.0, 1.0, -1.0)
    for b, sg in zip(base, signs, strict=True):
        # keep lo <= b + sg*y <= hi
        y_lo, y_hi = sorted(((lo - b) * sg, (hi - b) * sg))
        y = min(max(y, y_lo), y_hi)
    return tuple(float(min(max(b + sg * y, lo), hi)) for b, sg in zip(base, signs, strict=True))  # type: ignore[return-value]


def headroom_model(model: QuadrotorModel, share: float) -> QuadrotorModel:
    """``model`` with its rotor thrust bounds moved inwards by ``share`` of their range at each end.

    The planner's controllers allocate inside these bounds, so a planned flight
    never asks a rotor for its limits and a tracking controller keeps that much
    thrust for feedback (roll, pitch and above all yaw, which :func:`allocate`
    serves last). The plan is still checked against the model's own bounds.

    Raises
    ------
    DynamicsError
        One line naming ``control_headroom`` when the narrowed rotors could not hover.
    """
    if share <= 0.0:
        return model
    span = model.max_thrust - model.min_thrust
    try:
        return dataclasses.replace(
            model, min_thrust=model.min_thrust + share * span, max_thrust=model.max_thrust - share * span
        )
    except DynamicsError as exc:
        raise DynamicsError(f"control_headroom {share}: the narrowed rotor bounds fail: {exc}") from None


class GeometricController:
    """Geometric SO(3) controller for one model and one set of gains.

    Parameters
    ----------
    model : QuadrotorModel
    gains : ControllerGains, optional
    """

    def __init__(self, model: QuadrotorModel, gains: ControllerGains | None = None) -> None:
        self.model = model
        self.gains = gains or ControllerGains()
        g = self.gains
        j = self._inertia = np.array(model.inertia)
        self.k_r = j * g.attitude_frequency**2
        self.k_w = 2.0 * g.attitude_damping * g.attitude_frequency * j
        self.k_v_stab = model.mass / g.velocity_time_constant
        self.k_x = model.mass * g.position_frequency**2
        self.k_v_track = 2.0 * g.position_damping * g.position_frequency * model.mass
        self.tan_tilt = math.tan(math.radians(g.max_tilt_deg))

        self.f_reach = 4.0 * model.max_thrust * 0.9

    def _limit_force(self, force: np.ndarray) -> np.ndarray:
        m, g = self.model.mass, self.model.gravity
        fz = max(force[2], 0.2 * m * g)
        horiz = force[:2]
        h = math.hypot(horiz[0], horiz[1])
        h_max = fz * self.tan_tilt
        if h > h_max:
            horiz = horiz * (h_max / h)
        out = np.array([horiz[0], horiz[1], fz])
        n = norm3(out)
        return out * (self.f_reach / n) if n > self.f_reach else out

    def _attitude(
        self, s: Vector, r_d: np.ndarray, f_world: np.ndarray, w_d: np.ndarray | None = None
    ) -> tuple[float, float, float, float]:
        r = quat_to_matrix(s[QUATERNION])
        w = np.array(s[BODY_RATE])
        e = r_d.T @ r - r.T @ r_d
        e_r = 0.5 * np.array([e[2, 1], e[0, 2], e[1, 0]])
        j = self._inertia
        e_w = w if w_d is None else w - r.T @ r_d @ w_d
        moment = -self.k_r * e_r - self.k_w * e_w + cross(w, j * w)
        f = max(0.0, float(f_world @ r[:, 2]))
        return allocate(self.model, f, moment)

    @staticmethod
    def _desired_rotation(b3: np.ndarray, heading: np.ndarray) -> np.ndarray:
        b2 = cross(b3, heading)
        n = norm3(b2)
        if n < 1e-6:
            b2 = cross(b3, np.array([0.0, 1.0, 0.0]))
            n = norm3(b2)
        b2 /= n
        return np.column_stack([cross(b2, b3), b2, b3])

    def _stabilizing_target(self, s: Vector) -> tuple[np.ndarray, np.ndarray]:
        m, g = self.model.mass, self.model.gravity
        force = self._limit_force(m * g * E3 - self.k_v_stab * np.array(s[VELOCITY]))
        b3 = force / norm3(force)
        r = quat_to_matrix(s[QUATERNION])
        heading = r[:, 0] if abs(r[2, 0]) < 0.9 else -r[:, 2] * math.copysign(1.0, r[2, 0])
        return self._desired_rotation(b3, heading), force

    def stabilizing_attitude(self, s: Vector, backward: bool = False) -> list[float]:
        """The attitude ``[w, x, y, z]`` that ``C_f`` (``C_b`` when ``backward``) commands at ``s``."""
        r_d, _ = self._stabilizing_target(mirror(s) if backward else s)
        return matrix_quaternion(r_d)

    def _stabilize(self, s: Vector) -> tuple[float, float, float, float]:
        r_d, force = self._stabilizing_target(s)
        return self._attitude(s, r_d, force)

    def forward(self, s: Vector) -> tuple[float, float, float, float]:
        """``C_f``: rotor thrusts bringing ``s`` to hover forward in time (heading kept)."""
        return self._stabilize(s)

    def backward(self, s: Vector) -> tuple[float, float, float, float]:
        """``C_b``: rotor thrusts bringing ``s`` to hover when integrated backward in time."""
        return self._stabilize(mirror(s))

    def hold(self, s: Vector, r_ref: np.ndarray, backward: bool = False) -> tuple[float, float, float, float]:
        """Hold the attitude ``r_ref`` (3x3) with zero body rates; thrust balances gravity along ``b3``.

        Used while the body is still inside a narrow passage; ``backward``
        mirrors the state for reverse-time integration, as :meth:`backward`.
        """
        m, g = self.model.mass, self.model.gravity
        return self._attitude(mirror(s) if backward else s, r_ref, m * g * E3)

    def level_out(self, s: Vector, backward: bool = False) -> tuple[float, float, float, float]:
        """Turn to the hover attitude (heading kept) with thrust balancing gravity along ``b3``; no velocity feedback.

        After a passage this keeps the speed it was crossed at instead of braking to hover as
        :meth:`forward` does; ``backward`` mirrors the state for reverse-time integration.
        """
        m, g = self.model.mass, self.model.gravity
        x = mirror(s) if backward else s
        r = quat_to_matrix(x[QUATERNION])
        heading = r[:, 0] if abs(r[2, 0]) < 0.9 else -r[:, 2] * math.copysign(1.0, r[2, 0])
        return self._attitude(x, self._desired_rotation(E3, heading), m * g * E3)

    def track(
        self,
        s: Vector,
        p_d: Vector,
        v_d: Vector,
        a_d: Vector,
        yaw_d: float,
        *,
        j_d: Vector | None = None,
        yaw_rate_d: float = 0.0,
    ) -> tuple[float, float, float, float]:
        """Rotor thrusts tracking position ``p_d``, velocity ``v_d``, acceleration ``a_d`` and heading ``yaw_d``.

        With the reference jerk ``j_d`` [m/s^3] and yaw rate ``yaw_rate_d`` [rad/s] the body rate
        the reference needs is fed forward (the differential flatness of the quadrotor), which
        removes most of the attitude lag on aggressive references.
        """
        m, g = self.model.mass, self.model.gravity
        force = (
            m * g * E3
            - self.k_x * (np.array(s[0:3]) - np.asarray(p_d))
            - self.k_v_track * (np.array(s[VELOCITY]) - np.asarray(v_d))
            + m * np.asarray(a_d)
        )
        force = self._limit_force(force)
        n = norm3(force)
        b3 = force / n
        heading = np.array([math.cos(yaw_d), math.sin(yaw_d), 0.0])
        r_d = self._desired_rotation(b3, heading)
        w_d = None
        if j_d is not None:
            df = m * np.asarray(j_d)
            db3 = (df - (df @ b3) * b3) / n  # rate of the thrust direction [1/s]
            w_d = np.array([-(db3 @ r_d[:, 1]), db3 @ r_d[:, 0], yaw_rate_d * b3[2]])
        return self._attitude(s, r_d, force, w_d)

    def follow(
        self, s: Vector, ref: Vector, thrusts: Vector, max_turn: float = math.pi
    ) -> tuple[float, float, float, float]:
        """Rotor thrusts that follow a reference state ``ref`` flown with ``thrusts``, fed forward.

        The desired force is the reference's own ``f_ref R_ref e3`` corrected by
        the tracking gains on position and velocity; its direction is kept
        within ``max_turn`` [rad] of the reference's thrust axis (rolled far
        over, a quadrotor has little thrust and a position correction would
        turn the body a lot; near an obstacle that turn is what sweeps it into
        the edge, so the caller bounds it by the clearance the reference has);
        the desired attitude keeps the reference's heading; the moment is the
        reference's plus attitude and body-rate feedback. On the reference
        itself (``s == ref``) the feedback terms vanish and the result is
        ``thrusts`` (when they are inside the rotor bounds), so following a
        flown rollout reproduces it exactly.
        """
        f_ref, m1, m2, m3 = self.model.wrench(thrusts)
        r_ref = quat_to_matrix(ref[QUATERNION])
        force = (
            f_ref * r_ref[:, 2]
            - self.k_x * (np.array(s[0:3]) - np.asarray(ref[0:3]))
            - self.k_v_track * (np.array(s[VELOCITY]) - np.asarray(ref[VELOCITY]))
        )
        n = norm3(force)
        b3 = force / n if n > 1e-9 else r_ref[:, 2]
        cos_turn = float(b3 @ r_ref[:, 2])
        if max_turn < math.pi and cos_turn < math.cos(max_turn):  # back onto the cone around the reference's axis
            side = b3 - cos_turn * r_ref[:, 2]
            side /= norm3(side) or 1.0
            b3 = math.cos(max_turn) * r_ref[:, 2] + math.sin(max_turn) * side
        r_d = self._desired_rotation(b3, r_ref[:, 0])
        r = quat_to_matrix(s[QUATERNION])
        w = np.array(s[BODY_RATE])
        e = r_d.T @ r - r.T @ r_d
        e_r = 0.5 * np.array([e[2, 1], e[0, 2], e[1, 0]])
        moment = np.array([m1, m2, m3]) - self.k_r * e_r - self.k_w * (w - np.asarray(ref[BODY_RATE]))
        return allocate(self.model, max(0.0, float(force @ r[:, 2])), moment)
