"""``kat bench``: a small sweep through local workers (interrupted and resumed) and a Dask cluster.

The sweep is two scenes x (KAT, control RRT) x 2 runs of 6 s. Its database must have the
schema OMPL's own tools write (compared with a database made by ``readBenchmarkLog`` from a
plain ``Benchmark`` log) and load in Planner Arena when that is installed.
"""

from __future__ import annotations

import contextlib
import csv
import io
import os
import signal
import sqlite3
import subprocess
import sys
from pathlib import Path

import pytest
from ompl import tools as ot

from kat_ompl.bench.database import EXTRA_TABLES, OMPL_TABLES
from kat_ompl.bench.logs import format_log, merge_logs, parse_log
from kat_ompl.bench.runner import RunSpec, run_isolated
from kat_ompl.cli import main

from .conftest import SCENES, read_until

pytestmark = pytest.mark.xdist_group("test_bench")  # all on one worker: the module fixtures are made once
KAT = [sys.executable, "-c", "import sys; from kat_ompl.cli import main; sys.exit(main())"]
SWEEP = [
    str(SCENES / "one_wall_0.toml"),
    str(SCENES / "one_wall_30.toml"),
    "--planners",
    "kat,rrt",
    "--runs",
    "2",
    "--time",
    "4",
]
"""KAT solves one_wall_0 and one_wall_30 in 1 to 2.2 s (at least 2 of its 4 runs must); control RRT never does."""
RUNS = 2 * 2 * 2

PLAIN_BENCHMARK = """
import contextlib, io, sys
from ompl import control as oc, tools as ot, util as ou
from kat_ompl.planners.kat import KAT
from kat_ompl.setup import control_setup
from kat_ompl.world.scene import load_scene
ou.setLogLevel(ou.LOG_WARN)
ss = control_setup(load_scene(sys.argv[1]))
b = ot.Benchmark(ss, "plain")
b.addPlanner(KAT(ss.getSpaceInformation()))
b.addPlanner(oc.RRT(ss.getSpaceInformation()))
req = ot.Request()
req.maxTime, req.runCount, req.displayProgress = 1.0, 1, False
b.benchmark(req)
b.saveResultsToFile("plain.log")
with contextlib.redirect_stdout(io.StringIO()):
    ot.readBenchmarkLog("plain.db", ["plain.log"], moveitformat=False)
ot.computeViews("plain.db", False)
"""


