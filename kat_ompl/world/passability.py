"""Windows no attitude of the robot can pass: a necessary condition, checked before planning.

A box robot crossing a wall's window must, at the instant its centre is in the wall plane, have
a cross-section that fits in the window. The smallest cross-section of a box is its smallest face
``p x q`` (``p >= q``, the two smallest sizes); a wall of non-zero thickness only makes it harder.
So if that face, grown by the margin on every side, fits in the window in no in-plane rotation,
the window is impassable. Whether a ``p x q`` rectangle fits in an ``a x b`` one (``a >= b``) is
Carver's condition (1956): ``p <= a`` and ``q <= b``, or ``p > a``, ``q <= b`` and
``b >= (2 p q a + (p^2 - q^2) sqrt(p^2 + q^2 - a^2)) / (p^2 + q^2)``.

The test never calls a passable window impassable; it may miss impassable ones (a thick wall, a
window too small in depth). Mesh robots are not judged (their box hull proves nothing).
"""

from __future__ import annotations

import math
from collections.abc import Iterable

from .geometry import RobotGeometry
from .obstacles import Obstacle, WallObstacle

__all__ = ["impassable_windows", "rectangle_fits"]


def rectangle_fits(p: float, q: float, a: float, b: float) -> bool:
    """Whether a ``p x q`` rectangle fits in an ``a x b`` rectangle in some rotation (Carver's condition)."""
    p, q = max(p, q), min(p, q)
    a, b = max(a, b), min(a, b)
    if p <= a and q <= b:
        return True
    if p <= a or q > b or p * p + q * q <= a * a:
        return False
    return b >= (2 * p * q * a + (p * p - q * q) * math.sqrt(p * p + q * q - a * a)) / (p * p + q * q)


def impassable_windows(obstacles: Iterable[Obstacle], robot: RobotGeometry, margin: float = 0.0) -> list[str]:
    """One line per wall window that the robot's smallest face, grown by ``margin`` [m], cannot pass.

    Each line names the obstacle index and both sizes; empty when every window may be passable (or
    the robot is a mesh).
    """
    if robot.box_size is None:
        return []
    q, p, _ = sorted(float(v) for v in robot.box_size)  # the two smallest sizes, p >= q
    out = []
    for i, ob in enumerate(obstacles):
        if not isinstance(ob, WallObstacle):
            continue
        w, h = ob.window_width, ob.window_height
        if not rectangle_fits(p + 2 * margin, q + 2 * margin, w, h):
            out.append(
                f"obstacles[{i}]: its window ({w:g} x {h:g} m) is too small for the robot's smallest face "
                f"({p:g} x {q:g} m) with a margin of {margin:g} m in any attitude"
            )
    return out
