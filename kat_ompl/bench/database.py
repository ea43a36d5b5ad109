"""The sweep's SQLite database: OMPL's own tables, plus what OMPL does not record.

:func:`build_database` runs OMPL's ``ompl.tools.readBenchmarkLog`` (tables
``experiments``, ``plannerConfigs``, ``runs``, ``progress``, ``enums``: what
Planner Arena reads) and ``computeViews`` (as OMPL's
``ompl_benchmark_statistics.py`` does) on the merged logs, then adds

``bench_runs``
    one row per run of every planner: ``runid`` (= ``runs.id``), ``experimentid``,
    ``plannerid``, ``run`` (index), ``seed`` (given to ``RNG.setSeed``), ``scene_file``,
    ``window_angle_deg``, ``host`` and :data:`~kat_ompl.bench.runner.RECORD_FIELDS`
    (OMPL's status and ``solved``, the re-check ``verified`` and its reason, path figures);
``kat_runs``
    one row per KAT run, same keys, and every field of ``KATReport.as_dict()`` (stage
    times ``time_<stage>``, ``passages``, ``escape_speeds`` per window, ``max_speed``, ...);
``planner_settings``
    ``(experimentid, plannerid, name, value)``: ``planner.settings()`` of the Python planners
    (KAT, WhitelistRRT), for which the bindings record no parameters;
``fly_runs``
    with ``kat bench --fly N``: one row per flown run (KAT, verified), same keys, and the
    executed success of :func:`~kat_ompl.bench.runner.fly_record`: ``disturbance`` (name),
    ``seed`` (of the trials: the run's seed), ``trials``, ``passed`` (trials with no contact
    at all), ``rate``, ``low``, ``high`` (95% Wilson interval), ``window<i>_passed`` and
    ``window<i>_attempted`` per window (a trial attempts a window when it passed every one
    before it), ``position_error_median``/``_worst`` [m] and
    ``attitude_error_deg_median``/``_worst`` [deg] of the per-trial largest tracking errors.
    Empty without ``--fly``.

The database is built in a temporary file beside the target and moved over it
with ``os.replace``, so it is never seen half-written.
"""

from __future__ import annotations

import contextlib
import io
import sqlite3
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from ompl import tools as ot

from ..files import replacing
from ..planners.kat import KATReport
from .results import ExperimentRuns, run_row
from .runner import RECORD_FIELDS

__all__ = ["EXTRA_TABLES", "OMPL_TABLES", "build_database"]


OMPL_TABLES = ("experiments", "plannerConfigs", "enums", "runs", "progress")
"""The tables ``readBenchmarkLog`` makes, which Planner Arena reads."""
EXTRA_TABLES = ("bench_runs", "kat_runs", "planner_settings", "fly_runs")
"""The tables :func:`build_database` adds."""

_KEYS = """runid INTEGER PRIMARY KEY, experimentid INTEGER, plannerid INTEGER, run INTEGER,
    {columns},
    FOREIGN KEY (runid) REFERENCES runs(id) ON DELETE CASCADE,
    FOREIGN KEY (experimentid) REFERENCES experiments(id) ON DELETE CASCADE,
    FOREIGN KEY (plannerid) REFERENCES plannerConfigs(id) ON DELETE CASCADE"""

_BENCH_COLUMNS = {"seed": "INTEGER", "scene_file": "TEXT", "window_angle_deg": "REAL", "host": "TEXT", **RECORD_FIELDS}


def _sql_type(value: Any) -> str:
    if isinstance(value, bool):
        return "BOOLEAN"
    if isinstance(value, int):
        return "INTEGER"
    if isinstance(value, float):
        return "REAL"
    return "TEXT"


def _kat_columns(experiments: Sequence[ExperimentRuns]) -> dict[str, str]:
    """The fields of ``KATReport.as_dict()`` and every further key of the reports (stage times), with types."""
    columns = {key: _sql_type(value) for key, value in KATReport().as_dict().items()}
    for exp in experiments:
        for result in exp.results:
            for key, value in (result.get("kat") or {}).items():
                if value is not None and key not in columns:
                    columns[key] = _sql_type(value)
    return columns