def kat(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([*KAT, *args], cwd=cwd, capture_output=True, text=True, timeout=600)


def progress_lines(stderr: str) -> list[str]:
    return [ln for ln in stderr.splitlines() if ln.startswith("kat bench: ") and " runs, elapsed " in ln]


def query(db: Path, sql: str) -> list[tuple]:
    with sqlite3.connect(db) as conn:
        return conn.execute(sql).fetchall()


def columns(db: Path, table: str) -> list[str]:
    return [row[1] for row in query(db, f"PRAGMA table_info({table})")]


def result_files(out: Path) -> dict[Path, bytes]:
    return {p: p.read_bytes() for p in sorted((out / "runs").glob("*/*/run_*.json"))}


@pytest.fixture(scope="module")
def interrupted_sweep(tmp_path_factory: pytest.TempPathFactory) -> dict:
    """The sweep with 2 local workers, killed (process group, SIGTERM) after 2 runs, then resumed."""
    root = tmp_path_factory.mktemp("bench")
    out = root / "out"
    first = subprocess.Popen(
        [*KAT, "bench", *SWEEP, "--workers", "2", "--out", str(out)],
        cwd=root,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    # each progress line comes after its run's file is written
    read_until(first.stderr, lambda line: bool(progress_lines(line)) and len(result_files(out)) >= 2, 300)
    os.killpg(first.pid, signal.SIGTERM)
    first.wait(timeout=60)
    before = result_files(out)
    resumed = kat("bench", *SWEEP, "--workers", "2", "--out", str(out), "--resume", cwd=root)
    return {"root": root, "out": out, "before": before, "resumed": resumed}


@pytest.mark.slow
def test_interrupted_sweep_resumes_without_losing_or_repeating_runs(interrupted_sweep: dict) -> None:
    out, before, resumed = interrupted_sweep["out"], interrupted_sweep["before"], interrupted_sweep["resumed"]
    assert 2 <= len(before) < RUNS
    assert resumed.returncode == 0, resumed.stderr
    assert len(progress_lines(resumed.stderr)) == RUNS - len(before)
    assert progress_lines(resumed.stderr)[-1].startswith(f"kat bench: {RUNS}/{RUNS} runs")
    after = result_files(out)
    assert len(after) == RUNS
    assert all(after[p] == data for p, data in before.items())  # finished runs were kept, not run again
    db = out / "benchmark.db"
    keys = query(
        db,
        "SELECT e.name, p.name, b.run FROM bench_runs b JOIN experiments e ON e.id = b.experimentid "
        "JOIN plannerConfigs p ON p.id = b.plannerid",
    )
    assert sorted(keys) == sorted(
        (s, f"control_{p}", r) for s in ("one_wall_0", "one_wall_30") for p in ("KAT", "RRT") for r in (0, 1)
    )
    assert query(db, "SELECT COUNT(*) FROM runs") == [(RUNS,)]
    # Each bench_runs row points at its own OMPL run: same time. Not compared with '=': readBenchmarkLog hands
    # SQLite the log's text, and SQLite's text-to-REAL conversion (3.40) is off by one ulp for about 1 string
    # in 10^4, where Python's float() of the same text is exact.
    assert query(
        db,
        "SELECT COUNT(*) FROM runs JOIN bench_runs ON bench_runs.runid = runs.id "
        "WHERE ABS(runs.time - bench_runs.time) <= 1e-12 * MAX(1.0, runs.time)",
    ) == [(RUNS,)]
    assert not (out / "tmp").exists() and not list(out.rglob("*.tmp*"))  # temporary files are named .NAME.PID.tmpSUFFIX
    assert not list(interrupted_sweep["root"].glob("*.console"))  # OMPL's console files went into --out


@pytest.mark.slow  # it needs the interrupted 8-run sweep
def test_outputs_of_a_sweep(interrupted_sweep: dict) -> None:
    out = interrupted_sweep["out"]
    assert sorted(p.name for p in (out / "logs").iterdir()) == ["one_wall_0.log", "one_wall_30.log"]
    assert len(list((out / "console").glob("*/*/run_*.console"))) == RUNS
    assert "control_KAT" in (out / "console" / "one_wall_0" / "kat" / "run_0000.console").read_text()
    with open(out / "runs.csv") as f:
        rows = list(csv.DictReader(f))
    assert sorted((r["scene"], r["planner"], r["run"], r["seed"]) for r in rows) == sorted(
        (s, p, str(r), str(1 + r)) for s in ("one_wall_0", "one_wall_30") for p in ("kat", "rrt") for r in (0, 1)
    )
    for r in rows:
        assert r["verified"] in {"0", "1"} and r["ompl_solved"] in {"0", "1"}
        assert r["verified"] == "0" or r["ompl_solved"] == "1"
        assert (r["max_speed"] != "") == (r["verified"] == "1")
        assert (r["kat_time_total"] != "") == (r["planner"] == "kat")
    assert sum(r["verified"] == "1" for r in rows if r["planner"] == "kat") >= 2
    with open(out / "summary.csv") as f:
        summary = list(csv.DictReader(f))
    assert [(s["scene"], s["planner"]) for s in summary] == [
        ("one_wall_0", "kat"),
        ("one_wall_0", "rrt"),
        ("one_wall_30", "kat"),
        ("one_wall_30", "rrt"),
    ]
    assert all(float(s["time_q1"]) <= float(s["time_median"]) <= float(s["time_q3"]) for s in summary)
    md = (out / "summary.md").read_text()
    assert md.startswith("| scene | planner | runs |") and md.count("\n") == 6
    assert md in interrupted_sweep["resumed"].stdout
    plots = sorted(p.name for p in (out / "plots").iterdir())
    assert plots == ["one_wall_0.png", "one_wall_30.png", "one_wall_angles.png"]
    assert all((out / "plots" / p).stat().st_size > 10_000 for p in plots)
    with open(out / "planner_settings.csv") as f:
        settings = list(csv.DictReader(f))
    assert {"scene": "one_wall_0", "planner": "kat", "name": "speed_step", "value": "0.25"} in settings


@pytest.mark.slow  # it needs the interrupted 8-run sweep
def test_database_has_ompl_schema_plus_kat_tables(interrupted_sweep: dict, tmp_path: Path) -> None:
    db, here = interrupted_sweep["out"] / "benchmark.db", tmp_path
    plain = subprocess.run(
        [sys.executable, "-c", PLAIN_BENCHMARK, str(SCENES / "one_wall_0.toml")],
        cwd=here,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert plain.returncode == 0, plain.stderr
    plain_db = here / "plain.db"

    def objects(path: Path) -> set[tuple[str, str]]:
        return {(t, n) for t, n in query(path, "SELECT type, name FROM sqlite_master") if not n.startswith("sqlite_")}

    assert objects(db) == objects(plain_db) | {("table", t) for t in EXTRA_TABLES}
    for table in OMPL_TABLES:  # the order of the runs columns follows the first planner's properties
        assert set(columns(db, table)) == set(columns(plain_db, table)), table
    assert columns(db, "bench_runs")[:4] == ["runid", "experimentid", "plannerid", "run"]
    assert query(db, "SELECT name, runcount, seed FROM experiments") == [
        ("one_wall_0", 2, "1"),
        ("one_wall_30", 2, "1"),
    ]
    # the views Planner Arena's "best planner" queries use
    assert len(query(db, "SELECT * FROM bestPlannerConfigsPerExperiment")) == 4  # 2 scenes x 2 planners
    assert {p for (p,) in query(db, "SELECT name FROM plannerConfigs")} == {"control_KAT", "control_RRT"}


@pytest.mark.slow  # it needs the interrupted 8-run sweep
def test_kat_figures_and_settings_are_in_the_database(interrupted_sweep: dict) -> None:
    db = interrupted_sweep["out"] / "benchmark.db"
    kat_rows = query(
        db,
        "SELECT k.passages, k.escape_speeds, k.time_total, k.max_speed, b.max_speed, b.verified, "
        "k.solved FROM kat_runs k JOIN bench_runs b ON b.runid = k.runid",
    )
    assert len(kat_rows) == 4
    for passages, escape, total, k_speed, b_speed, verified, solved in kat_rows:
        assert total > 0
        if verified:
            assert solved == 1 and passages == 1 and escape
            assert b_speed == pytest.approx(k_speed, rel=1e-9)  # the re-check measures what KAT reported
    assert query(
        db,
        "SELECT COUNT(*) FROM kat_runs k JOIN runs r ON r.id = k.runid "
        "JOIN plannerConfigs p ON p.id = r.plannerid WHERE p.name != 'control_KAT'",
    ) == [(0,)]
    settings = dict(
        query(
            db,
            "SELECT s.name, s.value FROM planner_settings s JOIN plannerConfigs p "
            "ON p.id = s.plannerid WHERE p.name = 'control_KAT' AND s.experimentid = 1",
        )
    )
    assert settings["speed_step"] == "0.25" and settings["holonomic_planner"] == "whitelist_rrt"
    (kat_config,) = query(db, "SELECT settings FROM plannerConfigs WHERE name = 'control_KAT'")[0]
    assert "speed_step = 0.25" in kat_config


@pytest.mark.filterwarnings("ignore::DeprecationWarning")  # raised inside shiny, which plannerarena imports
@pytest.mark.slow  # it needs the interrupted 8-run sweep
def test_planner_arena_loads_the_database(interrupted_sweep: dict) -> None:
    arena = pytest.importorskip("plannerarena.database", reason="plannerarena is not installed")
    data = arena.load_database(interrupted_sweep["out"] / "benchmark.db")
    assert data["problem_names"] == ["one_wall_0", "one_wall_30"]
    assert data["runs"].height == RUNS
    assert set(data["planner_configs"]["planner"].cast(str).to_list()) == {"KAT", "RRT"}
    assert "time" in data["attributes"] and "solved" in data["attributes"]


@pytest.mark.slow  # it needs the interrupted 8-run sweep
def test_an_output_folder_is_never_overwritten_by_another_sweep(interrupted_sweep: dict, capsys) -> None:
    out = str(interrupted_sweep["out"])
    assert main(["bench", *SWEEP, "--out", out]) == 2
    assert "already holds this sweep: pass --resume" in capsys.readouterr().err
    assert main(["bench", *SWEEP, "--runs", "3", "--out", out, "--resume"]) == 2
    assert "holds a different sweep (differs in runs)" in capsys.readouterr().err
    assert main(["bench", *SWEEP, "--out", str(interrupted_sweep["root"])]) == 2
    assert "not empty and holds no kat bench sweep" in capsys.readouterr().err


@pytest.mark.slow
def test_the_same_sweep_on_a_dask_cluster(interrupted_sweep: dict, tmp_path: Path) -> None:
    distributed = pytest.importorskip("dask.distributed", reason="dask[distributed] is not installed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        done = kat("bench", *SWEEP, "--scheduler", cluster.scheduler_address, "--out", "out", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert len(progress_lines(done.stderr)) == RUNS
    db, local_db = tmp_path / "out" / "benchmark.db", interrupted_sweep["out"] / "benchmark.db"
    sql = (
        "SELECT e.name, p.name, b.run, b.seed FROM bench_runs b JOIN experiments e ON e.id = b.experimentid "
        "JOIN plannerConfigs p ON p.id = b.plannerid ORDER BY b.runid"
    )
    assert query(db, sql) == query(local_db, sql)
    assert query(db, "SELECT COUNT(*) FROM runs") == [(RUNS,)]
    assert len(list((tmp_path / "out" / "console").glob("*/*/run_*.console"))) == RUNS
    assert not list(tmp_path.glob("*.console"))


@pytest.mark.slow
def test_holonomic_sweep_keeps_the_two_whitelist_variants_apart(tmp_path: Path) -> None:
    done = kat(
        "bench",
        str(SCENES / "one_wall_0.toml"),
        "--holonomic",
        "--planners",
        "whitelist_rrt,whitelist_rrt_off",
        "--runs",
        "1",
        "--time",
        "1",
        "--workers",
        "2",
        "--out",
        "out",
        cwd=tmp_path,
    )
    assert done.returncode == 0, done.stderr
    db = tmp_path / "out" / "benchmark.db"
    assert query(db, "SELECT name FROM plannerConfigs ORDER BY id") == [
        ("geometric_WhitelistRRT",),
        ("geometric_WhitelistRRT_off",),
    ]
    assert query(
        db,
        "SELECT p.name, s.value FROM planner_settings s JOIN plannerConfigs p ON p.id = s.plannerid "
        "WHERE s.name = 'whitelist' ORDER BY p.id",
    ) == [("geometric_WhitelistRRT", "True"), ("geometric_WhitelistRRT_off", "False")]
    for verified, ompl_solved, reason, speed in query(
        db, "SELECT verified, ompl_solved, verify_reason, max_speed FROM bench_runs"
    ):
        assert verified == ompl_solved and speed is None
        assert verified or reason


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--planners", "kat,bogus"], "unknown planner 'bogus'"),
        (["--planners", "sst"], "OMPL 2.0.1's Python bindings cannot construct ompl.control.SST"),
        (["--planners", "kat,pdst"], "OMPL 2.0.1's Python bindings cannot construct ompl.control.PDST"),
        (["--planners", "kat", "--holonomic"], "unknown planner 'kat' for --holonomic"),
        (["--planners", "kat,kat"], "'kat' given twice"),
        (["--runs", "0"], "--runs: must be >= 1"),
        (["--time", "-1"], "--time: must be a finite number > 0"),
        (["--seed", "0"], "--seed"),
        (["--workers", "0"], "--workers: must be >= 1"),
        (["--workers", "2", "--scheduler", "tcp://127.0.0.1:1"], "--workers and --scheduler"),
        (["--runs", "two"], "invalid int value"),
    ],
)
def test_bad_arguments_are_one_line_and_exit_2(tmp_path: Path, capsys, args: list[str], message: str) -> None:
    # the sst/pdst cases pin a binding limit: when they fail, upstream fixed it and the sweep can use them
    code = main(["bench", str(SCENES / "one_wall_0.toml"), *args, "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert code == 2
    if "invalid int value" not in message:  # argparse prints usage, then one error line
        assert err.count("\n") == 1 and err.startswith("kat: error: ")
    assert message in err and "Traceback" not in err
    assert not (tmp_path / "out").exists()


def test_a_missing_scene_is_one_line_and_exit_2(tmp_path: Path, capsys) -> None:
    code = main(
        ["bench", str(SCENES / "one_wall_0.toml"), str(tmp_path / "no_such.toml"), "--out", str(tmp_path / "o")]
    )
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "no_such.toml" in err
    assert not (tmp_path / "o").exists()


def test_a_run_that_gives_no_result_is_a_failure_not_an_exception() -> None:
    spec = RunSpec(str(SCENES / "one_wall_0.toml"), "one_wall_0", "sst", 0, 1, 1.0)
    result = run_isolated(spec)
    assert set(result) == {"spec", "error"} and result["spec"] == spec.as_dict()
    assert result["error"].startswith("the run process exited with status 2: ")
    assert "cannot construct" in result["error"]


def test_scheduler_without_dask_is_one_line_and_exit_2(tmp_path: Path, capsys, monkeypatch) -> None:
    monkeypatch.setitem(sys.modules, "dask.distributed", None)  # as if dask[distributed] were not installed
    code = main(
        ["bench", str(SCENES / "one_wall_0.toml"), "--scheduler", "tcp://127.0.0.1:1", "--out", str(tmp_path / "o")]
    )
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "--scheduler needs Dask: pip install" in err
    assert not (tmp_path / "o").exists()


LOG_WITH_PROGRESS = """OMPL version 2.0.1
Experiment e
Running on h
Starting at 2026-01-01 00:00:00
<<<|
setup
|>>>
<<<|
cpu
|>>>
{seed} is the random seed
1 seconds per run
4096 MB per run
1 runs per planner
{total} seconds spent to collect the data
1 enum type
status|Unknown status|Timeout
1 planners
geometric_X
1 common properties
range = 1
{nprops} properties for each run
{props}
1 runs
{values}
2 progress properties for each run
iterations INTEGER
time REAL
1 runs
{progress}
.
"""


def test_merging_logs_keeps_every_run_property_and_progress(tmp_path: Path) -> None:
    a = LOG_WITH_PROGRESS.format(
        seed=2, total=1.5, nprops=2, props="solved BOOLEAN\ntime REAL", values="1; 0.5; ", progress="1,0.1,;2,0.2,;"
    )
    b = LOG_WITH_PROGRESS.format(
        seed=3, total=2.5, nprops=2, props="memory REAL\ntime REAL", values="9; 0.7; ", progress="5,0.1,;"
    )
    assert format_log(parse_log(a)) == a
    merged = merge_logs([parse_log(a), parse_log(b)], seed=2, runs_per_planner=2)
    text = format_log(merged)
    assert "2 is the random seed\n" in text and "2 runs per planner\n" in text and "4 seconds spent" in text
    assert "3 properties for each run\nmemory REAL\nsolved BOOLEAN\ntime REAL\n2 runs\n; 1; 0.5; \n9; ; 0.7; \n" in text
    (tmp_path / "m.log").write_text(text)
    with contextlib.redirect_stdout(io.StringIO()):
        ot.readBenchmarkLog(str(tmp_path / "m.db"), [str(tmp_path / "m.log")], moveitformat=False)
    assert query(tmp_path / "m.db", "SELECT memory, solved, time FROM runs") == [(None, 1, 0.5), (9.0, None, 0.7)]
    assert query(tmp_path / "m.db", "SELECT runid, time, iterations FROM progress ORDER BY runid, time") == [
        (1, 0.1, 1),
        (1, 0.2, 2),
        (2, 0.1, 5),
    ]
