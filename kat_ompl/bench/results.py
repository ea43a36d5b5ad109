"""A sweep's results grouped by experiment, and the flat row of one run shared by the CSV and the database."""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any

from .runner import RECORD_FIELDS

__all__ = ["ExperimentRuns", "FLY_COLUMNS", "RUN_COLUMNS", "run_row"]


RUN_COLUMNS = (
    "scene",
    "scene_file",
    "window_angle_deg",
    "planner",
    "planner_name",
    "run",
    "seed",
    "host",
    *RECORD_FIELDS,
)
"""The columns of :func:`run_row` before the executed success and the KAT report's (``kat_<field>``)."""

FLY_COLUMNS = ("fly_disturbance", "fly_trials", "fly_passed", "fly_rate", "fly_low", "fly_high")
"""Executed success of a run flown by ``kat bench --fly N`` (:func:`~kat_ompl.bench.runner.fly_record`):
disturbance name, trials, trials with no contact, their fraction and its 95% Wilson interval; empty otherwise."""


@dataclasses.dataclass(frozen=True)
class ExperimentRuns:
    """The results of one scene, in the order of its merged log (planners, then run index).

    Attributes
    ----------
    name : str
        Experiment name (the scene's name).
    window_angle_deg : float or None
        Largest window inclination of the scene [deg]; ``None`` without windows.
    results : sequence of dict
        Run results of :func:`~kat_ompl.bench.runner.run_one`.
    """

    name: str
    window_angle_deg: float | None
    results: Sequence[dict[str, Any]]


def run_row(exp: ExperimentRuns, result: dict[str, Any]) -> dict[str, Any]:
    """One run as a flat dict: :data:`RUN_COLUMNS`, :data:`FLY_COLUMNS`, then the KAT report's fields prefixed ``kat_``.

    ``seed`` is the seed OMPL's generator got (the sweep's seed plus the run index).
    """
    spec = result["spec"]
    row = {
        "scene": exp.name,
        "scene_file": spec["scene"],
        "window_angle_deg": exp.window_angle_deg,
        "planner": spec["planner"],
        "planner_name": result["planner_name"],
        "run": spec["run"],
        "seed": spec["seed"] + spec["run"],
        "host": result.get("host"),
        **result["record"],
    }
    fly = result.get("fly") or {}
    row.update({c: fly.get(c.removeprefix("fly_")) for c in FLY_COLUMNS})
    row.update({f"kat_{k}": v for k, v in (result.get("kat") or {}).items()})
    return row
