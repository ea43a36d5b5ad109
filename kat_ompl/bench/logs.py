"""OMPL benchmark log files: read one, merge the logs of single runs into one experiment, write it.

Each run of a sweep is its own ``ompl.tools.Benchmark`` (run count 1), so it
writes its own log. :func:`merge_logs` joins the logs of one scene into the
log one Benchmark over all planners and runs would have written: the header
(setup, CPU, enums) of the first, with the random seed, the runs per planner
and the total time of the sweep; each planner's common properties from its
first run; the union of the run properties (missing values left empty, as
OMPL writes them); the runs in the order given. OMPL's
``readBenchmarkLog`` then reads it as one experiment.

The format is the one ``Benchmark::saveResultsToStream`` writes (OMPL 2.0.1)::

    <header lines> ... |>>>  (setup and CPU blocks end with |>>>)
    <seed> is the random seed
    <t> seconds per run
    <m> MB per run
    <n> runs per planner
    <s> seconds spent to collect the data
    <k> enum type(s) + k lines
    <p> planners
    per planner: name; <c> common properties + c lines; <q> properties for each run + q lines;
    <r> runs + r lines "v; v; ...; "; then "." or <g> progress properties for each run + g lines,
    <r> runs + r lines "a,b,;a,b,;", "."
"""

from __future__ import annotations

import dataclasses
import re
from collections.abc import Sequence
from typing import Any

from ..errors import KATError

__all__ = ["BenchmarkLog", "PlannerLog", "format_log", "merge_logs", "parse_log"]


@dataclasses.dataclass
class PlannerLog:
    """One planner's part of a log.

    Attributes
    ----------
    name : str
        OMPL's name with its prefix, e.g. ``control_KAT``.
    common : list of str
        ``name = value`` lines of the planner's parameters.
    properties : list of str
        Run property declarations, ``name TYPE``.
    runs : list of dict
        Per run, property declaration to value (``""`` when missing).
    progress_properties : list of str or None
        Progress property declarations; ``None`` when the planner reports no progress.
    progress : list of list of dict
        Per run, the samples, each a declaration-to-value dict.
    """

    name: str
    common: list[str]
    properties: list[str]
    runs: list[dict[str, str]]
    progress_properties: list[str] | None = None
    progress: list[list[dict[str, str]]] = dataclasses.field(default_factory=list)

    def add_parameters(self, settings: dict[str, Any]) -> None:
        """Add ``name = value`` lines to the common properties (booleans as 0/1, as OMPL writes them), sorted.

        For Python planners, whose parameters the bindings cannot declare, so that
        ``plannerConfigs.settings`` and Planner Arena show them.
        """
        known = {line.split(" = ")[0] for line in self.common}
        lines = [f"{k} = {int(v) if isinstance(v, bool) else v}" for k, v in settings.items() if k not in known]
        self.common = sorted(self.common + lines)


@dataclasses.dataclass
class BenchmarkLog:
    """A parsed log: the header lines before ``<p> planners`` and the planners."""

    header: list[str]
    planners: list[PlannerLog]


class _Lines:
    """A cursor over a log's lines with the checks every count line needs."""

    def __init__(self, text: str, source: str) -> None:
        self.lines = text.split("\n")
        self.i = 0
        self.source = source

    def next(self) -> str:
        if self.i >= len(self.lines):
            raise KATError(f"{self.source}: the benchmark log ends early")
        line = self.lines[self.i]
        self.i += 1
        return line

    def count(self, pattern: str) -> int:
        line = self.next()
        m = re.fullmatch(rf"(\d+) {pattern}", line.strip())
        if m is None:
            raise KATError(f"{self.source}: line {self.i}: expected '<n> {pattern}', got {line!r}")
        return int(m.group(1))

    def take(self, n: int) -> list[str]:
        return [self.next() for _ in range(n)]


def _fields(values: list[str], names: Sequence[str], source: str, what: str) -> dict[str, str]:
    if len(values) != len(names):
        raise KATError(f"{source}: a {what} line has {len(values)} values for {len(names)} properties")
    return dict(zip(names, values, strict=True))


def _values(line: str, names: Sequence[str], source: str) -> dict[str, str]:
    """One run line ``v; v; ...; `` as a dict (split as ``readBenchmarkLog`` splits it)."""
    return _fields(line.split("; ")[:-1], names, source, "run")


def _samples(line: str, names: Sequence[str], source: str) -> list[dict[str, str]]:
    """One progress line ``a,b,;a,b,;`` as a list of dicts."""
    return [_fields(sample.split(",")[:-1], names, source, "progress") for sample in line.split(";")[:-1]]


