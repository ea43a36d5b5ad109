"""A tracking controller for a planned flight: the planned thrusts fed forward, geometric feedback on the error.

It is this package's geometric SO(3) controller
(:class:`kat_ompl.dynamics.controllers.GeometricController`, Lee, Leok and
McClamroch 2010) turned to follow a full planned state with its rotor thrusts.
With the planned state ``(p_r, R_r, v_r, W_r)`` and thrusts ``u_r`` (wrench
``[f_r, M_r] = mixer u_r``), z-up:

* force correction ``dF = -k_x (p - p_r) - k_v (v - v_r)``, world frame;
* desired thrust axis ``b3_d = normalize(max(f_r, floor) R_r e3 + w dF)``, with
  ``floor = thrust_floor * m g`` so that a plan coasting at zero thrust is
  not asked to turn around on a tiny force, ``w`` the passage weight
  (:meth:`TrackingGains.axis_weight`) and the part of ``w dF`` across
  ``R_r e3`` cut so that the turn is at most ``max_axis_turn_deg``;
  ``R_d`` is ``R_r`` turned by the smallest rotation taking ``R_r e3`` to
  ``b3_d``;
* collective thrust ``f = (f_r R_r e3 + dF + dF_a) . R e3`` (at least 0), where
  ``dF_a`` stiffens the loop along the planned thrust axis ``b3_r = R_r e3``:
  ``dF_a = -(((k_xa - k_x) e_x + (k_va - k_v) e_v) . b3_r) b3_r``, with
  ``k_xa = m w_a^2`` and ``k_va = 2 zeta_pos m w_a`` for ``w_a`` =
  ``axial_frequency`` (the axis itself is turned by ``dF`` alone);
* moment ``M = M_r - k_R e_R - k_W (W - R^T R_d W_r)``,
  ``e_R = vee(R_d^T R - R^T R_d) / 2``;
* rotor thrusts by :func:`kat_ompl.dynamics.controllers.allocate`
  (roll and pitch first, then thrust, then yaw, inside the rotor bounds).

With no error the command is exactly ``u_r``. Gains are frequencies, as in
:class:`~kat_ompl.dynamics.controllers.ControllerGains`:
``k_x = m w_pos^2``, ``k_v = 2 zeta_pos m w_pos``, ``k_R = J w_att^2``,
``k_W = 2 zeta_att J w_att``.

Motor lag. With first-order motors of time constant ``tau`` the thrusts lag
the commands, and the planned thrusts jump by several newtons within tens of
milliseconds at each window; ``thrust_lead`` feeds them forward that far
ahead (``kat fly`` sets it to the disturbance model's motor time constant,
which a real controller knows from its motors' data; it does not know the
mass and inertia errors). Measured on the first window of ``two_walls_50``
(seed 1), motor lag 0.02 s alone: largest tracking error 34 mm without the
lead, 8 mm with it (gains 8 and 30 rad/s). Default gains: ``w_pos`` 8 rad/s
and ``w_att`` 30 rad/s; with 4 and 25 rad/s RotorPy's rotor drag alone gave
45 mm of tracking error on the same passage, with 8 and 30 rad/s 17 mm.

Passages. Measured with RotorPy's aerodynamics on (``docs/benchmarks.md``),
rotor drag slows a fast flight by about 1 m/s^2 along its track (``k_d`` times
the rotor speeds and 4 m/s: about 0.7 N); a position
loop that makes this up by turning the thrust axis rolls and pitches the
vehicle 10 to 15 degrees away from the planned attitude, which at a window
matters more than centimetres of position. Three parts of the default
controller keep the planned attitude where it counts:

* path following (``path_following``, in :func:`kat_ompl.sim.execute.fly_trial`):
  the reference is re-timed along the plan so that the along-track position
  error is zero (the vehicle is late, not off the path), at 0.5 to 1.5 times
  the clock's rate, where the plan is faster than 0.5 m/s;
* a passage hold (``passage_hold``, ``passage_ramp``): within 0.1 s of a
  planned window passage the thrust axis is the plan's and position errors
  act through the collective thrust only; over the next 0.1 s the position
  loop's turn of the axis fades back in;
* an axis-turn limit (``max_axis_turn_deg``, 15 degrees), so that a
  correction never tilts the vehicle into a fall during the plan's
  saturated attitude manoeuvres (a probe on the ten plans of
  ``docs/benchmarks.md``, 6 ``indoor`` trials a plan: 10 degrees passed 45 of
  60 trials, 15 degrees 50; on four of the plans 10, 15, 20 and 30 degrees
  passed 16, 21, 14 and 6 of 24);

an axial gain (``axial_frequency``, 16 rad/s against the position loop's 8):
the collective thrust answers an error along the planned thrust axis twice as
fast as the axis turns. The thrust is the fast channel (the motors' lag, 0.02
s under ``indoor``, against the attitude loop's turn), and through an 85-degree
window it is the only one: there the planned axis lies almost along the
window's short side, the direction with the least room, and the passage hold
keeps the axis fixed. Measured on the 85-degree plans of ``docs/benchmarks.md``
(8 ``indoor`` trials on each of two plans): 8 of 16 passed both windows with
8 rad/s, 15 with 16 rad/s, 14 with 24 rad/s; stiffening only within the
passage hold passed 12 of 16, as the error along the axis builds up before it;

and ``position_filter`` (0.02 s, a first-order low-pass on the estimated
position error, not on the position itself, which moves at metres per second
through a window) keeps the ``indoor`` model's white 1 kHz estimate noise from
asking for thrust steps (5 mm of noise alone: 0 of 10 passed window 1 without
it).

The wind observer (``observer_gain``, off by default; ``observer_limit``): a
first-order momentum observer of the external force, ``f_hat`` [N] in the
world frame, subtracted from ``dF`` (equations in ``docs/model.md``). Its
model force is the delivered collective thrust (the command through a
first-order lag of ``thrust_lead``) along the estimated thrust axis, less the
nominal weight. Measured against it being on by default: ``docs/benchmarks.md``.

``aero_compensation`` (off by default): the wrench RotorPy's aerodynamic model
adds at the estimated state in still air (with the Hummingbird coefficients,
the rotor speeds of the planned thrusts), less the wrench without it, is
cancelled: its force through the thrust axis, its moment directly. The
controller then knows the drag model exactly (an identified model, as
rotor-drag compensation does on real vehicles), but not the wind; it turns
the thrust axis against the drag, so it trades position error for attitude
error at the windows, and where the simulated vehicle has no drag it is a
model error of its own.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from ..dynamics.controllers import allocate
from ..dynamics.model import BODY_RATE, QUATERNION, VELOCITY, QuadrotorModel
from ..dynamics.rotations import quat_to_matrix
from ..options import Options, option

__all__ = ["E3", "TrackingController", "TrackingGains", "attitude_error_deg"]


E3 = np.array([0.0, 0.0, 1.0])


@dataclasses.dataclass(frozen=True)
class TrackingGains(Options):
    """Gains of :class:`TrackingController` (recorded with every ``kat fly`` result)."""

    owner = "tracking"
    position_frequency: float = option(8.0, "position loop natural frequency [rad/s]", 0.0, 50.0, low_open=True)
    position_damping: float = option(1.0, "position loop damping ratio", 0.0, 5.0, low_open=True)
    attitude_frequency: float = option(30.0, "attitude loop natural frequency [rad/s]", 0.0, 200.0, low_open=True)
    attitude_damping: float = option(0.9, "attitude loop damping ratio", 0.0, 5.0, low_open=True)
    thrust_floor: float = option(0.5, "least thrust assumed when turning the thrust axis, fraction of m g", 0.0, 2.0)
    thrust_lead: float = option(
        0.0, "the planned thrusts are fed forward this far ahead, for the motors' lag [s]", 0.0, 0.5
    )
    aero_compensation: bool = option(
        False, "cancel RotorPy's aerodynamic wrench predicted at the estimated state in still air (Hummingbird)"
    )
    position_filter: float = option(
        0.02, "time constant of a first-order low-pass on the estimated position error [s] (0: none)", 0.0, 1.0
    )
    path_following: bool = option(
        True, "re-time the plan along its path: an along-track position error moves the reference, not the vehicle"
    )
    passage_hold: float = option(
        0.1, "within this time of a planned window passage the thrust axis is the plan's [s] (0: never)", 0.0, 1.0
    )
    passage_ramp: float = option(
        0.1, "over this time on each side of the hold the position loop's turn of the thrust axis fades [s]", 0.0, 1.0
    )
    axial_frequency: float = option(
        16.0,
        "natural frequency of the collective thrust's answer to an error along the planned thrust axis [rad/s] "
        "(0: position_frequency)",
        0.0,
        100.0,
    )
    max_axis_turn_deg: float = option(
        15.0, "largest turn of the thrust axis from the planned one by the position loop [deg] (0: no limit)", 0.0, 90.0
    )
    observer_gain: float = option(
        0.0,
        "bandwidth of the external-force (wind) observer's first-order estimate [rad/s] (0: no observer)",
        0.0,
        100.0,
    )
    observer_limit: float = option(
        2.5, "largest external force the observer estimates, a saturation on its norm [N]", 0.0, 50.0
    )

    def axis_weight(self, t: float, passages: np.ndarray) -> float:
        """Share of the position loop's turn of the thrust axis at planned time ``t`` [s] (0 to 1).

        0 within ``passage_hold`` of a planned window passage (``passages`` [s]), 1 farther than
        ``passage_hold + passage_ramp``, linear between.
        """
        if self.passage_hold <= 0.0 or len(passages) == 0:
            return 1.0
        gap = float(np.min(np.abs(passages - t))) - self.passage_hold
        if gap <= 0.0:
            return 0.0
        return 1.0 if self.passage_ramp <= 0.0 else min(1.0, gap / self.passage_ramp)


def _half_vee(a: np.ndarray) -> np.ndarray:
    """``vee(a) / 2`` of a skew-symmetric (3, 3) matrix."""
    return 0.5 * np.array([a[2, 1], a[0, 2], a[1, 0]])


def _turn(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(3, 3) smallest rotation taking unit vector ``a`` to unit vector ``b``."""
    axis = np.cross(a, b)
    s = float(np.linalg.norm(axis))
    c = float(a @ b)
    if s < 1e-12:
        return np.eye(3)
    k = axis / s
    kx = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + s * kx + (1.0 - c) * (kx @ kx)


