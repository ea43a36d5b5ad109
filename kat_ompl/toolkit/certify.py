"""Continuous-time clearance certificates for motions of the model.

A motion is one control held for a duration from a state ``s_a`` to the
state ``s_b`` the model reaches. It is *certified* with margin ``m`` when no
point of the robot's collision geometry comes closer than ``m`` to an
obstacle at any instant of it, not only at the two states.

How
    Let ``c_a`` and ``c_b`` be the clearances of the robot at the two ends
    (the validity checker's ``clearance``, 0 in collision) and ``tau`` the
    duration. During the motion the speed is at most
    ``V = (|v_a| + |v_b| + A tau) / 2`` (it changes at most at the rate ``A``
    of :class:`~kat_ompl.dynamics.limits.MotionBounds`, from either end) and
    the body rate at most ``Omega = (|W_a|_J + |W_b|_J + (M / J_min) tau) / 2``
    (the energy-norm bound of the same class). A body point at distance at
    most ``rho`` (the robot's bounding radius) from the centre therefore moves
    at most ``S = V + rho Omega`` per second, so at time ``t`` the clearance is
    at least ``max(c_a - S t, c_b - S (tau - t))``, whose smallest value over
    the motion is ``(c_a + c_b - S tau) / 2``. When that is ``>= m`` the
    motion is certified; otherwise the state at half time is propagated, its
    clearance measured, and both halves are certified the same way, down to
    ``min_duration``. Clearance is 1-Lipschitz in the displacement of the body,
    so nothing between the checked states can come closer than the bound says.

    Sub-states are propagated with the model's RK4 on the shorter interval; the
    difference to the RK4 grid of the stored states is of the order of the
    integration error (below 1e-9 m here), far below any margin.

Without a clearance query (a plain ``isValid`` checker) no margin can be
certified: states along the motion are checked for validity at most
``fallback_resolution`` of body travel apart and the result says
``certified = False``.
"""

from __future__ import annotations

import copy
import itertools
import math
from collections.abc import Callable, Iterable

from ..dynamics.limits import MotionBounds
from ..dynamics.model import BODY_RATE
from ..typed import Vector

__all__ = ["MotionCertifier"]

Propagate = Callable[[Vector, Vector, float], Vector]
"""``propagate(state, thrusts, duration) -> state``: the model under one constant control."""

Pieces = Callable[[Vector, Vector, float, int], Iterable[Vector]]
"""``pieces(state, thrusts, duration, n)``: the states after each of ``n`` equal parts of the duration, each
propagated from the one before (lazily, so that a check that fails early propagates no further)."""


