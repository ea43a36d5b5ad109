"""OMPL spaces, propagator and the scene factory; pins of the OMPL 2.0.1 binding limits."""

from __future__ import annotations

import numpy as np
import pytest
from ompl import control as oc
from ompl import geometric as og

from kat_ompl.dynamics.model import QuadrotorModel, integrate
from kat_ompl.dynamics.propagator import QuadrotorPropagator, attach, propagator_of
from kat_ompl.dynamics.spaces import (
    StateWriter,
    array_to_pose,
    array_to_state,
    make_control_space,
    make_state_space,
    pose_to_array,
    state_to_array,
)
from kat_ompl.setup import control_setup, geometric_setup
from kat_ompl.world.scene import load_scene

from .conftest import SCENES, CountingCondition, random_aggressive_state


@pytest.fixture(scope="module")
def setup():
    return control_setup(load_scene(SCENES / "two_walls_50.toml"))


def test_state_vector_round_trip_keeps_the_quaternion_order(setup, rng) -> None:
    si = setup.getSpaceInformation()
    st = si.allocState()
    for _ in range(10):
        s = random_aggressive_state(rng)
        array_to_state(s, st)
        assert np.allclose(state_to_array(st), s)
        assert st[0].rotation().w == pytest.approx(s[3])  # scalar first in the vector, .w in OMPL
        assert st[1][0] == pytest.approx(s[7]) and st[2][2] == pytest.approx(s[12])
    pose = si.allocState()[0]
    array_to_pose([1, 2, 3, 0, 0, 0, 2.0], pose)  # normalized on the way in
    assert np.allclose(pose_to_array(pose), [1, 2, 3, 0, 0, 0, 1])


def test_a_state_writer_writes_what_array_to_state_writes(setup, rng) -> None:
    si = setup.getSpaceInformation()
    written, expected = si.allocState(), si.allocState()
    write = StateWriter(written)
    for _ in range(20):
        s = random_aggressive_state(rng)
        s[3:7] *= rng.uniform(0.5, 2.0)  # not unit: normalized alike
        write(s)
        array_to_state(s, expected)
        assert state_to_array(written).tolist() == state_to_array(expected).tolist()
        write(list(s[:7]))  # a pose: at rest
        array_to_state([*s[:7], *[0.0] * 6], expected)
        assert state_to_array(written).tolist() == state_to_array(expected).tolist()


def test_ompl_propagation_is_the_model(setup, rng) -> None:
    si = setup.getSpaceInformation()
    prop = propagator_of(si)
    assert isinstance(prop, QuadrotorPropagator)
    assert si.canPropagateBackward()
    s = random_aggressive_state(rng)
    start, result = si.allocState(), si.allocState()
    array_to_state(s, start)
    c = si.allocControl()
    u = [1.0, 2.5, 3.0, 1.5]
    for i in range(4):
        c[i] = u[i]
    si.propagate(start, c, 3, result)  # 3 propagation steps
    dt = si.getPropagationStepSize()
    assert np.allclose(state_to_array(result), integrate(prop.model, s, u, 3 * dt, prop.step), atol=1e-12)
    back = si.allocState()
    si.propagate(result, c, -3, back)  # backward in time through OMPL
    assert np.max(np.abs(state_to_array(back) - s)) < 1e-6


def test_control_space_is_the_rotor_bounds(setup) -> None:
    b = setup.getControlSpace().getBounds()
    m = QuadrotorModel()
    assert list(b.low) == [m.min_thrust] * 4 and list(b.high) == [m.max_thrust] * 4


def test_state_space_bounds_come_from_the_scene(setup) -> None:
    sp = setup.getStateSpace()
    b = sp.getSubspace(0).getBounds()
    assert list(b.low) == [-1.0, -3.0, 0.0] and list(b.high) == [17.0, 3.0, 5.0]


def test_validity_checker_and_clearance(setup) -> None:
    si = setup.getSpaceInformation()
    st = si.allocState()
    array_to_state([0, 0, 2.5, 1, 0, 0, 0] + [0] * 6, st)
    assert si.isValid(st)
    assert si.getStateValidityChecker().clearance(st) > 4.0
    array_to_state([5, 0, 2.5, 1, 0, 0, 0] + [0] * 6, st)  # level inside the 50 degree window
    assert not si.isValid(st)
    array_to_state([20, 0, 2.5, 1, 0, 0, 0] + [0] * 6, st)  # out of bounds
    assert not si.isValid(st)
    checker = si.getStateValidityChecker()
    assert checker.point_clearance(5.0, 0.0, 2.5) > 0.1  # the window's centre
    assert checker.point_clearance(5.0, 2.0, 2.5) == 0.0  # inside the wall


@pytest.mark.parametrize("planner", [oc.RRT, oc.KPIECE1, oc.EST])
def test_ompl_control_planners_run_on_a_bundled_scene(planner) -> None:
    ss = control_setup(load_scene(SCENES / "two_walls_50.toml"))
    ss.setPlanner(planner(ss.getSpaceInformation()))
    deadline = CountingCondition(fire_at=500)  # iterations, not seconds: the same work on any machine
    status = ss.solve(deadline.condition())
    assert status.asString() in {"Approximate solution", "Exact solution"}
    assert deadline.polls >= deadline.fire_at or status.asString() == "Exact solution"


@pytest.mark.parametrize("planner", ["SST", "PDST"])
def test_sst_and_pdst_cannot_be_constructed_in_ompl_2_0_1(setup, planner) -> None:
    # pins a binding limit: when this fails, upstream fixed it and the benchmarks can add the planner
    with pytest.raises(TypeError, match="no constructor defined"):
        getattr(oc, planner)(setup.getSpaceInformation())


def test_geometric_setup_for_the_holonomic_stage() -> None:
    ss = geometric_setup(load_scene(SCENES / "one_wall_0.toml"))
    ss.setPlanner(og.KPIECE1(ss.getSpaceInformation()))  # needs the default projection
    deadline = CountingCondition(fire_at=100)
    assert ss.solve(deadline.condition())  # an approximate solution at least: it explored
    si = ss.getSpaceInformation()
    st = si.allocState()
    array_to_pose([5, 0, 2.5, 1, 0, 0, 0], st)
    assert si.isValid(st)  # level passes the 0 degree window
    array_to_pose([5, 1.0, 2.5, 1, 0, 0, 0], st)
    assert not si.isValid(st)


def test_a_propagator_can_be_attached_to_any_space_information() -> None:
    space = make_state_space([-1, -1, 0], [1, 1, 2])
    model = QuadrotorModel(mass=0.5)
    si = oc.SpaceInformation(space, make_control_space(space, model))
    assert propagator_of(si) is None
    prop = QuadrotorPropagator(model, 0.002)
    attach(si, prop)
    assert propagator_of(si) is prop
