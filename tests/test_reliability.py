"""Reliability: quiet exits, no growth across setups, honest exit statuses (issue 14)."""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from ompl import control as oc

from kat_ompl.cli import main
from kat_ompl.dynamics.model import QuadrotorModel
from kat_ompl.dynamics.propagator import QuadrotorPropagator, attach, propagator_of
from kat_ompl.dynamics.spaces import make_control_space, make_state_space
from kat_ompl.errors import SceneError
from kat_ompl.files import remove_stale_temporaries, temporary_path, write_atomic
from kat_ompl.setup import control_setup
from kat_ompl.world.scene import load_scene

from .conftest import ROOT, SCENES, wait_until


def python(code: str, cwd: Path = ROOT) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", code], cwd=cwd, capture_output=True, text=True, timeout=300)


KAT = "import sys; from kat_ompl.cli import main; sys.exit(main(sys.argv[1:]))"


def as_in_a_terminal() -> None:
    """In the child before it starts: Ctrl-C at its default, as in a terminal.

    A shell starts a background job (``pytest ... &``) with SIGINT ignored, and Python keeps an
    ignored SIGINT ignored; then the Ctrl-C tests would test nothing but the shell.
    """
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def kat(*args: str, cwd: Path = ROOT) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", KAT, *args], cwd=cwd, capture_output=True, text=True, timeout=300)


# ---------------------------------------------------------------------------- nanobind leaks


def test_a_setup_leaves_nothing_for_nanobind_to_report_at_exit() -> None:
    run = python(
        "from kat_ompl import control_setup, geometric_setup, load_scene\n"
        "from kat_ompl.dynamics.propagator import propagator_of\n"
        "scene = load_scene('scenes/two_walls_50.toml')\n"
        "ss = control_setup(scene)\n"
        "assert propagator_of(ss.getSpaceInformation()) is not None\n"
        "gs = geometric_setup(scene)\n"
    )
    assert run.returncode == 0
    assert run.stderr == ""


def test_a_short_plan_has_an_empty_stderr(tmp_path: Path) -> None:
    """Unsolved in its time (kat scene's and a solved plan's stderr: the pipe test below)."""
    run = kat("plan", str(SCENES / "one_wall_0.toml"), "--time", "0.2", cwd=tmp_path)
    assert run.returncode in (0, 1)
    assert run.stderr == ""


def test_propagator_of_finds_the_propagator_through_a_fresh_wrapper() -> None:
    ss = control_setup(load_scene(SCENES / "one_wall_0.toml"))
    prop = propagator_of(ss.getSpaceInformation())
    assert isinstance(prop, QuadrotorPropagator)
    assert propagator_of(ss.getSpaceInformation()) is prop  # the Python wrapper of si is new each time


def test_propagator_of_answers_what_si_really_calls() -> None:
    space = make_state_space([-1, -1, 0], [1, 1, 2])
    model = QuadrotorModel(mass=0.5)
    si = oc.SpaceInformation(space, make_control_space(space, model))
    assert propagator_of(si) is None
    first, second = QuadrotorPropagator(model), QuadrotorPropagator(model, 0.001)
    attach(si, first)
    attach(si, second)
    assert propagator_of(si) is second
    calls = []
    si.setStatePropagator(lambda s, c, d, r: calls.append(d))
    assert propagator_of(si) is None and len(calls) == 1


# ---------------------------------------------------------------------------- the command line


def test_help_imports_no_heavy_module() -> None:
    run = python(
        "import contextlib, io, sys\n"
        "from kat_ompl.cli import main\n"
        "with contextlib.redirect_stdout(io.StringIO()) as out:\n"
        "    codes = [main([*c, '--help']) for c in ([], ['scene'], ['plan'], ['bench'], ['view'])]\n"
        "assert codes == [0] * 5, codes\n"
        "heavy = ('ompl', 'scipy', 'trimesh', 'plotly', 'matplotlib', 'fcl', 'kat_ompl.bench.runner',\n"
        "         'kat_ompl.bench.sweep', 'kat_ompl.planners.kat', 'kat_ompl.world.scene')\n"
        "print(sorted(m for m in heavy if m in sys.modules))\n"
    )
    assert run.returncode == 0, run.stderr
    assert run.stdout.strip() == "[]"


@pytest.mark.parametrize("command", ["scene", "plan", "bench", "view"])
def test_help_has_no_markup(command: str, capsys: pytest.CaptureFixture) -> None:
    assert main([command, "--help"]) == 0
    text = capsys.readouterr().out
    assert "``" not in text and ":func:" not in text and ":class:" not in text


