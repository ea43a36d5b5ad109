"""``kat fly``: the RotorPy vehicle mapping, the executed-flight collision check, reproducibility, disturbance files."""

from __future__ import annotations

import dataclasses
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from kat_ompl.cli import main
from kat_ompl.dynamics.controllers import ControllerGains, GeometricController, headroom_model
from kat_ompl.dynamics.model import QuadrotorModel, derivative, integrate
from kat_ompl.errors import SimulationError
from kat_ompl.io.trajectory import Plan, Trajectory, read_plan, write_plan
from kat_ompl.planners.kat import KATOptions
from kat_ompl.world.scene import load_scene

from .conftest import ROOT, SCENES, random_aggressive_state

pytest.importorskip("rotorpy", reason="kat fly needs RotorPy: pip install 'kat_ompl[sim]'")

from kat_ompl.sim import vehicle as rp  # noqa: E402
from kat_ompl.sim.disturbances import NAMED, load_disturbance  # noqa: E402
from kat_ompl.sim.execute import (  # noqa: E402
    ClearanceMonitor,
    build_reference,
    fly_trial,
    run_trials,
)
from kat_ompl.sim.summary import wilson_interval  # noqa: E402

# A box 0.2 m thick with its face at x = 1.0, 5 mm beyond the front of the robot (0.5 x 0.5 x 0.12) at the goal
SCENE = """
name = "box_near"
[bounds]
low = [-2.0, -2.0, 0.0]
high = [3.0, 2.0, 3.0]
[robot]
box = [0.50, 0.50, 0.12]
[start]
position = [-1.0, 0.0, 1.5]
[goal]
position = [0.745, 0.0, 1.5]
[[obstacles]]
type = "box"
size = [0.2, 1.0, 1.0]
position = [1.1, 0.0, 1.5]
"""