class MotionCertifier:
    """Certify motions of the model with a safety margin (see the module docstring).

    Parameters
    ----------
    propagate : callable
        ``propagate(state, thrusts, duration) -> state`` of the model.
    clearance : callable or None
        ``clearance(state) -> float`` [m], 0 in collision; None when only validity is known.
    valid : callable
        ``valid(state) -> bool``: bounds and validity checker.
    bounds : MotionBounds
        Of the model.
    body_radius : float
        Largest distance of a point of the robot's collision geometry from its centre [m].
    margin : float
        Safety margin [m], ``>= 0``.
    fallback_resolution : float
        Largest body travel between validity checks without a clearance query [m].
    min_duration : float
        Shortest sub-motion before a motion is declared uncertifiable [s].
    pieces : callable, optional
        ``pieces(state, thrusts, duration, n)`` (:data:`Pieces`) for the checks without a clearance query;
        by default ``n`` calls of ``propagate``. :func:`~kat_ompl.dynamics.model.integrate_pieces` gives
        the same states with less work per piece.
    """

    def __init__(
        self,
        propagate: Propagate,
        clearance: Callable[[Vector], float] | None,
        valid: Callable[[Vector], bool],
        bounds: MotionBounds,
        *,
        body_radius: float,
        margin: float,
        fallback_resolution: float = 0.001,
        min_duration: float = 1e-4,
        pieces: Pieces | None = None,
    ) -> None:
        self.propagate = propagate
        self.pieces = pieces
        self.clearance = clearance
        self.valid = valid
        self.bounds = bounds
        self.body_radius = body_radius
        self.margin = margin
        self.fallback_resolution = fallback_resolution
        self.min_duration = min_duration
        self.checks = 0

    def with_margin(self, margin: float) -> MotionCertifier:
        """The same certifier with another margin [m]."""
        other = copy.copy(self)
        other.margin = margin
        return other

    @property
    def certified(self) -> bool:
        """Whether a margin is really certified (a clearance query exists)."""
        return self.clearance is not None

    def state_clearance(self, s: Vector) -> float:
        """Clearance of a state [m]: the query's, or ``inf`` / 0 from validity alone."""
        self.checks += 1
        if self.clearance is None:
            return math.inf if self.valid(s) else 0.0
        return self.clearance(s) if self.valid(s) else 0.0

    def _speed_bound(self, a: Vector, b: Vector, tau: float) -> float:
        bd = self.bounds
        v = (math.hypot(a[7], a[8], a[9]) + math.hypot(b[7], b[8], b[9]) + bd.acceleration * tau) / 2.0
        w = (
            bd.rate_energy_norm(a[BODY_RATE]) + bd.rate_energy_norm(b[BODY_RATE]) + bd.moment / bd.inertia_min * tau
        ) / 2.0
        return v + self.body_radius * w

    def motion(self, a: Vector, u: Vector, tau: float, b: Vector, c_a: float, c_b: float) -> tuple[bool, float, float]:
        """Certify the motion from ``a`` under ``u`` for ``tau`` seconds to ``b``.

        ``c_a``, ``c_b`` are the clearances of the ends (from :meth:`state_clearance`).

        Returns
        -------
        (bool, float, float)
            Certified; the smallest clearance measured at a sub-state (``inf`` when none was needed);
            the proven lower bound over the motion [m].
        """
        if min(c_a, c_b) < self.margin:
            return False, min(c_a, c_b), 0.0
        if self.clearance is None:
            return self._fallback(a, u, tau, b)
        s = self._speed_bound(a, b, tau)
        lower = (c_a + c_b - s * tau) / 2.0 if abs(c_a - c_b) <= s * tau else min(c_a, c_b)
        if lower >= self.margin:
            return True, math.inf, lower
        if tau / 2.0 < self.min_duration:
            return False, min(c_a, c_b), lower
        half = tau / 2.0
        m = self.propagate(a, u, half)
        c_m = self.state_clearance(m)
        if c_m < self.margin:
            return False, c_m, 0.0
        ok1, seen1, low1 = self.motion(a, u, half, m, c_a, c_m)
        if not ok1:
            return False, min(seen1, c_m), low1
        ok2, seen2, low2 = self.motion(m, u, half, b, c_m, c_b)
        return ok2, min(seen1, seen2, c_m), min(low1, low2)

    def _fallback(self, a: Vector, u: Vector, tau: float, b: Vector) -> tuple[bool, float, float]:
        s = self._speed_bound(a, b, tau)
        n = max(1, math.ceil(s * tau / self.fallback_resolution))
        for x in itertools.islice(self._pieces(a, u, tau, n), n - 1):  # not the last: b, checked by the caller
            if self.state_clearance(x) <= 0.0:
                return False, 0.0, 0.0
        return True, math.inf, 0.0

    def _pieces(self, a: Vector, u: Vector, tau: float, n: int) -> Iterable[Vector]:
        if self.pieces is not None:
            return self.pieces(a, u, tau, n)
        return self._propagated(a, u, tau / n, n)

    def _propagated(self, x: Vector, u: Vector, d: float, n: int) -> Iterable[Vector]:
        for _ in range(n):
            x = self.propagate(x, u, d)
            yield x