class TrackingController:
    """Follow a planned state, feeding forward its rotor thrusts.

    Parameters
    ----------
    model : QuadrotorModel
        The planning model: the controller knows only the nominal vehicle.
    gains : TrackingGains, optional
    period : float
        Time between two calls of :meth:`thrusts` [s] (for ``position_filter``).
    """

    def __init__(self, model: QuadrotorModel, gains: TrackingGains | None = None, period: float = 0.001) -> None:
        self.model = model
        self.gains = gains or TrackingGains()
        g = self.gains
        self.follows_path = g.path_following
        self._keep = math.exp(-period / g.position_filter) if g.position_filter > 0 else 0.0
        self._e_x: np.ndarray | None = None
        j = np.array(model.inertia)
        self.k_x = model.mass * g.position_frequency**2
        self.k_v = 2.0 * g.position_damping * g.position_frequency * model.mass
        w_axial = g.axial_frequency or g.position_frequency
        self.dk_xa = model.mass * w_axial**2 - self.k_x  # k_xa - k_x
        self.dk_va = 2.0 * g.position_damping * w_axial * model.mass - self.k_v  # k_va - k_v
        self.k_r = j * g.attitude_frequency**2
        self.k_w = 2.0 * g.attitude_damping * g.attitude_frequency * j
        self.floor = g.thrust_floor * model.mass * model.gravity
        self.turn_tan = math.tan(math.radians(g.max_axis_turn_deg)) if g.max_axis_turn_deg > 0 else math.inf
        self.mixer = model.mixer
        self.period = period
        self._motor_keep = math.exp(-period / g.thrust_lead) if g.thrust_lead > 0 else 0.0
        self.force_estimate = np.zeros(3)
        """The observer's estimate of the external force [N], world frame (zero without the observer)."""
        self._integral: np.ndarray | None = None  # the observer's model momentum [kg m/s]
        self._applied = np.zeros(3)  # the force the model says acted over the last step [N], world frame
        self._thrust = 0.0  # the collective thrust the motors deliver, by their lag [N]

    def thrusts(
        self,
        s: np.ndarray,
        ref: np.ndarray,
        u_ref: np.ndarray,
        external: tuple[np.ndarray, np.ndarray] | None = None,
        axis_weight: float = 1.0,
    ) -> tuple[float, float, float, float]:
        """Rotor thrusts [N] for the (estimated) state ``s`` tracking ``ref`` with planned thrusts ``u_ref``.

        Parameters
        ----------
        s, ref : (13,) float
            States ``[x y z qw qx qy qz vx vy vz wx wy wz]``.
        u_ref : (4,) float
            Planned rotor thrusts [N].
        external : ((3,) float, (3,) float), optional
            A predicted wrench beyond the rotor thrusts (aerodynamics), to be cancelled: force in
            the world frame [N], moment in the body frame [N m].
        axis_weight : float
            Share (0 to 1) of the force correction that may turn the thrust axis
            (:meth:`TrackingGains.axis_weight`); the collective thrust takes all of it.
        """
        wrench = self.mixer @ u_ref
        f_r, m_r = float(wrench[0]), wrench[1:]
        r_ref = quat_to_matrix(ref[QUATERNION])
        r = quat_to_matrix(s[QUATERNION])
        b3_r = r_ref[:, 2]
        e_x = s[0:3] - ref[0:3]
        if self._e_x is not None:
            e_x = self._keep * self._e_x + (1.0 - self._keep) * e_x
        self._e_x = e_x
        e_v = s[VELOCITY] - ref[VELOCITY]
        if self._integral is None:
            self._thrust = f_r  # the motors start at the planned thrusts
        d_f = -self.k_x * e_x - self.k_v * e_v - self._observe(s[VELOCITY])
        if external is not None:
            d_f = d_f - external[0]
        axis = self._axis(max(f_r, self.floor), b3_r, axis_weight * d_f)
        n = float(np.linalg.norm(axis))
        r_d = _turn(b3_r, axis / n) @ r_ref if n > 1e-9 else r_ref
        d_f_axial = -float((self.dk_xa * e_x + self.dk_va * e_v) @ b3_r) * b3_r
        f = max(0.0, float((f_r * b3_r + d_f + d_f_axial) @ r[:, 2]))
        e_r = _half_vee(r_d.T @ r - r.T @ r_d)
        e_w = s[BODY_RATE] - r.T @ r_d @ ref[BODY_RATE]
        moment = m_r - self.k_r * e_r - self.k_w * e_w
        if external is not None:
            moment = moment - external[1]
        u = allocate(self.model, f, moment)
        if self.gains.observer_gain > 0:
            self._thrust = self._motor_keep * self._thrust + (1.0 - self._motor_keep) * sum(u)
            self._applied = self._thrust * r[:, 2] - self.model.mass * self.model.gravity * E3
            if external is not None:
                self._applied = self._applied + external[0]
        return u

    def _observe(self, v: np.ndarray) -> np.ndarray:
        """Update the external-force observer with the estimated velocity ``v`` [m/s]; its estimate [N].

        A momentum observer: ``f_hat = k (m v - I)``, ``I`` the integral of the model's force plus
        ``f_hat`` from ``m v`` at the first call, so that ``f_hat' = k (f_ext - f_hat)`` without
        differentiating ``v``; the norm is saturated at ``observer_limit``, and ``I`` is moved with
        it, so that a long saturation does not wind up.
        """
        k = self.gains.observer_gain
        if k <= 0:
            return self.force_estimate
        p = self.model.mass * v
        if self._integral is None:
            self._integral = p.copy()
            return self.force_estimate
        self._integral = self._integral + self.period * (self._applied + self.force_estimate)
        f_hat = k * (p - self._integral)
        size = float(np.linalg.norm(f_hat))
        limit = self.gains.observer_limit
        if size > limit:
            f_hat = f_hat * (limit / size)
            self._integral = p - f_hat / k
        self.force_estimate = f_hat
        return f_hat

    def _axis(self, f_base: float, b3_r: np.ndarray, d_f: np.ndarray) -> np.ndarray:
        """``f_base b3_r + d_f`` with the part of ``d_f`` across ``b3_r`` cut to the largest axis turn."""
        along = float(d_f @ b3_r)
        across = d_f - along * b3_r
        size = float(np.linalg.norm(across))
        limit = self.turn_tan * max(f_base + along, self.floor)
        if size > limit:
            across = across * (limit / size)
        return (f_base + along) * b3_r + across


def attitude_error_deg(q: np.ndarray, q_ref: np.ndarray) -> float:
    """Angle between two unit quaternions ``[w, x, y, z]`` [deg]."""
    return math.degrees(2.0 * math.acos(min(1.0, abs(float(q @ q_ref)))))
