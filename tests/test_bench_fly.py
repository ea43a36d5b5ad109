"""``kat bench --fly N``: the executed success of each verified KAT run in its files, tables and database."""

from __future__ import annotations

import csv
import json
import sqlite3
import subprocess
import sys
from pathlib import Path

import pytest

from kat_ompl.bench.runner import RunSpec
from kat_ompl.cli import main

from .conftest import SCENES

pytest.importorskip("rotorpy", reason="kat bench --fly needs rotorpy (pip install 'kat_ompl[sim]')")

pytestmark = pytest.mark.xdist_group("test_bench_fly")  # all on one worker: the module fixtures are made once
KAT = [sys.executable, "-c", "import sys; from kat_ompl.cli import main; sys.exit(main())"]
SWEEP = [str(SCENES / "one_wall_50.toml"), "--planners", "kat,rrt", "--runs", "2", "--time", "6", "--fly", "2"]
"""KAT solves one_wall_50 in 1 to 2 s; 6 s leaves room for a loaded machine (the two sweeps must solve alike)."""


def kat(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([*KAT, *args], cwd=cwd, capture_output=True, text=True, timeout=900)


def run_results(out: Path) -> dict[str, dict]:
    return {str(p.relative_to(out)): json.loads(p.read_text()) for p in sorted(out.glob("runs/*/*/run_*.json"))}


@pytest.fixture(scope="module")
def flown(tmp_path_factory: pytest.TempPathFactory) -> dict:
    """The same small sweep with --fly 2 under indoor, twice in two folders, the first resumed once."""
    root = tmp_path_factory.mktemp("bench_fly")
    first = kat("bench", *SWEEP, "--workers", "2", "--out", str(root / "a"), cwd=root)
    second = kat("bench", *SWEEP, "--workers", "2", "--out", str(root / "b"), cwd=root)
    before = {p: p.read_bytes() for p in (root / "a").glob("runs/*/*/run_*.json")}
    resumed = kat("bench", *SWEEP, "--out", str(root / "a"), "--resume", cwd=root)
    return {"root": root, "first": first, "second": second, "before": before, "resumed": resumed}


@pytest.mark.slow
def test_verified_kat_runs_are_flown_and_recorded(flown: dict) -> None:
    assert flown["first"].returncode == 0, flown["first"].stderr[-2000:]
    out = flown["root"] / "a"
    results = run_results(out)
    kat_runs = [r for name, r in results.items() if "/kat/" in name]
    assert len(kat_runs) == 2 and all(r["record"]["verified"] for r in kat_runs), "KAT must solve one_wall_50"
    for r in kat_runs:
        fly = r["fly"]
        seed = r["spec"]["seed"] + r["spec"]["run"]
        assert fly["trials"] == 2 and fly["disturbance"] == "indoor" and fly["seed"] == seed
        # a trial that passed the window can still fail at the goal (it ended away from the plan's end)
        assert fly["window1_attempted"] == 2 and 0 <= fly["passed"] <= fly["window1_passed"] <= 2
        assert fly["low"] <= fly["rate"] <= fly["high"] and fly["rate"] == fly["passed"] / 2
        assert r["spec"]["fly"] == 2 and r["spec"]["disturbance"] == "indoor"
    assert all("fly" not in r and "fly" not in r["spec"] for name, r in results.items() if "/rrt/" in name)
    identity = json.loads((out / "sweep.json").read_text())
    assert identity["fly"]["trials"] == 2 and identity["fly"]["values"]["motor_time_constant"] == 0.02

    db = out / "benchmark.db"
    with sqlite3.connect(db) as conn:
        rows = conn.execute(
            "SELECT b.seed, f.seed, f.trials, f.passed, f.window1_attempted, f.disturbance FROM fly_runs f "
            "JOIN bench_runs b ON b.runid = f.runid JOIN plannerConfigs p ON p.id = f.plannerid ORDER BY b.run"
        ).fetchall()
        names = {
            n for (n,) in conn.execute("SELECT p.name FROM fly_runs f JOIN plannerConfigs p ON p.id = f.plannerid")
        }
    assert names == {"control_KAT"}
    assert [(a, b, t, k) for a, b, t, k, _, _ in rows] == [
        (r["spec"]["seed"] + r["spec"]["run"], r["fly"]["seed"], 2, r["fly"]["passed"]) for r in kat_runs
    ]
    assert all(attempted == 2 and name == "indoor" for *_, attempted, name in rows)

    with open(out / "summary.csv") as f:
        summary = {row["planner"]: row for row in csv.DictReader(f)}
    passed = sum(r["fly"]["passed"] for r in kat_runs)
    assert summary["kat"]["fly_trials"] == "4" and summary["kat"]["fly_passed"] == str(passed)
    assert float(summary["kat"]["fly_low"]) <= float(summary["kat"]["fly_rate"]) == passed / 4
    assert summary["rrt"]["fly_trials"] == ""
    md = (out / "summary.md").read_text()
    assert "executed success (indoor)" in md and f"| {passed}/4 = {100 * passed / 4:.0f}% [" in md
    with open(out / "runs.csv") as f:
        runs = [row for row in csv.DictReader(f) if row["planner"] == "kat"]
    assert sorted(int(row["fly_passed"]) for row in runs) == sorted(r["fly"]["passed"] for r in kat_runs)


@pytest.mark.slow
def test_flown_runs_are_reproducible_and_resumable(flown: dict) -> None:
    assert flown["second"].returncode == 0 and flown["resumed"].returncode == 0, flown["resumed"].stderr[-2000:]
    a, b = run_results(flown["root"] / "a"), run_results(flown["root"] / "b")
    assert a.keys() == b.keys()
    for name in a:
        assert a[name].get("fly") == b[name].get("fly"), name  # the same seeds fly the same trials
    after = {p: p.read_bytes() for p in (flown["root"] / "a").glob("runs/*/*/run_*.json")}
    assert after == flown["before"], "resuming a finished sweep re-ran (or rewrote) runs"
    assert "4 runs, 4 resumed and 0 run now" in flown["resumed"].stdout
    assert "trials passed (indoor)" in flown["first"].stderr  # the progress lines say how the flights went
    other = kat("bench", *SWEEP[:-1], "3", "--out", str(flown["root"] / "a"), "--resume", cwd=flown["root"])
    assert other.returncode == 2 and "differs in fly" in other.stderr


def test_spec_without_fly_keeps_the_old_run_files() -> None:
    spec = RunSpec("/s.toml", "s", "kat", 0, 1, 6.0)
    assert set(spec.as_dict()) == {"scene", "scene_name", "planner", "run", "seed", "time", "holonomic"}
    flown = RunSpec("/s.toml", "s", "kat", 0, 1, 6.0, fly=3, disturbance="indoor")
    assert RunSpec.from_dict(json.loads(json.dumps(flown.as_dict()))) == flown
    assert flown.timeout > spec.timeout


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--fly", "-1"], "--fly: must be >= 0"),
        (["--fly", "2", "--holonomic", "--planners", "whitelist"], "--fly: executes control paths"),
        (["--fly", "2", "--disturbance", "bogus"], "--disturbance bogus: neither a named model"),
    ],
)
def test_bad_fly_arguments_are_one_line_and_exit_2(tmp_path: Path, capsys, args: list[str], message: str) -> None:
    code = main(["bench", str(SCENES / "one_wall_0.toml"), *args, "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and err.startswith("kat: error: ") and message in err, err
    assert not (tmp_path / "out").exists()
