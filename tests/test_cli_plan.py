"""``kat plan``: the main job from the command line, its files, and its errors."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from kat_ompl.cli import main
from kat_ompl.io.trajectory import HEADER

from .conftest import ROOT, SCENES

KAT = [sys.executable, "-c", "import sys; from kat_ompl.cli import main; sys.exit(main())"]


def kat(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([*KAT, *args], cwd=cwd, capture_output=True, text=True, timeout=300)


def _refly_segment(meta: dict, s: np.ndarray, u: np.ndarray, dt: float) -> np.ndarray:
    """An independent RK4 flight of one row, from the JSON's description alone."""
    m = meta["model"]
    mass, g = m["mass"], np.array(m["gravity_vector"])
    j = np.array(m["inertia"])
    mixer = np.array(m["mixer"])
    step = meta["integration"]["step"]

    def f(x: np.ndarray) -> np.ndarray:
        q = x[3:7]
        w, a, b, c = q
        r = np.array(
            [
                [1 - 2 * (b * b + c * c), 2 * (a * b - w * c), 2 * (a * c + w * b)],
                [2 * (a * b + w * c), 1 - 2 * (a * a + c * c), 2 * (b * c - w * a)],
                [2 * (a * c - w * b), 2 * (b * c + w * a), 1 - 2 * (a * a + b * b)],
            ]
        )
        wrench = mixer @ u
        om = x[10:13]
        qdot = 0.5 * np.array(
            [
                -a * om[0] - b * om[1] - c * om[2],
                w * om[0] + b * om[2] - c * om[1],
                w * om[1] + c * om[0] - a * om[2],
                w * om[2] + a * om[1] - b * om[0],
            ]
        )
        return np.concatenate([x[7:10], qdot, wrench[0] / mass * r[:, 2] + g, (wrench[1:] - np.cross(om, j * om)) / j])

    n = max(1, int(np.ceil(dt / step - 1e-9)))
    h = dt / n
    x = s.copy()
    for _ in range(n):
        k1 = f(x)
        k2 = f(x + h / 2 * k1)
        k3 = f(x + h / 2 * k2)
        k4 = f(x + h * k3)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        x[3:7] /= np.linalg.norm(x[3:7])
    return x


@pytest.mark.slow
def test_plan_two_walls_50_writes_a_reflyable_trajectory(tmp_path: Path) -> None:
    out = kat("plan", str(SCENES / "two_walls_50.toml"), "--out", "traj.csv", "--plot", "traj.png", cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    assert "solved: yes" in out.stdout and "window 2: escape speed" in out.stdout
    lines = (tmp_path / "traj.csv").read_text().splitlines()
    assert lines[0] == ",".join(HEADER)
    data = np.loadtxt(tmp_path / "traj.csv", delimiter=",", skiprows=1)
    assert np.all(data[-1, 14:19] == 0.0)
    meta = json.loads((tmp_path / "traj.json").read_text())
    for key in ("model", "robot", "scene", "seed", "stage_times", "integration", "passage_times"):
        assert key in meta
    assert meta["robot"] == {"type": "box", "size": [0.5, 0.5, 0.12], "frame": "body, centred"}
    assert np.allclose(np.diff(data[:, 0]), data[:-1, 18])
    worst = 0.0
    for k in range(0, len(data) - 1, 7):  # every 7th row, to keep the test short
        s, u, dt = data[k, 1:14], data[k, 14:18], data[k, 18]
        nxt = _refly_segment(meta, s, u, dt)
        d = nxt - data[k + 1, 1:14]
        d[3:7] = min(np.abs(nxt[3:7] - data[k + 1, 4:8]).max(), np.abs(nxt[3:7] + data[k + 1, 4:8]).max())
        worst = max(worst, float(np.abs(d).max()))
    assert worst < 1e-4
    assert data[:, 14:18].min() >= meta["model"]["min_thrust"] - 1e-12
    assert data[:, 14:18].max() <= meta["model"]["max_thrust"] + 1e-12
    assert (tmp_path / "traj.png").stat().st_size > 10_000


@pytest.mark.slow
def test_same_seed_same_path(tmp_path: Path) -> None:
    runs = []
    for name in ("a.csv", "b.csv"):
        out = kat("plan", str(SCENES / "one_wall_30.toml"), "--seed", "7", "--out", name, cwd=tmp_path)
        assert out.returncode == 0, out.stderr
        runs.append((tmp_path / name).read_bytes())
    assert runs[0] == runs[1]


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["plan", "no_such_scene.toml"], "no_such_scene.toml"),
        (["plan", str(SCENES / "one_wall_0.toml"), "--time", "0"], "--time"),
        (["plan", str(SCENES / "one_wall_0.toml"), "--set", "speed_step=-1"], "KAT.speed_step"),
        (["plan", str(SCENES / "one_wall_0.toml"), "--set", "bogus=1"], "unknown option"),
        (["plan", str(SCENES / "one_wall_0.toml"), "--out", "missing/dir/t.csv"], "does not exist"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(
    tmp_path: Path, args: list[str], message: str, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture
) -> None:
    """In this process (``tests/test_bad_input.py`` runs the installed command on bad input too)."""
    monkeypatch.chdir(tmp_path)
    assert main(args) == 2
    err = capsys.readouterr().err
    errors = [ln for ln in err.splitlines() if ln.startswith("kat: error:")]
    assert len(errors) == 1 and message in errors[0]
    assert "Traceback" not in err
    assert not list(tmp_path.rglob("*.csv"))


def test_the_program_prints_one_line_for_a_bad_option(tmp_path: Path) -> None:
    out = kat("plan", str(SCENES / "one_wall_0.toml"), "--set", "speed_step=-1", "--out", "t.csv", cwd=tmp_path)
    assert out.returncode == 2 and out.stdout == ""
    assert out.stderr.count("\n") == 1 and out.stderr.startswith("kat: error: ") and "KAT.speed_step" in out.stderr
    assert list(tmp_path.iterdir()) == []


def test_unsolved_run_writes_nothing(tmp_path: Path) -> None:
    out = kat(
        "plan",
        str(SCENES / "two_walls_85.toml"),
        "--time",
        "0.3",
        "--out",
        "t.csv",
        "--set",
        "holonomic_space=se3",
        cwd=tmp_path,
    )
    assert out.returncode == 1
    assert "solved: no" in out.stdout
    assert not (tmp_path / "t.csv").exists() and not (tmp_path / "t.json").exists()
    assert os.listdir(tmp_path) == []  # not even a temporary file


def test_readme_main_command_is_the_plan_command() -> None:
    readme = (ROOT / "README.md").read_text()
    assert "kat plan scenes/two_walls_50.toml --out traj.csv --plot traj.png" in readme
