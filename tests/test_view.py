"""``kat view``: the page's contents, its errors, and the page itself in headless Chromium."""

from __future__ import annotations

import contextlib
import html.parser
import io
import json
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from kat_ompl.cli import main
from kat_ompl.io.trajectory import read_csv, read_plan
from kat_ompl.viz.viewer import MAX_FRAMES, build_figure, frame_rows, load_trials

from .conftest import SCENES

pytestmark = pytest.mark.xdist_group("test_view")  # all on one worker: the module fixtures are made once
CHROMIUM = shutil.which("chromium")
needs_chromium = pytest.mark.skipif(
    CHROMIUM is None, reason="chromium not found on PATH (Debian: apt-get install chromium; .ci/run does this)"
)


def kat(*args: str) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(list(args))
    return code, out.getvalue(), err.getvalue()


@pytest.fixture(scope="module")
def flight(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A planned one-wall flight (about 5 s) and its page; returns the folder holding traj.{csv,json,html}."""
    folder = tmp_path_factory.mktemp("view")
    code, _, err = kat("plan", str(SCENES / "one_wall_50.toml"), "--out", str(folder / "traj.csv"))
    assert code == 0, err
    code, out, err = kat("view", str(folder / "traj.json"))
    assert code == 0, err
    assert f"wrote {folder / 'traj.html'}" in out
    return folder


def test_page_is_self_contained_and_small(flight: Path) -> None:
    page = (flight / "traj.html").read_text(encoding="utf-8")
    assert not re.search(r"<script[^>]*\bsrc=", page), "every script must be inlined"
    assert not re.search(r"<link[^>]*\bhref=", page)
    assert "Plotly.newPlot" in page and "Plotly.addFrames" in page
    assert 'id="kat-state"' in page
    assert len(page) < 8_000_000  # plotly.js is about 4.8 MB of it
    assert not list(flight.glob(".traj.html.*")), "no temporary file left behind"


def test_frames_cover_the_flight_and_the_window_passage(flight: Path) -> None:
    f = read_plan(flight / "traj.json")
    times = f.trajectory.times
    assert len(f.passage_times) == 1
    rows = frame_rows(times, f.passage_times, MAX_FRAMES)
    assert rows[0] == 0 and rows[-1] == len(times) - 1
    assert len(rows) <= MAX_FRAMES + 1
    assert np.isclose(times[rows], f.passage_times[0]).any()
    fig = build_figure(f)
    assert len(fig.frames) == len(rows)
    names = [(t.type, t.name) for t in fig.data]
    assert ("mesh3d", "obstacles") in names and ("mesh3d", "robot") in names
    assert ("scatter3d", "windows") in names and ("scatter3d", "path") in names


def test_bad_input_is_one_line_and_exit_2(flight: Path, tmp_path: Path) -> None:
    meta = json.loads((flight / "traj.json").read_text())
    (tmp_path / "no_csv.json").write_text(json.dumps(meta))  # its traj.csv is not in tmp_path
    (tmp_path / "broken.json").write_text('{"csv": "traj.csv", ')
    (tmp_path / "other.json").write_text('{"answer": 42}')
    (tmp_path / "bad_csv.json").write_text(json.dumps(dict(meta, csv="bad.csv")))
    (tmp_path / "bad.csv").write_text((flight / "traj.csv").read_text().splitlines()[0] + "\n1,2,x\n")
    cases = {
        "missing.json": "cannot read",
        "no_csv.json": "cannot read its trajectory",
        "broken.json": "not valid JSON",
        "other.json": "missing field 'csv'",
        "bad_csv.json": "bad.csv: line 2: expected 19 values, got 3",
    }
    for name, message in cases.items():
        code, out, err = kat("view", str(tmp_path / name))
        assert code == 2, name
        assert err.startswith("kat: error: ") and err.count("\n") == 1 and message in err, err
        assert out == ""
    assert not list(tmp_path.glob("*.html"))
    code, _, err = kat("view", str(flight / "traj.json"), "--html", str(tmp_path / "nowhere" / "x.html"))
    assert code == 2 and "does not exist" in err


class _State(html.parser.HTMLParser):
    """The attributes of ``<div id="kat-state">`` in a dumped DOM."""

    def __init__(self) -> None:
        super().__init__()
        self.attrs: dict[str, str] = {}

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        found = dict(attrs)
        if found.get("id") == "kat-state":
            self.attrs = {k: v or "" for k, v in found.items()}


def _open_in_chromium(page: Path, t: float, work: Path) -> tuple[dict[str, str], Path]:
    """Load ``page#t=...`` in headless Chromium; the page's state attributes and a screenshot."""
    shot = work / f"shot_{t:g}.png"
    run = subprocess.run(
        [
            CHROMIUM,
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--enable-unsafe-swiftshader",
            "--disable-quic",
            "--no-first-run",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            f"--user-data-dir={work / f'profile_{t:g}'}",
            "--virtual-time-budget=5000",
            "--window-size=1400,900",
            f"--screenshot={shot}",
            "--dump-dom",
            f"{page.resolve().as_uri()}#t={t}",
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert run.returncode == 0, run.stderr[-2000:]
    parser = _State()
    parser.feed(run.stdout)
    assert parser.attrs.get("data-t"), "the page script did not write its state"
    return parser.attrs, shot


def _pixels(png: Path) -> np.ndarray:
    from PIL import Image  # matplotlib's dependency

    with Image.open(png) as im:
        return np.asarray(im.convert("RGB"), dtype=np.int16)


@pytest.mark.slow  # two headless Chromium page loads, end to end
@needs_chromium
def test_the_page_draws_the_scene_and_moves_the_robot(flight: Path, tmp_path: Path) -> None:
    f = read_plan(flight / "traj.json")
    traj = read_csv(flight / "traj.csv")
    times, positions = traj.times, traj.states[:, :3]
    spacing = times[-1] / (MAX_FRAMES - 1)
    seen = []
    for wanted in (0.5, float(f.passage_times[0])):  # early in the flight, then at the first window
        state, shot = _open_in_chromium(flight / "traj.html", wanted, tmp_path)
        traces = [tuple(x) for x in json.loads(state["data-traces"])]
        assert ("mesh3d", "obstacles") in traces and ("mesh3d", "robot") in traces
        assert ("scatter3d", "windows") in traces and ("scatter3d", "path") in traces
        assert state["data-gl"] == "1", "no WebGL canvas: the 3D scene was not drawn"
        t = float(state["data-t"])
        assert abs(t - wanted) <= spacing / 2 + 1e-9
        row = int(np.argmin(np.abs(times - t)))
        assert times[row] == pytest.approx(t, abs=1e-9)
        shown = np.array([float(state[f"data-{a}"]) for a in "xyz"])
        drawn = np.array([float(v) for v in state["data-mean"].split(",")])
        np.testing.assert_allclose(shown, positions[row], atol=1e-9)
        np.testing.assert_allclose(drawn, positions[row], atol=2e-4)  # a centred box: vertex mean = centre
        seen.append((drawn, _pixels(shot)))
    (a, shot_a), (b, shot_b) = seen
    assert np.linalg.norm(a - b) > 1.0, "the robot did not move between the two times"
    assert shot_a.shape == shot_b.shape
    left = slice(0, shot_a.shape[1] // 2)  # the 3D scene: the robot, not only the time cursors, moved
    changed = np.abs(shot_a[:, left] - shot_b[:, left]).sum(axis=2) > 60
    assert changed.sum() > 200, "the 3D view did not change between the two times"


def _fly_folder(folder: Path, scene: str, trials: list[tuple[int, bool, str]], paths: dict[str, np.ndarray]) -> Path:
    """A hand-made ``kat fly --out`` folder (only the fields ``kat view`` reads)."""
    folder.mkdir()
    records = [{"trial": t, "passed": ok, "failed_at": where} for t, ok, where in trials]
    doc = {"scene": scene, "disturbance_name": "indoor", "trials": records}
    (folder / "fly.json").write_text(json.dumps(doc))
    np.savez(folder / "paths.npz", **paths)
    return folder


def test_executed_trials_are_drawn_over_the_plan(flight: Path, tmp_path: Path) -> None:
    f = read_plan(flight / "traj.json")
    plan = f.trajectory.states[:, :3]
    touched = plan[:40] + [0.0, 0.0, 0.05]
    trials = [(0, True, ""), (1, False, "window 1"), (2, True, "")]
    paths = {"trial0": plan, "trial1": touched, "trial2": plan + 0.01}
    fly = _fly_folder(tmp_path / "fly", f.scene.name, trials, paths)
    page = tmp_path / "with_trials.html"
    code, out, err = kat("view", str(flight / "traj.json"), "--html", str(page), "--trials", str(fly))
    assert code == 0, err
    text = page.read_text(encoding="utf-8")
    assert "executed (indoor): 2 of 3 trials passed" in text
    fig = build_figure(f, load_trials(fly, f))
    by_name = {t.name: t for t in fig.data}
    green, red, ends = by_name["executed: passed"], by_name["executed: touched"], by_name["executed: contact"]
    assert np.isnan(np.asarray(green.x, dtype=float)).sum() == 2  # two passed paths, each NaN-terminated
    np.testing.assert_allclose(np.asarray(red.z, dtype=float)[:40], np.round(touched[:, 2], 4))
    assert "trial 1: failed at window 1" in red.text
    np.testing.assert_allclose([ends.x[0], ends.y[0], ends.z[0]], np.round(touched[-1], 4))
    # the robot and its frames are still the trace the frames animate
    robot = [i for i, t in enumerate(fig.data) if t.name == "robot"]
    assert fig.frames[0].traces[0] == robot[0]
    assert robot[0] > [i for i, t in enumerate(fig.data) if t.name == "executed: contact"][0]


@pytest.mark.slow  # kat fly of a real plan, end to end (test_executed_trials_are_drawn_over_the_plan is quick)
def test_real_kat_fly_output_is_drawn(flight: Path, tmp_path: Path) -> None:
    pytest.importorskip("rotorpy", reason="kat fly needs rotorpy (pip install 'kat_ompl[sim]')")
    fly = tmp_path / "fly"
    code, _, err = kat("fly", str(flight / "traj.json"), "--trials", "1", "--disturbance", "nominal", "--out", str(fly))
    assert code == 0, err
    f = read_plan(flight / "traj.json")
    executed = load_trials(fly, f)
    assert list(executed.trials) == [0] and bool(executed.passed[0])
    green = {t.name: t for t in build_figure(f, executed).data}["executed: passed"]
    xyz = np.column_stack([green.x, green.y, green.z]).astype(float)[:-1]
    with np.load(fly / "paths.npz") as npz:
        np.testing.assert_allclose(xyz, np.round(npz["trial0"], 4))
    assert np.abs(xyz[-1] - f.trajectory.states[-1, :3]).max() < 0.01  # nominal: it ends where the plan ends


def test_bad_trials_folder_is_one_line_and_exit_2(flight: Path, tmp_path: Path) -> None:
    name = read_plan(flight / "traj.json").scene.name
    path = {"trial0": np.zeros((3, 3))}
    cases = {
        tmp_path / "missing": "fly.json: cannot read",
        _fly_folder(tmp_path / "other", "two_walls_85", [(0, True, "")], path): "the trials were flown in",
        _fly_folder(tmp_path / "empty", name, [], path): "trials: expected a non-empty list",
        _fly_folder(tmp_path / "badrec", name, [(0, "yes", "")], path): "trials[0]: expected trial",  # type: ignore[list-item]
        _fly_folder(tmp_path / "nopath", name, [(1, True, "")], path): "trial1: expected a finite (n, 3) array",
        _fly_folder(tmp_path / "flat", name, [(0, True, "")], {"trial0": np.zeros(3)}): "trial0: expected",
    }
    (tmp_path / "badnpz").mkdir()
    (tmp_path / "badnpz" / "fly.json").write_text((tmp_path / "flat" / "fly.json").read_text())
    (tmp_path / "badnpz" / "paths.npz").write_text("not a zip")
    cases[tmp_path / "badnpz"] = "not a paths.npz written by kat fly"
    for folder, message in cases.items():
        page = tmp_path / f"{folder.name}.html"
        code, out, err = kat("view", str(flight / "traj.json"), "--html", str(page), "--trials", str(folder))
        assert code == 2, folder
        assert err.startswith("kat: error: ") and err.count("\n") == 1 and message in err, err
        assert out == "" and not page.exists()
