"""The quadrotor state propagator for OMPL control planners.

The 2.0 bindings cannot subclass ``oc.StatePropagator`` from Python ("no
constructor defined"), so the propagator is a callable ``(start, control,
duration, result)`` handed to ``setStatePropagator``; OMPL then reports
``canPropagateBackward() == True`` and passes negative durations for backward
propagation, which the model integrates backward in time.

OMPL keeps the callable inside a C++ ``StatePropagator``, and
``si.getStatePropagator()`` gives back only that opaque C++ object (no bound
methods, not the Python callable). :func:`propagator_of` therefore asks the
``SpaceInformation`` itself: it propagates one step through ``si`` while a
thread-local question is open, and a :class:`QuadrotorPropagator` called
during that step answers with itself instead of integrating. No registry keyed
by ``id()`` keeps spaces or SpaceInformation objects alive (which made
nanobind report leaked instances at exit and memory grow with every setup),
and the answer is always the propagator OMPL actually calls.
"""

from __future__ import annotations

import contextlib
import threading
from collections.abc import Iterator
from typing import Any

from ompl import control as oc

from ..errors import KATError
from .model import DEFAULT_INTEGRATION_STEP, QuadrotorModel, integrate, integrate_pieces
from .spaces import array_to_state, state_to_array

__all__ = ["QuadrotorPropagator", "attach", "propagator_of"]


class _Question(threading.local):
    """The open :func:`propagator_of` question of this thread: ``asking`` and the ``answer``."""

    asking: bool = False
    answer: QuadrotorPropagator | None = None


_QUESTION = _Question()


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

    def __init__(self, model: QuadrotorModel, step: float = DEFAULT_INTEGRATION_STEP) -> None:
        if not step > 0:
            raise KATError(f"propagator.step: must be > 0, got {step!r}")
        self.model = model
        self.step = float(step)

    def propagate_array(self, s: Any, u: Any, duration: float) -> list[float]:
        """Propagate a 13-vector for ``duration`` seconds (negative: backward)."""
        return integrate(self.model, s, self._saturated(u), duration, self.step)

    def propagate_pieces(self, s: Any, u: Any, duration: float, pieces: int) -> Iterator[list[float]]:
        """The states after each of ``pieces`` equal parts of ``duration`` [s], lazily.

        What ``pieces`` calls of :meth:`propagate_array`, each from the state before, return
        (:func:`~kat_ompl.dynamics.model.integrate_pieces`).
        """
        return integrate_pieces(self.model, s, self._saturated(u), duration, pieces, self.step)

    def _saturated(self, u: Any) -> list[float]:
        lo, hi = self.model.min_thrust, self.model.max_thrust
        return [min(max(float(f), lo), hi) for f in u]

    def __call__(self, start: Any, control: Any, duration: float, result: Any) -> None:
        if _QUESTION.asking:  # propagator_of wants to know who propagates for this si
            _QUESTION.answer = self
            return
        u = (control[0], control[1], control[2], control[3])
        array_to_state(self.propagate_array(state_to_array(start), u, duration), result)

    def canPropagateBackward(self) -> bool:  # noqa: N802 (OMPL's name)
        """The model integrates backward in time."""
        return True


def attach(si: oc.SpaceInformation, propagator: QuadrotorPropagator) -> None:
    """Set ``propagator`` on ``si``; :func:`propagator_of` then finds it."""
    si.setStatePropagator(propagator)


def propagator_of(si: oc.SpaceInformation) -> QuadrotorPropagator | None:
    """The :class:`QuadrotorPropagator` that ``si`` propagates with (set by :func:`attach`), if any.

    One step is propagated through ``si`` from a sampled state with the question
    open: a :class:`QuadrotorPropagator` answers without integrating. Any other
    propagator callable set on ``si`` runs once for that step (its result is
    discarded) and the answer is ``None``, as it is when ``si`` has no propagator.
    """
    if getattr(si, "getStatePropagator", None) is None or si.getStatePropagator() is None:
        return None  # a geometric SpaceInformation, or no propagator set
    state, result, control = si.allocState(), si.allocState(), si.allocControl()
    si.getStateSpace().allocDefaultStateSampler().sampleUniform(state)
    si.getControlSpace().allocDefaultControlSampler().sample(control)
    _QUESTION.asking, _QUESTION.answer = True, None
    try:
        with contextlib.suppress(Exception):  # a foreign propagator failing on the sample is not ours
            si.propagate(state, control, 1, result)
    finally:
        answer = _QUESTION.answer
        _QUESTION.asking, _QUESTION.answer = False, None
    return answer
