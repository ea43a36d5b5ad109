"""The quadrotor state propagator for OMPL control planners.

The 2.0 bindings cannot subclass ``oc.StatePropagator`` from Python ("no
constructor defined"), so the propagator is a callable ``(start, control,
duration, result)`` handed to ``setStatePropagator``; OMPL then reports
``canPropagateBackward() == True`` and passes negative durations for backward
propagation, which the model integrates backward in time. OMPL keeps only a
C++ wrapper of the callable, so :func:`attach` also records the propagator
for :func:`propagator_of`, through which planners find the model.
"""

from __future__ import annotations

from typing import Any

from ompl import control as oc

from ..errors import KATError
from .model import QuadrotorModel, integrate
from .spaces import array_to_state, state_to_array

_ATTACHED: dict[int, tuple[Any, QuadrotorPropagator]] = {}


class QuadrotorPropagator:
    """Propagate a compound quadrotor state under constant rotor thrusts.

    Parameters
    ----------
    model : QuadrotorModel
    step : float
        RK4 integration step [s]; a control of duration ``d`` is integrated
        in ``ceil(|d| / step)`` equal steps. Thrusts outside the rotor bounds
        saturate.
    """

    def __init__(self, model: QuadrotorModel, step: float = 0.005) -> None:
        if not step > 0:
            raise KATError(f"propagator.step: must be > 0, got {step!r}")
        self.model = model
        self.step = float(step)

    def propagate_array(self, s: Any, u: Any, duration: float) -> list[float]:
        """Propagate a 13-vector for ``duration`` seconds (negative: backward)."""
        lo, hi = self.model.min_thrust, self.model.max_thrust
        sat = [min(max(float(f), lo), hi) for f in u]
        return integrate(self.model, s, sat, duration, self.step)

    def __call__(self, start: Any, control: Any, duration: float, result: Any) -> None:
        u = (control[0], control[1], control[2], control[3])
        array_to_state(self.propagate_array(state_to_array(start), u, duration), result)

    def canPropagateBackward(self) -> bool:  # noqa: N802 (OMPL's name)
        """The model integrates backward in time."""
        return True


def attach(si: oc.SpaceInformation, propagator: QuadrotorPropagator) -> None:
    """Set ``propagator`` on ``si`` and remember it for :func:`propagator_of`."""
    si.setStatePropagator(propagator)
    _ATTACHED[id(si)] = (si, propagator)


def propagator_of(si: oc.SpaceInformation) -> QuadrotorPropagator | None:
    """The :class:`QuadrotorPropagator` attached to ``si`` with :func:`attach`, if any."""
    entry = _ATTACHED.get(id(si))
    return entry[1] if entry is not None and entry[0] is si else None
