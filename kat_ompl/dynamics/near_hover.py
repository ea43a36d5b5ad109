"""The near-holonomic state set ``S_holo*`` of the paper's Problem Statement.

``S_holo* = {s : w_w |W| + w_v |v| + w_r |r - r0| < eps}``. The paper takes
``r0 = [1, 0, 0, 0]``, which would also pin the heading; a hovering quadrotor
can hold any heading, so ``|r - r0|`` is taken on the tilt (swing) part of
the attitude: for a tilt angle ``theta`` between ``b3`` and ``e3`` it is
``|q_tilt - r0| = 2 sin(theta / 4)``, equal to the paper's value for any state
with zero heading.
"""

from __future__ import annotations

import dataclasses
import math

from ..options import Options, option
from ..typed import Vector
from .model import QUATERNION
from .rotations import tilt_angle

__all__ = ["NearHoverSet"]


@dataclasses.dataclass(frozen=True)
class NearHoverSet(Options):
    """Weights and threshold of ``S_holo*``.

    Attributes
    ----------
    w_v : float
        Weight of the linear speed [s/m].
    w_omega : float
        Weight of the body rate norm [s/rad].
    w_r : float
        Weight of the attitude distance ``|r - r0|``.
    epsilon : float
        Threshold ``eps``.
    """

    owner = "near_hover"
    w_v: float = option(1.0, "weight of |v| in S_holo* [s/m]", 0.0, None)
    w_omega: float = option(0.2, "weight of |omega| in S_holo* [s/rad]", 0.0, None)
    w_r: float = option(1.0, "weight of |r - r0| in S_holo*", 0.0, None)
    epsilon: float = option(0.6, "threshold of S_holo*", 0.0, None, low_open=True)

    def measure(self, s: Vector) -> float:
        """``w_w |W| + w_v |v| + w_r |r - r0|`` of a 13-vector state."""
        v = math.sqrt(s[7] ** 2 + s[8] ** 2 + s[9] ** 2)
        w = math.sqrt(s[10] ** 2 + s[11] ** 2 + s[12] ** 2)
        return self.w_omega * w + self.w_v * v + self.w_r * 2.0 * math.sin(tilt_angle(s[QUATERNION]) / 4.0)

    def contains(self, s: Vector) -> bool:
        """Whether the state is in ``S_holo*``."""
        return self.measure(s) < self.epsilon
