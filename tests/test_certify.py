"""Continuous-time clearance: certificates between stored states, the safety margin, the motion bounds."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from ompl import control as oc

from kat_ompl import check_path, control_setup
from kat_ompl.dynamics.limits import motion_bounds, point_mass_time
from kat_ompl.dynamics.model import QuadrotorModel, integrate, integrate_pieces
from kat_ompl.dynamics.near_hover import NearHoverSet
from kat_ompl.dynamics.spaces import array_to_state
from kat_ompl.toolkit.certify import MotionCertifier
from kat_ompl.world.scene import Scene

from .conftest import yes_no_checker

SPIN = 10.0  # rad/s about b3: at hover thrusts the yaw moment is zero, so the spin stays constant
PERIOD = 0.02


def scene_with_cube(position: list[float], size: float = 0.01) -> Scene:
    return Scene.from_dict(
        {
            "name": "cube",
            "bounds": {"low": [-2.0, -2.0, 0.0], "high": [2.0, 2.0, 3.0]},
            "robot": {"box": [0.5, 0.5, 0.12]},
            "start": {"position": [0.0, 0.0, 1.0]},
            "goal": {"position": [0.0, 0.0, 1.0], "tolerance": 0.25},
            "obstacles": [{"type": "box", "size": [size] * 3, "position": position}],
        }
    )


def hover_path(ss: oc.SimpleSetup, spin: float, steps: int, model: QuadrotorModel) -> oc.PathControl:
    """A hand-made path: hover at (0, 0, 1) spinning about b3 at ``spin`` rad/s for ``steps`` controls."""
    si = ss.getSpaceInformation()
    s = [0.0, 0.0, 1.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, spin]
    u = [model.hover_thrust] * 4
    path = oc.PathControl(si)
    st = si.allocState()
    array_to_state(s, st)
    path.append(st)
    c = si.allocControl()
    for i in range(4):
        c[i] = u[i]
    for _ in range(steps):
        s = integrate(model, s, u, PERIOD, 0.005)
        array_to_state(s, st)
        path.append(st, c, PERIOD)
    return path


def corner_clip_setup(radius: float) -> tuple[oc.SimpleSetup, float]:
    """A 1 cm cube on the arc swept by a corner of the spinning robot between states 0 and 1, at ``radius``."""
    angle = math.pi / 4 + SPIN * PERIOD / 2  # where the corner is half-way through the first motion
    position = [radius * math.cos(angle), radius * math.sin(angle), 1.0]
    return control_setup(scene_with_cube(position)), angle


def test_a_corner_clip_between_two_valid_states_fails_and_passes_without_it() -> None:
    model = QuadrotorModel()
    ss, _ = corner_clip_setup(0.35)  # the corner reaches 0.354 m: it cuts the cube between the states
    si = ss.getSpaceInformation()
    path = hover_path(ss, SPIN, 1, model)
    for k in range(path.getStateCount()):
        assert si.isValid(path.getState(k))  # both stored states are free
    assert si.getStateValidityChecker().clearance(path.getState(0)) > 0.015
    # the centre does not move, so a check spaced by the centre's travel saw only these two states
    assert path.getState(0)[0].getX() == path.getState(1)[0].getX()
    check = check_path(si, path)
    assert not check.ok and "motion from state 0 to 1" in check.reason
    clear, _ = corner_clip_setup(0.40)  # the same motion with the cube moved out of the corner's reach
    spinning = NearHoverSet(epsilon=5.0)  # the spinning end state counts as arrived
    ok = check_path(clear.getSpaceInformation(), hover_path(clear, SPIN, 1, model), near_hover=spinning)
    assert ok.ok, ok.reason
    assert ok.certified and 0.035 < ok.min_clearance < 0.06


def test_a_path_keeping_one_centimetre_fails_a_two_centimetre_margin() -> None:
    model = QuadrotorModel()
    # the robot's +b1 face is at x = 0.25; a 2 cm cube whose near face is at x = 0.26
    ss = control_setup(scene_with_cube([0.27, 0.0, 1.0], size=0.02))
    si = ss.getSpaceInformation()
    path = hover_path(ss, 0.0, 10, model)
    strict = check_path(si, path, margin=0.02)
    assert not strict.ok and "margin" in strict.reason
    loose = check_path(si, path, margin=0.005)
    assert loose.ok, loose.reason
    assert loose.certified and loose.certified_clearance >= 0.005
    assert loose.min_clearance == pytest.approx(0.01, abs=1e-6)


def test_a_plain_checker_path_check_says_what_it_checked() -> None:
    """Without clearance() the check reports its 1 mm spacing and the body radius it bounded travel with."""
    model = QuadrotorModel()
    scene = scene_with_cube([1.5, 1.5, 1.0])
    ss = control_setup(scene)
    si = ss.getSpaceInformation()
    path = hover_path(ss, SPIN, 3, model)
    spinning = NearHoverSet(epsilon=5.0)
    full = check_path(si, path, near_hover=spinning)
    assert full.ok and full.certified and full.spacing == 0.0 and full.body_radius == pytest.approx(0.359, abs=1e-3)
    si.setStateValidityChecker(yes_no_checker(scene))
    plain = check_path(si, path, near_hover=spinning)
    assert plain.ok and not plain.certified
    assert plain.spacing == 0.001 and plain.body_radius == 0.5  # the robot's size unknown: the default
    assert plain.certified_clearance == 0.0 and plain.min_clearance == math.inf


def test_a_path_with_a_junction_gap_fails() -> None:
    model = QuadrotorModel()
    ss = control_setup(scene_with_cube([1.5, 1.5, 1.0]))
    si = ss.getSpaceInformation()
    path = hover_path(ss, 0.0, 6, model)
    assert check_path(si, path).ok
    path.getState(3)[0].setX(path.getState(3)[0].getX() + 1e-3)  # a 1 mm jump where two pieces would meet
    bad = check_path(si, path)
    assert not bad.ok and "state 3 differs" in bad.reason


def test_bad_margins_are_refused() -> None:
    ss = control_setup(scene_with_cube([1.5, 1.5, 1.0]))
    path = hover_path(ss, 0.0, 2, QuadrotorModel())
    for margin in (-0.01, math.inf, math.nan):
        with pytest.raises(ValueError, match="margin"):
            check_path(ss.getSpaceInformation(), path, margin=margin)


def test_motion_bounds_hold_along_random_flights(rng: np.random.Generator) -> None:
    """The acceleration and body-rate growth bounds hold for random thrusts from random states."""
    model = QuadrotorModel()
    b = motion_bounds(model)
    for _ in range(50):
        s = [*rng.uniform(-1, 1, 3), *(q := rng.normal(size=4)) / np.linalg.norm(q), *rng.normal(0, 3, 3),
             *rng.normal(0, 4, 3)]  # fmt: skip
        u = rng.uniform(model.min_thrust, model.max_thrust, 4)
        tau = 0.02
        e = integrate(model, s, u, tau, 0.001)
        assert np.linalg.norm(np.subtract(e[7:10], s[7:10])) <= b.acceleration * tau + 1e-9
        assert b.rate_energy_norm(e[10:13]) <= b.rate_energy_norm(s[10:13]) + b.moment / b.inertia_min * tau + 1e-9
    # the moment bound is the largest over the thrust box (checked on a grid of thrusts too)
    grid = np.linspace(model.min_thrust, model.max_thrust, 4)
    assert max(math.hypot(*model.wrench(u)[1:]) for u in itertools.product(grid, repeat=4)) <= b.moment + 1e-12


def test_point_mass_lower_bound_by_hand() -> None:
    model = QuadrotorModel(mass=1.0, max_thrust=5.0, gravity=10.0)  # A = 20 m/s^2
    # horizontal, 10 m: alpha = 20 both ways, T = sqrt(2 * 10 * 40 / 400) = sqrt(2)
    assert point_mass_time([0, 0, 0], [10, 0, 0], model) == pytest.approx(math.sqrt(2.0))
    # straight up, 10 m: alpha_1 = 20 - 10 = 10, alpha_2 = 30, T = sqrt(2 * 10 * 40 / 300)
    assert point_mass_time([0, 0, 0], [0, 0, 10], model) == pytest.approx(math.sqrt(800.0 / 300.0))
    assert point_mass_time([1, 2, 3], [1, 2, 3], model) == 0.0


def test_without_a_clearance_query_the_pieces_are_the_propagated_states_until_the_first_invalid() -> None:
    """``pieces`` checks the states ``propagate`` would give, and propagates no further than a failed one."""
    model = QuadrotorModel()
    s = [0.0, 0.0, 1.0, 1.0, 0.0, 0.0, 0.0, 4.0, 0.0, 0.0, 0.0, 0.0, SPIN]
    u = [model.hover_thrust] * 4
    b = integrate(model, s, u, PERIOD, 0.005)
    propagated: list[int] = []

    def counted(x, v, d, n):
        for state in integrate_pieces(model, x, v, d, n, 0.005):
            propagated.append(1)
            yield state

    def certifier(valid, pieces=None) -> MotionCertifier:
        return MotionCertifier(
            lambda x, v, d: integrate(model, x, v, d, 0.005),
            None,
            valid,
            motion_bounds(model),
            body_radius=0.36,
            margin=0.02,
            fallback_resolution=0.001,
            pieces=pieces,
        )

    seen: dict[str, list[list[float]]] = {"propagate": [], "pieces": []}
    for key, pieces in (("propagate", None), ("pieces", counted)):
        checked = seen[key]

        def valid(x, checked=checked) -> bool:
            checked.append(list(x))
            return True

        ok, _, _ = certifier(valid, pieces).motion(s, u, PERIOD, b, math.inf, math.inf)
        assert ok
    assert seen["pieces"] == seen["propagate"] and len(seen["pieces"]) > 50  # 1 mm of travel at about 4.6 m/s
    assert len(propagated) == len(seen["pieces"])  # the end state is not propagated again
    propagated.clear()
    ok, _, _ = certifier(lambda x: x[0] < 0.01, counted).motion(s, u, PERIOD, b, math.inf, math.inf)
    assert not ok and len(propagated) < len(seen["pieces"]) / 4  # stopped where x passed 1 cm