def test_outputs_are_checked_before_any_planning(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture
) -> None:
    import kat_ompl.setup

    def no_planning(*args: object, **kwargs: object) -> None:
        raise AssertionError("planning started before the outputs were checked")

    monkeypatch.setattr(kat_ompl.setup, "control_setup", no_planning)
    monkeypatch.chdir(tmp_path)
    (tmp_path / "folder.csv").mkdir()
    scene = str(SCENES / "one_wall_0.toml")
    for args in (["--out", "folder.csv"], ["--out", "t.csv", "--plot", "x.xyz"], ["--out", "/proc/t.csv"]):
        assert main(["plan", scene, *args]) == 2
        assert len(capsys.readouterr().err.splitlines()) == 1
    assert [p.name for p in tmp_path.iterdir()] == ["folder.csv"]


# ---------------------------------------------------------------------------- scenes


def write_mesh_scene(folder: Path, mesh_path: str) -> Path:
    text = (SCENES / "mesh_window.toml").read_text().replace('file = "window_wall_40.stl"', f'file = "{mesh_path}"')
    scene = folder / "scene.toml"
    scene.write_text(text)
    return scene


def test_mesh_paths_stay_in_the_scene_folder_unless_allowed(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    inner = tmp_path / "scenes"
    inner.mkdir()
    shutil.copy(SCENES / "window_wall_40.stl", tmp_path / "wall.stl")
    scene = write_mesh_scene(inner, "../wall.stl")
    with pytest.raises(SceneError, match="outside the scene's folder"):
        load_scene(scene)
    assert load_scene(scene, allow_outside_mesh=True).obstacles
    assert main(["scene", str(scene)]) == 2
    assert "--allow-outside-mesh" in capsys.readouterr().err
    assert main(["scene", str(scene), "--allow-outside-mesh"]) == 0
    shutil.copy(SCENES / "window_wall_40.stl", inner / "wall.stl")
    assert load_scene(write_mesh_scene(inner, "wall.stl")).obstacles  # beside the scene: fine


def test_deep_nesting_is_a_scene_error_not_a_recursion_error(tmp_path: Path) -> None:
    path = tmp_path / "deep.toml"
    path.write_text("x = " + "[" * 50_000 + "]" * 50_000 + "\n")
    with pytest.raises(SceneError, match="nested deeper than"):
        load_scene(path)


# ---------------------------------------------------------------------------- files and signals

WRITER = """
import sys
from pathlib import Path
from kat_ompl.files import replacing, terminate_as_exception
with terminate_as_exception():
    with replacing(Path(sys.argv[1])) as tmp:
        tmp.write_text("half")
        print("writing", flush=True)
        sys.stdin.read()  # until the test ends it
"""


def start_writer(target: Path) -> subprocess.Popen:
    proc = subprocess.Popen(
        [sys.executable, "-c", WRITER, str(target)],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    assert proc.stdout.readline() == "writing\n"
    return proc


def test_sigterm_while_writing_leaves_no_temporary_file(tmp_path: Path) -> None:
    proc = start_writer(tmp_path / "x.csv")
    proc.send_signal(signal.SIGTERM)
    proc.communicate(timeout=60)
    assert proc.returncode != 0
    assert list(tmp_path.iterdir()) == []


def test_a_temporary_file_left_by_sigkill_is_removed_by_the_next_write(tmp_path: Path) -> None:
    proc = start_writer(tmp_path / "x.csv")
    proc.kill()
    proc.communicate(timeout=60)
    assert [p.name for p in tmp_path.iterdir()] == [f".x.csv.{proc.pid}.tmp.csv"]
    write_atomic(tmp_path / "x.csv", "whole")
    assert [p.name for p in tmp_path.iterdir()] == ["x.csv"]


def test_resume_cleanup_removes_only_dead_writers_files(tmp_path: Path) -> None:
    proc = start_writer(tmp_path / "benchmark.db")
    proc.kill()
    proc.communicate(timeout=60)
    (tmp_path / "runs").mkdir()
    mine = temporary_path(tmp_path / "runs" / "run_0000.json")
    mine.write_text("in progress")  # a live writer (this process)
    assert remove_stale_temporaries(tmp_path, recursive=True) == [tmp_path / f".benchmark.db.{proc.pid}.tmp.db"]
    assert mine.exists()


KAT_ANNOUNCING = """
import sys
from kat_ompl.planners.kat import KAT
solve = KAT.solve
def announced(self, ptc):
    print("planning", flush=True)
    return solve(self, ptc)
KAT.solve = announced
from kat_ompl.cli import main
sys.exit(main(sys.argv[1:]))
"""
"""The ``kat`` program, printing ``planning`` on stdout when KAT's ``solve`` starts."""


def test_ctrl_c_during_kat_plan_is_one_line_and_exit_130(tmp_path: Path) -> None:
    proc = subprocess.Popen(
        # se3 never finishes these windows within the limit, so the interrupt lands inside planning
        [
            sys.executable,
            "-c",
            KAT_ANNOUNCING,
            "plan",
            str(SCENES / "two_walls_85.toml"),
            "--time",
            "60",
            "--out",
            "t.csv",
            "--set",
            "holonomic_space=se3",
        ],  # fmt: skip
        cwd=tmp_path,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=as_in_a_terminal,
    )
    assert proc.stdout.readline() == "planning\n"
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 130
    assert err == "kat: interrupted\n"
    assert list(tmp_path.iterdir()) == []


def run_processes_of(pid: int) -> list[int]:
    """Child processes of ``pid`` (Linux ``/proc``)."""
    found = []
    for task in Path(f"/proc/{pid}/task").iterdir():
        with contextlib.suppress(OSError):
            found += [int(c) for c in (task / "children").read_text().split()]
    return found


def running(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def start_bench(out: Path) -> tuple[subprocess.Popen, list[int]]:
    proc = subprocess.Popen(
        [sys.executable, "-c", KAT, "bench", str(SCENES / "two_walls_85.toml"), "--planners", "rrt", "--runs", "2"]
        + ["--time", "60", "--out", str(out)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=as_in_a_terminal,
    )
    # the run is planning once OMPL's Benchmark has opened its console file in the run's folder
    assert wait_until(lambda: any((out / "tmp").glob("kat-bench-*/*.console")), 120), "no run started planning"
    kids = run_processes_of(proc.pid)
    assert kids, "no run process"
    return proc, kids


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGKILL])
def test_run_processes_die_with_kat_bench(tmp_path: Path, sig: signal.Signals) -> None:
    proc, kids = start_bench(tmp_path / "out")
    proc.send_signal(sig)  # to the parent alone, not its process group
    out, err = proc.communicate(timeout=120)
    assert wait_until(lambda: not any(running(k) for k in kids), 10)
    if sig == signal.SIGINT:
        assert proc.returncode == 130 and err == "kat: interrupted\n"
        assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["sweep.json"]


# ---------------------------------------------------------------------------- reports and plots


def test_summary_figures_are_rounded() -> None:
    from kat_ompl.bench.report import summarize

    rows = [
        {"scene": "s", "planner": "kat", "time": t, "verified": True, "ompl_solved": True, "path_duration": 1 / 3}
        | {"max_speed": 2.0000000000000004, "max_tilt_deg": 6.7338450000000005, "path_length": None}
        for t in (6.7338450000000005, 1.1, 2.2)
    ]
    (row,) = summarize(rows)
    assert row["time_median"] == 2.2 and row["path_duration_median"] == 0.333333
    assert row["max_tilt_deg_median"] == 6.73385 and row["max_speed_median"] == 2.0
    assert all(len(repr(v)) <= 12 for v in row.values() if isinstance(v, float))


def test_the_flight_picture_has_nothing_clipped_or_overlapping(tmp_path: Path) -> None:
    import numpy as np

    from kat_ompl.io.trajectory import Trajectory
    from kat_ompl.viz.plot import flight_figure, plot_flight

    scene = load_scene(SCENES / "two_walls_50.toml")
    n = 200
    states = np.zeros((n, 13))
    states[:, 0], states[:, 2], states[:, 3], states[:, 7] = np.linspace(0, 16, n), 2.5, 1.0, 1.0
    traj = Trajectory(states, np.full((n - 1, 4), 1.8), np.full(n - 1, 0.1))
    fig = flight_figure(scene, traj, [5.0, 11.0])
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    page = fig.bbox
    ax3d = next(a for a in fig.axes if a.name == "3d")
    colour_bar = next(a for a in fig.axes if a.get_label() == "<colorbar>")
    texts = [fig.subfigs[0]._suptitle] + [axis.label for axis in (ax3d.xaxis, ax3d.yaxis, ax3d.zaxis)]
    for text in texts:
        box = text.get_window_extent(renderer)
        assert page.x0 <= box.x0 and box.x1 <= page.x1 and page.y0 <= box.y0 and box.y1 <= page.y1, text
    bar = colour_bar.get_tightbbox(renderer)
    for text in texts:
        assert not bar.overlaps(text.get_window_extent(renderer)), text.get_text()
    for other in fig.axes:
        if other not in (ax3d, colour_bar):
            assert not bar.overlaps(other.get_tightbbox(renderer))
    assert [a.get_ylabel() for a in fig.axes if a.name != "3d" and a is not colour_bar][-1] == "tilt from upright [deg]"
    plot_flight(scene, traj, [5.0, 11.0], tmp_path / "f.png")
    assert [p.name for p in tmp_path.iterdir()] == ["f.png"]


def test_propagator_of_a_geometric_space_information_is_none() -> None:
    from kat_ompl.setup import geometric_setup

    assert propagator_of(geometric_setup(load_scene(SCENES / "one_wall_0.toml")).getSpaceInformation()) is None


def test_resume_removes_the_temporary_files_of_a_killed_sweep(tmp_path: Path) -> None:
    from kat_ompl.bench.sweep import Sweep, prepare_out

    sweep = Sweep.create([SCENES / "one_wall_0.toml"], ["rrt"], runs=1, time=1.0)
    out = tmp_path / "out"
    prepare_out(out, sweep, resume=False)
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    pid = int(dead.stdout)
    stale = [
        out / f".benchmark.db.{pid}.tmp.db",
        out / "runs" / "one_wall_0" / "rrt" / f".run_0000.json.{pid}.tmp.json",
    ]
    for path in stale:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text("cut off")
    prepare_out(out, sweep, resume=True)
    assert not any(path.exists() for path in stale)
    assert (out / "sweep.json").exists()


def test_trajectory_files_are_written_as_a_pair_or_not_at_all(tmp_path: Path) -> None:
    import numpy as np

    from kat_ompl.io.trajectory import Plan, Trajectory, write_plan

    traj = Trajectory(np.zeros((2, 13)), np.zeros((1, 4)), np.ones(1))
    scene = load_scene(SCENES / "one_wall_0.toml")
    with pytest.raises(TypeError):
        write_plan(tmp_path / "t.csv", Plan(traj, scene, Path("s.toml"), scene.model, details={"x": object()}))
    assert list(tmp_path.iterdir()) == []
    write_plan(tmp_path / "t.csv", Plan(traj, scene, Path("s.toml"), scene.model))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["t.csv", "t.json"]


# ---------------------------------------------------------------------------- the kat program (cli.run)


def program(*args: str, cwd: Path = ROOT, **kwargs) -> subprocess.CompletedProcess:
    """``python -m kat_ompl ARGS``: what the ``kat`` console script runs (``kat_ompl.cli.run``).

    With the output buffered, as for a user (``PYTHONUNBUFFERED`` removed from the environment).
    """
    env = {k: v for k, v in os.environ.items() if k != "PYTHONUNBUFFERED"}
    return subprocess.run([sys.executable, "-m", "kat_ompl", *args], cwd=cwd, env=env, timeout=300, **kwargs)


def test_the_console_script_is_run() -> None:
    from importlib.metadata import entry_points

    (script,) = entry_points(group="console_scripts", name="kat")
    assert script.value == "kat_ompl.cli:run"


def test_the_program_gives_main_s_status_and_all_of_its_output_through_a_pipe(
    tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    """It ends with os._exit: nothing printed may be lost in the buffers, and no leak report may appear."""
    scene = str(SCENES / "two_walls_50.toml")
    assert main(["scene", scene]) == 0
    expected = capsys.readouterr().out
    run = program("scene", scene, capture_output=True, text=True)
    assert (run.returncode, run.stdout, run.stderr) == (0, expected, "")
    run = program("plan", str(SCENES / "one_wall_0.toml"), "--time", "60", "--out", "t.csv", cwd=tmp_path,
                  capture_output=True, text=True)  # fmt: skip
    assert run.returncode == 0 and run.stderr == ""
    assert run.stdout.splitlines()[-1].startswith("wrote ")  # the last line printed is there
    assert (tmp_path / "t.csv").is_file() and (tmp_path / "t.json").is_file()
    run = program("scene", "missing.toml", capture_output=True, text=True)
    assert run.returncode == 2
    assert run.stderr.count("\n") == 1 and run.stderr.startswith("kat: error: missing.toml")


def test_a_reader_gone_away_is_exit_141_without_a_traceback() -> None:
    """``kat scene x | head -0``: the output cannot be written; no traceback, no 'Exception ignored'."""
    read, write = os.pipe()
    os.close(read)
    try:
        run = program("scene", str(SCENES / "two_walls_50.toml"), stdout=write, stderr=subprocess.PIPE, text=True)
    finally:
        os.close(write)
    assert run.returncode == 141
    assert run.stderr == ""
