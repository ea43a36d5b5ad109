"""Names ``kat bench`` needs before it runs anything (its ``--help``), importing no OMPL module."""

from __future__ import annotations

__all__ = ["DEFAULT_PLANNERS"]


DEFAULT_PLANNERS = {
    False: ("kat", "rrt", "kpiece", "est"),
    True: ("whitelist_rrt", "whitelist_rrt_off", "rrt", "rrtconnect", "kpiece"),
}
"""The planners of a sweep when ``--planners`` is not given, by holonomic mode."""