def parse_log(text: str, source: str = "benchmark log") -> BenchmarkLog:
    """Parse the text of an OMPL benchmark log.

    Raises
    ------
    KATError
        If the text does not follow the format (the message names ``source`` and the line).
    """
    cur = _Lines(text, source)
    closing = max((i for i, ln in enumerate(cur.lines) if ln.strip() == "|>>>"), default=-1)
    header = []
    while True:
        line = cur.next()
        if cur.i - 1 > closing and re.fullmatch(r"\d+ planners?", line.strip()):
            n_planners = int(line.split()[0])
            break
        header.append(line)
    planners = []
    for _ in range(n_planners):
        name = cur.next()
        common = cur.take(cur.count("common properties"))
        props = [ln.strip() for ln in cur.take(cur.count("properties for each run"))]
        runs = [_values(ln, props, source) for ln in cur.take(cur.count("runs"))]
        planner = PlannerLog(name, common, props, runs)
        line = cur.next()
        if line.strip() != ".":
            cur.i -= 1
            planner.progress_properties = [ln.strip() for ln in cur.take(cur.count("progress properties for each run"))]
            planner.progress = [_samples(ln, planner.progress_properties, source) for ln in cur.take(cur.count("runs"))]
            if cur.next().strip() != ".":
                raise KATError(f"{source}: line {cur.i}: expected '.' after the progress of {name}")
        planners.append(planner)
    return BenchmarkLog(header, planners)


_HEADER_COUNTS = {
    "is the random seed": r"\S+ is the random seed",
    "runs per planner": r"-?\d+ runs per planner",
    "seconds spent to collect the data": r"\S+ seconds spent to collect the data",
}


def _total_time(log: BenchmarkLog) -> float:
    for line in log.header:
        if re.fullmatch(_HEADER_COUNTS["seconds spent to collect the data"], line.strip()):
            return float(line.split()[0])
    return 0.0


def merge_logs(logs: Sequence[BenchmarkLog], seed: int, runs_per_planner: int) -> BenchmarkLog:
    """Merge single-run logs of one experiment into one log.

    Parameters
    ----------
    logs : sequence of BenchmarkLog
        In the order the planners and runs are to appear (planners in order of first appearance).
    seed : int
        Written as the experiment's random seed (the sweep's base seed).
    runs_per_planner : int
        Written as the runs per planner.
    """
    if not logs:
        raise KATError("no benchmark logs to merge")
    replacements = {
        "is the random seed": f"{seed} is the random seed",
        "runs per planner": f"{runs_per_planner} runs per planner",
        "seconds spent to collect the data": (
            f"{sum(_total_time(log) for log in logs):g} seconds spent to collect the data"
        ),
    }
    header = []
    for line in logs[0].header:
        for key, pattern in _HEADER_COUNTS.items():
            if re.fullmatch(pattern, line.strip()):
                line = replacements[key]
        header.append(line)
    merged: dict[str, PlannerLog] = {}
    for log in logs:
        for p in log.planners:
            into = merged.setdefault(p.name, PlannerLog(p.name, p.common, [], []))
            into.properties = sorted(set(into.properties) | set(p.properties))
            earlier = len(into.runs)
            into.runs += p.runs
            if p.progress_properties is not None:
                if into.progress_properties is None:
                    into.progress_properties, into.progress = [], [[] for _ in range(earlier)]
                into.progress_properties = sorted(set(into.progress_properties) | set(p.progress_properties))
                into.progress += p.progress
            elif into.progress_properties is not None:
                into.progress += [[] for _ in p.runs]
    return BenchmarkLog(header, list(merged.values()))


def format_log(log: BenchmarkLog) -> str:
    """The text of a log, as ``Benchmark::saveResultsToStream`` writes it."""
    out = list(log.header)
    out.append(f"{len(log.planners)} planners")
    for p in log.planners:
        out += [p.name, f"{len(p.common)} common properties", *p.common]
        out += [f"{len(p.properties)} properties for each run", *p.properties]
        out.append(f"{len(p.runs)} runs")
        out += ["".join(f"{run.get(name, '')}; " for name in p.properties) for run in p.runs]
        if p.progress_properties is not None:
            names = p.progress_properties
            out += [f"{len(names)} progress properties for each run", *names, f"{len(p.progress)} runs"]
            out += ["".join("".join(f"{s.get(n, '')}," for n in names) + ";" for s in run) for run in p.progress]
        out.append(".")
    return "\n".join(out) + "\n"
