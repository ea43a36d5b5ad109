"""Reliability: quiet exits, no growth across setups, honest exit statuses (issue 14)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from ompl import control as oc

from kat_ompl.dynamics.model import QuadrotorModel
from kat_ompl.dynamics.propagator import QuadrotorPropagator, attach, propagator_of
from kat_ompl.dynamics.spaces import make_control_space, make_state_space
from kat_ompl.problem import control_setup
from kat_ompl.world.scene import load_scene

from .conftest import ROOT, SCENES


def python(code: str, cwd: Path = ROOT) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", code], cwd=cwd, capture_output=True, text=True, timeout=300)


KAT = "import sys; from kat_ompl.cli import main; sys.exit(main(sys.argv[1:]))"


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


def test_kat_scene_and_a_short_plan_have_an_empty_stderr(tmp_path: Path) -> None:
    assert kat("scene", str(SCENES / "two_walls_50.toml")).stderr == ""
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