def _fly_columns(experiments: Sequence[ExperimentRuns]) -> dict[str, str]:
    """Every key of the runs' ``fly`` dicts (the window columns depend on the scenes), with types."""
    columns: dict[str, str] = {}
    for exp in experiments:
        for result in exp.results:
            for key, value in (result.get("fly") or {}).items():
                if key not in columns:
                    columns[key] = (
                        "REAL"
                        if key in ("rate", "low", "high") or key.endswith(("_median", "_worst"))
                        else _sql_type(value)
                    )
    return columns or {"disturbance": "TEXT"}


def _run_ids(conn: sqlite3.Connection) -> dict[tuple[str, str], list[tuple[int, int, int]]]:
    """``(experiment, planner name without control_/geometric_) -> [(runid, experimentid, plannerid)]`` in id order."""
    rows = conn.execute(
        "SELECT runs.id, runs.experimentid, runs.plannerid, experiments.name, plannerConfigs.name FROM runs "
        "JOIN experiments ON experiments.id = runs.experimentid "
        "JOIN plannerConfigs ON plannerConfigs.id = runs.plannerid ORDER BY runs.id"
    )
    ids: dict[tuple[str, str], list[tuple[int, int, int]]] = {}
    for runid, expid, plannerid, exp, planner in rows:
        name = planner.removeprefix("control_").removeprefix("geometric_")
        ids.setdefault((exp, name), []).append((runid, expid, plannerid))
    return ids


def _insert(conn: sqlite3.Connection, table: str, row: dict[str, Any]) -> None:
    names = ", ".join(f'"{k}"' for k in row)
    conn.execute(f"INSERT INTO {table} ({names}) VALUES ({', '.join('?' * len(row))})", list(row.values()))


def _add_tables(conn: sqlite3.Connection, experiments: Sequence[ExperimentRuns]) -> None:
    kat_columns = _kat_columns(experiments)
    fly_columns = _fly_columns(experiments)
    for table, columns in (("bench_runs", _BENCH_COLUMNS), ("kat_runs", kat_columns), ("fly_runs", fly_columns)):
        decl = ",\n    ".join(f'"{name}" {kind}' for name, kind in columns.items())
        conn.execute(f"CREATE TABLE {table} ({_KEYS.format(columns=decl)})")
    conn.execute(
        """CREATE TABLE planner_settings (experimentid INTEGER, plannerid INTEGER, name TEXT, value TEXT,
        PRIMARY KEY (experimentid, plannerid, name),
        FOREIGN KEY (experimentid) REFERENCES experiments(id) ON DELETE CASCADE,
        FOREIGN KEY (plannerid) REFERENCES plannerConfigs(id) ON DELETE CASCADE)"""
    )
    ids = _run_ids(conn)
    for exp in experiments:
        taken: dict[str, int] = {}
        for result in exp.results:
            name = result["planner_name"]
            k = taken.get(name, 0)
            taken[name] = k + 1
            runid, expid, plannerid = ids[(exp.name, name)][k]
            row = run_row(exp, result)
            keys = {"runid": runid, "experimentid": expid, "plannerid": plannerid, "run": row["run"]}
            _insert(conn, "bench_runs", {**keys, **{c: row[c] for c in _BENCH_COLUMNS}})
            if result.get("kat") is not None:
                _insert(conn, "kat_runs", {**keys, **{c: result["kat"].get(c) for c in kat_columns}})
            if result.get("fly"):
                _insert(conn, "fly_runs", {**keys, **{c: result["fly"].get(c) for c in fly_columns}})
            if k == 0 and result.get("settings"):
                for key, value in result["settings"].items():
                    _insert(
                        conn,
                        "planner_settings",
                        {"experimentid": expid, "plannerid": plannerid, "name": key, "value": str(value)},
                    )


def build_database(path: Path, logfiles: Sequence[Path], experiments: Sequence[ExperimentRuns]) -> None:
    """Make the sweep's database at ``path`` from the merged logs and the run results.

    Parameters
    ----------
    path : Path
        The database file; replaced atomically when complete.
    logfiles : sequence of Path
        One merged log per experiment, in the order of ``experiments``.
    experiments : sequence of ExperimentRuns
        The results behind each log, in the log's run order.
    """
    with replacing(path) as tmp:
        with contextlib.redirect_stdout(io.StringIO()):  # readBenchmarkLog prints each file and planner
            ot.readBenchmarkLog(str(tmp), [str(f) for f in logfiles], moveitformat=False)
        ot.computeViews(str(tmp), False)
        with contextlib.closing(sqlite3.connect(tmp)) as conn:
            _add_tables(conn, experiments)
            conn.commit()
