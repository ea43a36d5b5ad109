"""OMPL geometric planners by name: the choices of KAT's stage 1 and of ``kat bench --holonomic``."""

from __future__ import annotations

from collections.abc import Callable

from ompl import base as ob
from ompl import geometric as og

from .whitelist_rrt import WhitelistRRT

__all__ = ["GEOMETRIC_PLANNERS", "PlannerFactory"]

PlannerFactory = Callable[[ob.SpaceInformation], ob.Planner]
"""``factory(si) -> planner``: a planner class or a function building one."""


def _whitelist_off(si: ob.SpaceInformation) -> WhitelistRRT:
    """The paper's conventional RRT of Table I: WhitelistRRT with ``whitelist = False``, named apart."""
    planner = WhitelistRRT(si, whitelist=False)
    planner.setName("WhitelistRRT_off")
    return planner


GEOMETRIC_PLANNERS: dict[str, PlannerFactory] = {
    "whitelist_rrt": WhitelistRRT,
    "whitelist_rrt_off": _whitelist_off,
    "rrt": og.RRT,
    "rrtconnect": og.RRTConnect,
    "kpiece": og.KPIECE1,
    "bkpiece": og.BKPIECE1,
    "lbkpiece": og.LBKPIECE1,
    "prm": og.PRM,
}
"""Geometric planners by name (KAT's ``holonomic_planner`` option, ``kat bench --holonomic --planners``)."""
