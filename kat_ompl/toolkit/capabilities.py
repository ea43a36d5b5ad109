"""What a validity checker offers beyond OMPL's ``isValid``, probed in one place.

KAT and :func:`~kat_ompl.toolkit.verify.check_path` work with any ``ob.StateValidityChecker``
(a plain Python function included). A Python checker class may offer more, and the package's
own :class:`~kat_ompl.setup.setups.SceneValidityChecker` offers all of it:

* ``clearance(state) -> float``: distance [m] from the robot to the obstacles (OMPL's own
  method name), which lets the motions be certified with a margin in continuous time;
* ``point_clearance(x, y, z) -> float``: distance [m] from a point to the obstacles, for the
  lifted lead path of stage 1;
* ``body_radius``: radius [m] of a sphere around the body centre that holds the robot;
* ``impassable_windows(margin) -> list[str]``: openings that no attitude can pass with
  ``margin`` [m] (a quick, exact refusal of an impossible problem);
* ``polling(poll)``: a context manager within which a long query calls ``poll()`` after a
  bounded amount of work, so that a deadline is heard of inside it (dense clusters of obstacles).

:class:`ClearanceChecker` and the others are the :class:`typing.Protocol` of each method;
:func:`capabilities` is the only place that probes a checker for them.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from contextlib import AbstractContextManager
from typing import Any, Protocol, runtime_checkable

from ompl import base as ob

__all__ = [
    "DEFAULT_BODY_RADIUS",
    "BodyRadius",
    "CheckerCapabilities",
    "ClearanceChecker",
    "PointClearanceChecker",
    "PollingChecker",
    "WindowChecker",
    "capabilities",
]

DEFAULT_BODY_RADIUS = 0.5
"""Body radius [m] assumed when neither an option nor the validity checker gives one."""


@runtime_checkable
class ClearanceChecker(Protocol):
    """A checker whose ``clearance(state)`` [m] is a real distance (OMPL's base class returns 0)."""

    def clearance(self, state: Any) -> float: ...


@runtime_checkable
class PointClearanceChecker(Protocol):
    """A checker with a workspace distance query ``point_clearance(x, y, z)`` [m]."""

    def point_clearance(self, x: float, y: float, z: float) -> float: ...


@runtime_checkable
class PollingChecker(Protocol):
    """A checker whose long queries can poll a deadline: within ``with polling(poll):``, they call ``poll()``
    after a bounded amount of work, and an exception it raises ends the query."""

    def polling(self, poll: Callable[[], None]) -> AbstractContextManager[None]: ...


@runtime_checkable
class BodyRadius(Protocol):
    """A checker that knows its robot's size: ``body_radius`` [m]."""

    body_radius: float


@runtime_checkable
class WindowChecker(Protocol):
    """A checker that can refuse openings no attitude passes: ``impassable_windows(margin)``."""

    def impassable_windows(self, margin: float) -> list[str]: ...


@dataclasses.dataclass(frozen=True)
class CheckerCapabilities:
    """What one validity checker offers (None or False: not offered).

    Attributes
    ----------
    clearance : bool
        ``clearance(state)`` is a distance, not OMPL's default 0.
    point_clearance : callable or None
        ``point_clearance(x, y, z) -> float`` [m].
    body_radius : float or None
        The robot's body radius [m].
    impassable_windows : callable or None
        ``impassable_windows(margin) -> list[str]``.
    polling : callable or None
        ``polling(poll)``, a context manager within which long queries call ``poll()``.
    """

    clearance: bool
    point_clearance: Callable[[float, float, float], float] | None
    body_radius: float | None
    impassable_windows: Callable[[float], list[str]] | None
    polling: Callable[[Callable[[], None]], AbstractContextManager[None]] | None = None

    def radius(self, default: float = DEFAULT_BODY_RADIUS) -> float:
        """The body radius [m], ``default`` when the checker gives none."""
        return default if self.body_radius is None else self.body_radius


def capabilities(checker: Any) -> CheckerCapabilities:
    """Probe ``checker`` (a ``si.getStateValidityChecker()``) for the optional methods, once.

    OMPL's own ``StateValidityChecker`` (what a plain Python function becomes) has a ``clearance``
    that always returns 0, so only a subclass's ``clearance`` counts.
    """
    return CheckerCapabilities(
        clearance=type(checker) is not ob.StateValidityChecker and isinstance(checker, ClearanceChecker),
        point_clearance=checker.point_clearance if isinstance(checker, PointClearanceChecker) else None,
        body_radius=float(checker.body_radius) if isinstance(checker, BodyRadius) else None,
        impassable_windows=checker.impassable_windows if isinstance(checker, WindowChecker) else None,
        polling=checker.polling if isinstance(checker, PollingChecker) else None,
    )
