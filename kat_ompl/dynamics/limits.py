"""What the model's thrust limits allow: motion bounds for certification, and the point-mass lower bound.

Two bounds follow from the rotor limits alone, whatever the controller does
(``docs/model.md``, "Bounds from the thrust limits"):

* linear acceleration: ``|dv/dt| = |f R e3 / m - g e3| <= 4 f_max / m + g``;
* body rates: with ``J`` diagonal the gyroscopic moment ``W x J W`` is normal
  to ``W``, so ``d/dt (W^T J W) = 2 W . M``, which gives
  ``d/dt sqrt(W^T J W) <= |M|_max / sqrt(J_min)`` and
  ``|W(t)| <= sqrt(W0^T J W0 / J_min) + |M|_max t / J_min``.

:func:`point_mass_time` is a lower bound on the duration of any hover-to-hover
flight of the model between two points.
"""

from __future__ import annotations

import dataclasses
import itertools
import math

from ..typed import Vector
from .model import QuadrotorModel

__all__ = ["MotionBounds", "motion_bounds", "point_mass_time"]


@dataclasses.dataclass(frozen=True)
class MotionBounds:
    """Bounds valid for every rotor thrust inside the model's limits.

    Attributes
    ----------
    acceleration : float
        Largest ``|dv/dt|`` [m/s^2].
    moment : float
        Largest body moment norm ``|M|`` [N m].
    inertia_min : float
        Smallest principal moment of inertia [kg m^2].
    inertia : (3,) float
        Diagonal of ``J`` [kg m^2].
    """

    acceleration: float
    moment: float
    inertia_min: float
    inertia: tuple[float, float, float]

    def rate_energy_norm(self, w: Vector) -> float:
        """``sqrt(W^T J W / J_min)`` [rad/s], an upper bound of ``|W|`` that grows at most ``moment / J_min``."""
        jx, jy, jz = self.inertia
        return math.sqrt((jx * w[0] ** 2 + jy * w[1] ** 2 + jz * w[2] ** 2) / self.inertia_min)


def motion_bounds(model: QuadrotorModel) -> MotionBounds:
    """The :class:`MotionBounds` of a model (the moment bound is the largest over the 16 corners of the thrust box)."""
    lo, hi = model.min_thrust, model.max_thrust
    moment = max(math.hypot(*model.wrench(u)[1:]) for u in itertools.product((lo, hi), repeat=4))
    return MotionBounds(
        acceleration=4.0 * hi / model.mass + model.gravity,
        moment=moment,
        inertia_min=min(model.inertia),
        inertia=model.inertia,
    )


def point_mass_time(start: Vector, goal: Vector, model: QuadrotorModel) -> float:
    """Lower bound [s] on the duration of any flight from hover at ``start`` to hover at ``goal``.

    The thrust ``u`` of the model is at most ``A = 4 f_max / m`` per unit mass,
    so along the unit direction ``d`` from start to goal the acceleration
    ``d . (u - g e3)`` lies in ``[-(A + g d_z), A - g d_z]``. The fastest
    rest-to-rest motion of a point on a line with acceleration bounds
    ``alpha_1`` (forward) and ``alpha_2`` (braking) over the distance ``L``
    accelerates fully and then brakes fully:
    ``T = sqrt(2 L (alpha_1 + alpha_2) / (alpha_1 alpha_2))``. Any flight's
    projection onto ``d`` obeys these bounds and covers ``L`` from rest to rest,
    so it lasts at least ``T``; obstacles, attitude dynamics and the thrust
    direction only add to it.

    Parameters
    ----------
    start, goal : (3,) float
        Positions [m].
    model : QuadrotorModel

    Returns
    -------
    float
        0 when ``start == goal``.
    """
    delta = [b - a for a, b in zip(start[:3], goal[:3], strict=True)]
    length = math.sqrt(sum(x * x for x in delta))
    if length == 0.0:
        return 0.0
    d_z = delta[2] / length
    a = 4.0 * model.max_thrust / model.mass
    forward, braking = a - model.gravity * d_z, a + model.gravity * d_z
    return math.sqrt(2.0 * length * (forward + braking) / (forward * braking))