def _flight(
    model: QuadrotorModel,
    goal: tuple[float, float, float],
    seconds: float = 5.0,
    start: float = -1.0,
    frequency: float = 2.5,
) -> Trajectory:
    """A planned flight of ``model``: from hover at ``(start, 0, 1.5)`` [m] (the scene's start by default) towards
    ``goal`` [m] with its tracking controller, position loop at ``frequency`` [rad/s] (critically damped)."""
    ctrl = GeometricController(model, ControllerGains(position_frequency=frequency))  # a soft step: no overshoot
    s = [start, 0.0, 1.5, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    states, controls = [s], []
    for _ in range(round(seconds / 0.02)):
        u = ctrl.track(s, goal, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.0)
        s = integrate(model, s, u, 0.02, 0.005)
        states.append(s)
        controls.append(u)
    return Trajectory(np.array(states), np.array(controls), np.full(len(controls), 0.02))


def _write_plan(folder: Path, traj: Trajectory, name: str = "traj") -> Path:
    scene = folder / "box_near.toml"
    scene.write_text(SCENE)
    return write_plan(folder / f"{name}.csv", Plan(traj, load_scene(scene), scene, QuadrotorModel()))


@pytest.fixture(scope="module")
def short_plan(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A 2.5 s flight from x = 0 to hover at x = 0.744 (its goal 0.745), 6 mm from the box."""
    traj = _flight(QuadrotorModel(), (0.745, 0.0, 1.5), 2.5, start=0.0, frequency=4.0)
    return _write_plan(tmp_path_factory.mktemp("fly"), traj)


@pytest.fixture(scope="module")
def clear_plan(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A 1 s flight from x = 0.2 towards a hover at x = 0.6, ending at x = 0.50, 25 cm from the box."""
    traj = _flight(QuadrotorModel(), (0.6, 0.0, 1.5), 1.0, start=0.2)
    return _write_plan(tmp_path_factory.mktemp("fly_clear"), traj)


@pytest.fixture(scope="module")
def opening(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The first 0.7 s of a 5 s flight from x = -1 to x = 0.745: its fastest part (up to 1.9 m/s).

    For the tests of the drag and of the wind observer, whose largest tracking errors over the whole 5 s
    flight all come within these 0.7 s.
    """
    return _write_plan(tmp_path_factory.mktemp("fly"), _flight(QuadrotorModel(), (0.745, 0.0, 1.5), seconds=0.7))


@pytest.fixture(scope="module")
def brief(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The first 0.26 s of the same flight: for the tests of the trial machinery (seeds, workers, Dask, the
    command's files and options), which need a flight to run, not a long one."""
    return _write_plan(tmp_path_factory.mktemp("fly"), _flight(QuadrotorModel(), (0.745, 0.0, 1.5), seconds=0.26))


def test_rotorpy_allocation_is_our_mixer() -> None:
    model = QuadrotorModel()
    vehicle = rp.make_vehicle(rp.rotorpy_params(model), aerodynamics=False)
    assert np.allclose(vehicle.f_to_TM, model.mixer, atol=1e-12)
    assert math.isclose(vehicle.k_eta * rp.ROTOR_SPEED_MAX**2, model.max_thrust)


def test_rotorpy_derivative_is_our_model() -> None:
    """Frames, quaternion order, body rates and rotor geometry: RotorPy's state derivative equals the model's."""
    model = dataclasses.replace(QuadrotorModel(), inertia=(0.007, 0.008, 0.012))
    vehicle = rp.make_vehicle(rp.rotorpy_params(model), aerodynamics=False)
    rng = np.random.default_rng(3)
    for _ in range(20):
        s = random_aggressive_state(rng)
        u = rng.uniform(0.0, model.max_thrust, 4)
        r = rp.to_rotorpy(s, np.sqrt(u / vehicle.k_eta), np.zeros(3))
        assert np.allclose(rp.from_rotorpy(r), s)
        dr = vehicle._s_dot_fn(0.0, r, np.sqrt(u / vehicle.k_eta))
        ours = np.array(derivative(model, s, u))
        assert np.allclose(rp.from_rotorpy(dr), ours, atol=1e-9)


def test_nominal_execution_follows_the_plan(short_plan: Path) -> None:
    plan = read_plan(short_plan)
    result = fly_trial(plan, build_reference(plan.trajectory, plan.model), NAMED["nominal"], 1, 0)
    assert result.passed and result.failed_at == ""
    assert result.max_position_error < 0.01
    assert result.max_attitude_error_deg < 1.0
    # the closest approach is the plan's final hover, a few millimetres from the box
    end = plan.trajectory.states[-1]
    expected = plan.scene.collision_checker().clearance(end[0:3], end[3:7])
    assert 0.002 < expected < 0.01
    assert result.min_clearance_at == "obstacle 0"
    assert result.min_clearance == pytest.approx(expected, abs=0.001)


def test_a_plan_shifted_onto_the_box_fails(short_plan: Path, tmp_path: Path) -> None:
    traj = read_plan(short_plan).trajectory
    shifted = traj.states.copy()
    shifted[:, 0] += 0.03  # 2.4 cm into the box at the end, in contact from about 1.3 s on
    plan = read_plan(_write_plan(tmp_path, Trajectory(shifted, traj.controls, traj.durations)))
    result = fly_trial(plan, build_reference(plan.trajectory, plan.model), NAMED["nominal"], 1, 0)
    assert not result.passed
    assert result.failed_at == "obstacle 0" and result.min_clearance == 0.0
    assert 0.0 < result.contact_time < traj.times[-1]


def test_a_graze_between_steps_is_found(short_plan: Path) -> None:
    """Both ends of a step clear the box, the straight move between them grazes its top face by 3 mm."""
    monitor = ClearanceMonitor(read_plan(short_plan).scene)
    level = np.array([1.0, 0.0, 0.0, 0.0])
    # the box spans y in [-0.5, 0.5] and z up to 2.0; the level robot's bottom face is at z - 0.06
    p0 = np.array([1.1, -0.8, 2.057])
    p1 = np.array([1.1, 0.8, 2.057])
    assert monitor._entries[0][0].clearance(p0, level) > 0.0
    assert monitor._entries[0][0].clearance(p1, level) > 0.0
    assert monitor.step(p0, level, p1, level) == 0


def test_same_seed_same_trials(brief: Path) -> None:
    a = run_trials(brief, NAMED["indoor"], 7, 2)
    b = run_trials(brief, NAMED["indoor"], 7, 2, workers=2)
    c = run_trials(brief, NAMED["indoor"], 8, 1)
    assert [r.record() for r in a] == [r.record() for r in b]
    assert a[0].disturbance != a[1].disturbance
    assert a[0].record() != c[0].record()


@pytest.mark.slow  # starts a Dask scheduler and a worker process
def test_trials_on_a_dask_cluster_are_the_local_trials(brief: Path) -> None:
    distributed = pytest.importorskip("distributed", reason="the Dask path needs dask[distributed]")
    local = run_trials(brief, NAMED["indoor"], 3, 2)
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        with distributed.Client(cluster) as client:
            remote = run_trials(brief, NAMED["indoor"], 3, 2, client=client)
    assert [r.record() for r in remote] == [r.record() for r in local]


def test_cli_workers_and_scheduler_exclusive(short_plan: Path, capsys) -> None:
    assert main(["fly", str(short_plan), "--workers", "2", "--scheduler", "tcp://127.0.0.1:1"]) == 2
    assert "--workers and --scheduler: give one of them" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("gust_sdt = 1.0\naerodynamics = true\n", "unknown field 'gust_sdt' (did you mean gust_std?)"),
        ("mass_error = 2.0\n", "disturbance.mass_error: got 2.0, allowed range [0, 0.5]"),
        ('base = "indoor"\nmotor_time_constant = "fast"\n', "disturbance.motor_time_constant: expected a number"),
        ('base = "inside"\n', "base: got 'inside', allowed: nominal, indoor, outdoor"),
        ("gust_std = 1.0\n", "disturbance.aerodynamics: wind_speed or gust_std is set but wind needs aerodynamics"),
        ("gust_std = [1, 2]\n", "disturbance.gust_std: expected a single value"),
        ("gust_std = \n", "not valid TOML"),
        ('base = "indoor"\ngust_std = ' + "9" * 400 + "\n", "disturbance.gust_std: got 999"),
    ],
)
def test_bad_disturbance_file_is_one_line_naming_file_and_field(tmp_path: Path, text: str, expected: str) -> None:
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(SimulationError) as info:
        load_disturbance(path)
    message = str(info.value)
    assert "\n" not in message
    assert message.startswith(f"{path}: ") and expected in message


def test_disturbance_file_from_a_base(tmp_path: Path) -> None:
    path = tmp_path / "lag_only.toml"
    path.write_text('base = "indoor"\ngust_std = 0\nposition_noise = 0.001\n')
    name, model = load_disturbance(path)
    assert name == "lag_only"
    assert model == dataclasses.replace(NAMED["indoor"], gust_std=0.0, position_noise=0.001)
    assert load_disturbance("outdoor") == ("outdoor", NAMED["outdoor"])


def test_the_disturbance_file_in_the_usage_page_loads(tmp_path: Path) -> None:
    text = (ROOT / "docs" / "usage.md").read_text(encoding="utf-8")
    block = text.split("## kat fly", 1)[1].split("```toml\n", 1)[1].split("```", 1)[0]
    path = tmp_path / "lag.toml"
    path.write_text(block)
    assert load_disturbance(path) == (
        "lag",
        dataclasses.replace(NAMED["indoor"], gust_std=0.0, motor_time_constant=0.05),
    )


def test_cli_bad_disturbance_exits_2_with_one_line(short_plan: Path, tmp_path: Path, capsys) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text("mass_error = -1\n")
    assert main(["fly", str(short_plan), "--disturbance", str(bad)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and str(bad) in err and "mass_error" in err
    assert main(["fly", str(short_plan), "--disturbance", "windy"]) == 2
    assert "neither a named model (nominal, indoor, outdoor) nor a file" in capsys.readouterr().err


def test_missing_rotorpy_is_one_line(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "rotorpy.vehicles", None)
    with pytest.raises(SimulationError, match=r"^kat fly needs RotorPy: pip install 'kat_ompl\[sim\]'"):
        rp.import_rotorpy()


def test_wilson_interval_by_hand() -> None:
    # 8 of 10, z = 1.96: centre (0.8 + 0.19207) / 1.38415 = 0.71674, half 1.96 sqrt(0.016 + 0.00960) / 1.38415 = 0.22658
    low, high = wilson_interval(8, 10)
    assert low == pytest.approx(0.49016, abs=1e-4) and high == pytest.approx(0.94332, abs=1e-4)
    assert wilson_interval(10, 10) == pytest.approx((10 / (10 + 1.96**2), 1.0), abs=1e-4)
    assert wilson_interval(0, 0) == (0.0, 1.0)


def test_cli_writes_trials_summary_and_figure(brief: Path, tmp_path: Path, capsys) -> None:
    out = tmp_path / "out"
    assert main(["fly", str(brief), "--trials", "2", "--disturbance", "nominal", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "all windows: 2/2 = 100%" in text
    for name in ("trials.csv", "fly.json", "paths.npz", "fly.png"):
        assert (out / name).stat().st_size > 0
    doc = json.loads((out / "fly.json").read_text())
    assert doc["controller"]["position_frequency"] == 8.0 and doc["controller"]["thrust_lead"] == 0.0
    assert doc["controller"]["name"] == "kat"
    assert doc["summary"]["all"]["passed"] == 2 and len(doc["trials"]) == 2
    assert doc["summary"]["position_error"]["worst"] < 0.01


@pytest.mark.slow
def test_nominal_execution_of_a_real_plan(tmp_path: Path) -> None:
    """`kat plan scenes/two_walls_50.toml --seed 1`, flown with every disturbance off: within 1 cm and 1 degree;
    moved down by more than its clearance at the first window, it fails there."""
    csv_path = tmp_path / "traj.csv"
    subprocess.run(
        [
            sys.executable,
            "-m",
            "kat_ompl",
            "plan",
            str(SCENES / "two_walls_50.toml"),
            "--seed",
            "1",
            "--out",
            str(csv_path),
        ],
        check=True,
        cwd=ROOT,
        capture_output=True,
    )
    plan = read_plan(csv_path.with_suffix(".json"), SCENES / "two_walls_50.toml")
    result = fly_trial(plan, build_reference(plan.trajectory, plan.model), NAMED["nominal"], 1, 0)
    assert result.passed and all(result.windows_passed)
    assert result.max_position_error < 0.01 and result.max_attitude_error_deg < 1.0
    assert result.end_error < 0.01 and result.max_time_shift < 1e-3  # path following: micrometres, microseconds
    # the planner's controllers left the headroom free at both rotor bounds
    narrow = headroom_model(plan.model, KATOptions().control_headroom)
    assert narrow.min_thrust > plan.model.min_thrust
    assert np.all(plan.trajectory.controls >= narrow.min_thrust - 1e-9)
    assert np.all(plan.trajectory.controls <= narrow.max_thrust + 1e-9)
    # the same plan moved 8 cm down (its clearance at the windows is 2 to 5 cm): it touches the first window
    traj = plan.trajectory
    down = traj.states.copy()
    down[:, 2] -= 0.08
    shifted = dataclasses.replace(plan, trajectory=Trajectory(down, traj.controls, traj.durations))
    grazing = fly_trial(shifted, build_reference(shifted.trajectory, plan.model), NAMED["nominal"], 1, 0)
    assert not grazing.passed and grazing.failed_at == "window 1"
    assert grazing.windows_passed == (False, False)
    assert abs(grazing.contact_time - plan.passage_times[0]) < 0.5


def test_position_filter_smooths_estimate_noise_and_keeps_a_steady_error() -> None:
    """The low-pass on the position error: white estimate noise is cut, a constant error passes unchanged."""
    from kat_ompl.sim.controller import TrackingController, TrackingGains

    model = QuadrotorModel()
    ref = np.array([0.0, 0.0, 1.5, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    hover = np.full(4, model.mass * model.gravity / 4)
    rng = np.random.default_rng(5)
    noise = 0.005 * rng.standard_normal((2000, 3))
    spread = {}
    for tau in (0.0, 0.02):
        ctrl = TrackingController(model, TrackingGains(position_filter=tau), period=0.001)
        out = []
        for n in noise:
            est = ref.copy()
            est[0:3] += n
            out.append(ctrl.thrusts(est, ref, hover))
        spread[tau] = float(np.std(np.array(out)[200:]))
    assert spread[0.02] < 0.3 * spread[0.0]
    steady = TrackingController(model, TrackingGains(position_filter=0.02), period=0.001)
    est = ref.copy()
    est[2] += 0.01
    first = steady.thrusts(est, ref, hover)
    for _ in range(50):
        later = steady.thrusts(est, ref, hover)
    assert np.allclose(first, later) and sum(first) < sum(hover)  # 1 cm too high: less thrust, at once


def test_aero_compensation_cancels_most_of_rotorpys_drag(opening: Path) -> None:
    """RotorPy's aerodynamics alone (deterministic): the compensated controller tracks several times closer."""
    from kat_ompl.sim.controller import TrackingGains
    from kat_ompl.sim.disturbances import Disturbance

    plan = read_plan(opening)
    reference = build_reference(plan.trajectory, plan.model)
    aero = Disturbance(aerodynamics=True)
    # without path following (which absorbs the along-track part of the drag's effect)
    plain = fly_trial(plan, reference, aero, 1, 0, TrackingGains(path_following=False))
    compensated = fly_trial(plan, reference, aero, 1, 0, TrackingGains(path_following=False, aero_compensation=True))
    assert plain.max_position_error > 0.005  # the drag is felt
    assert compensated.max_position_error < 0.4 * plain.max_position_error
    # without aerodynamics in the simulator the compensation is a model error of its own; small on this slow flight
    nominal = fly_trial(
        plan, reference, NAMED["nominal"], 1, 0, TrackingGains(path_following=False, aero_compensation=True)
    )
    assert nominal.max_position_error < 0.01 and nominal.max_attitude_error_deg < 1.0


def test_wind_observer_leaves_the_nominal_trial_unchanged(opening: Path) -> None:
    """No disturbance: the observer estimates next to nothing, and the executed path moves by under 1 mm."""
    from kat_ompl.sim.controller import TrackingGains

    plan = read_plan(opening)
    reference = build_reference(plan.trajectory, plan.model)
    off = fly_trial(plan, reference, NAMED["nominal"], 1, 0, TrackingGains(observer_gain=0.0))
    on = fly_trial(plan, reference, NAMED["nominal"], 1, 0, TrackingGains(observer_gain=5.0))
    assert on.passed and off.passed and on.path.shape == off.path.shape
    assert float(np.max(np.linalg.norm(on.path - off.path, axis=1))) < 0.001
    assert abs(on.max_position_error - off.max_position_error) < 0.001


@pytest.mark.parametrize("controller", ["kat", "se3"])
def test_each_controller_flies_a_short_plan_undisturbed(clear_plan: Path, controller: str) -> None:
    plan = read_plan(clear_plan)
    result = fly_trial(plan, build_reference(plan.trajectory, plan.model), NAMED["nominal"], 1, 0, None, controller)
    # passed: no contact, and it ended within the goal tolerance (SE3Control, with no feed-forward of the
    # planned body rates, lags this plan's first pitch-up by centimetres: tracking error is not asserted)
    assert result.passed and result.end_error < plan.scene.goal_tolerance


def test_cli_records_the_controller_and_refuses_an_unknown_one(brief: Path, tmp_path: Path, capsys) -> None:
    out = tmp_path / "se3"
    args = ["fly", str(brief), "--trials", "1", "--disturbance", "nominal", "--out", str(out)]
    assert main([*args, "--controller", "se3"]) == 0
    assert "controller se3" in capsys.readouterr().out
    doc = json.loads((out / "fly.json").read_text())
    assert doc["controller"]["name"] == "se3" and "SE3Control" in doc["controller"]["type"]
    assert doc["summary"]["all"]["passed"] == 1
    assert main([*args, "--controller", "pid"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "--controller: got 'pid', known: kat, se3" in err


def test_cli_takes_a_bundled_scene_name(tmp_path: Path, capsys) -> None:
    """``--scene one_wall_0`` finds the bundled scene, as ``kat plan one_wall_0`` does."""
    scene = load_scene(SCENES / "one_wall_0.toml")
    model = scene.model
    hover = np.concatenate([scene.start.position, [1.0, 0.0, 0.0, 0.0], np.zeros(6)])
    traj = Trajectory(np.tile(hover, (6, 1)), np.full((5, 4), model.mass * model.gravity / 4), np.full(5, 0.02))
    plan = write_plan(tmp_path / "t.csv", Plan(traj, scene, Path("moved/one_wall_0.toml"), model))
    args = ["fly", str(plan), "--trials", "1", "--disturbance", "nominal", "--out", str(tmp_path / "fly")]
    assert main(args) == 2  # the JSON's scene file is not there
    assert "give it with --scene" in capsys.readouterr().err
    assert main([*args, "--scene", "one_wall_9"]) == 2
    assert "one_wall_9: no such scene file, and no bundled scene of that name" in capsys.readouterr().err
    assert main([*args, "--scene", "one_wall_0"]) == 0
    assert "plan: " + str(plan) + " (one_wall_0, 0.10 s, 1 windows)" in capsys.readouterr().out
