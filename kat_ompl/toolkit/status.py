"""The name of an ``ob.PlannerStatus``, for every status a planner can return.

OMPL 2.0.1's ``PlannerStatus::asString`` (C++, not the bindings) has no case for ``ABORT`` and
``INFEASIBLE`` and returns "Unknown status" for them, although both are statuses KAT returns on
purpose (no quadrotor model; a window no attitude of the robot passes). :func:`status_text` is
``asString`` with those two named; the command line and the benchmark records use it.
"""

from __future__ import annotations

from typing import Any

from ompl import base as ob

__all__ = ["MISSING_NAMES", "status_text"]

MISSING_NAMES = {
    ob.PlannerStatus.ABORT: "Abort",
    ob.PlannerStatus.INFEASIBLE: "Infeasible",
}
"""Names of the statuses OMPL's ``asString`` calls "Unknown status"."""


def status_text(status: Any) -> str:
    """The name of ``status`` (an ``ob.PlannerStatus`` or a ``PlannerStatusType``), e.g. "Exact solution"."""
    full = status if isinstance(status, ob.PlannerStatus) else ob.PlannerStatus(status)
    text = full.asString()
    if text == "Unknown status":
        for kind, name in MISSING_NAMES.items():
            if full == kind:
                return name
    return text
