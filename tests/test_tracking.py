"""The tracking controller (passage hold, axis-turn limit, axial gain, path following) and the control headroom."""

from __future__ import annotations

import math

import numpy as np
import pytest

from kat_ompl.dynamics.controllers import headroom_model
from kat_ompl.dynamics.model import QUATERNION, VELOCITY, QuadrotorModel, derivative
from kat_ompl.errors import DynamicsError
from kat_ompl.sim.controller import TrackingController, TrackingGains
from kat_ompl.sim.execute import Reference, _advance


def test_axis_weight_holds_at_passages_and_ramps_back() -> None:
    g = TrackingGains(passage_hold=0.1, passage_ramp=0.2)
    passages = np.array([2.0, 5.0])
    assert g.axis_weight(2.05, passages) == 0.0
    assert g.axis_weight(4.9, passages) == 0.0
    assert g.axis_weight(2.2, passages) == pytest.approx(0.5)
    assert g.axis_weight(3.5, passages) == 1.0
    assert TrackingGains(passage_hold=0.0).axis_weight(2.0, passages) == 1.0
    assert g.axis_weight(2.0, np.array([])) == 1.0


def _hover_tilt(gains: TrackingGains, error: np.ndarray, weight: float = 1.0) -> float:
    """Angle [deg] between the commanded thrust axis and the vertical for a hover reference and a position error."""
    model = QuadrotorModel()
    ctrl = TrackingController(model, gains)
    axis = ctrl._axis(float(model.mass * model.gravity), np.array([0.0, 0.0, 1.0]), weight * (-ctrl.k_x * error))
    return math.degrees(math.acos(axis[2] / np.linalg.norm(axis)))


def test_position_loop_turns_the_axis_at_most_the_limit() -> None:
    big = np.array([0.5, 0.0, 0.0])  # 50 cm: unlimited, about 73 degrees (5 mm: 1.9)
    free = _hover_tilt(TrackingGains(max_axis_turn_deg=0.0, position_filter=0.0), big)
    capped = _hover_tilt(TrackingGains(max_axis_turn_deg=10.0, position_filter=0.0), big)
    small = _hover_tilt(TrackingGains(max_axis_turn_deg=10.0, position_filter=0.0), 0.01 * big)
    assert free > 15.0
    assert capped == pytest.approx(10.0, abs=1e-6)
    assert small == pytest.approx(_hover_tilt(TrackingGains(max_axis_turn_deg=0.0, position_filter=0.0), 0.01 * big))
    assert _hover_tilt(TrackingGains(position_filter=0.0), big, weight=0.0) == pytest.approx(0.0, abs=1e-9)


def test_axial_gain_acts_on_the_collective_thrust_along_the_planned_axis_only() -> None:
    model = QuadrotorModel()
    hover = np.zeros(13)
    hover[3] = 1.0
    u_hover = np.full(4, model.mass * model.gravity / 4.0)

    def collective(gains: TrackingGains, error: np.ndarray) -> float:
        s = hover.copy()
        s[0:3] += error
        return float(sum(TrackingController(model, gains).thrusts(s, hover, u_hover)))

    weight = model.mass * model.gravity
    below = np.array([0.0, 0.0, -0.01])  # 1 cm below a hover point: along the planned thrust axis
    beside = np.array([0.01, 0.0, 0.0])
    for w_a, w in ((16.0, 16.0), (0.0, 8.0), (8.0, 8.0)):
        g = TrackingGains(position_filter=0.0, position_frequency=8.0, axial_frequency=w_a)
        assert collective(g, below) - weight == pytest.approx(model.mass * w**2 * 0.01, rel=1e-9)
        assert collective(g, beside) == pytest.approx(weight, rel=1e-9)  # the axis turns; the level thrust does not
    assert collective(TrackingGains(position_filter=0.0), np.zeros(3)) == pytest.approx(weight, rel=1e-12)


def _line(speed: float, n: int = 100, h: float = 0.001) -> Reference:
    """A straight planned flight along +x at ``speed`` [m/s], ``n`` steps of ``h``."""
    times = h * np.arange(n + 1)
    states = np.zeros((n + 1, 13))
    states[:, 0] = speed * times
    states[:, 3] = 1.0
    states[:, 7] = speed
    return Reference(times, states, np.zeros((n, 4)), np.full(n, h))


def test_path_following_moves_the_reference_to_the_vehicle_along_the_track() -> None:
    ref = _line(4.0)
    # 2 mm behind the plan's point at step 50: half a step back, the along-track error vanishes
    behind = np.array([4.0 * 0.050 - 0.002, 0.01, 0.0])
    phase = _advance(ref, 50.0, behind, True)
    assert phase == pytest.approx(49.5)
    state, t = ref.at(phase)
    assert state[0] == pytest.approx(behind[0]) and t == pytest.approx(0.0495)
    # far behind: at most half a step per step; slower than FOLLOW_SPEED or off: the clock's own step
    assert _advance(ref, 50.0, behind - [1.0, 0.0, 0.0], True) == pytest.approx(49.5)
    assert _advance(ref, 50.0, behind, False) == 50.0
    assert _advance(_line(0.2), 50.0, np.array([0.0, 0.0, 0.0]), True) == 50.0
    assert _advance(ref, 99.9, np.array([1.0, 0.0, 0.0]), True) == 100.0


def test_headroom_narrows_the_rotor_bounds_and_refuses_what_cannot_hover() -> None:
    model = QuadrotorModel()
    narrow = headroom_model(model, 0.1)
    assert narrow.min_thrust == pytest.approx(0.6) and narrow.max_thrust == pytest.approx(5.4)
    assert headroom_model(model, 0.0) is model
    heavy = QuadrotorModel(max_thrust=1.8)  # 4 x 1.8 N lifts 0.716 kg, 4 x 1.62 N does not
    with pytest.raises(DynamicsError, match="control_headroom 0.1"):
        headroom_model(heavy, 0.1)


def _hover_under_force(gains: TrackingGains, force: np.ndarray, seconds: float = 3.0, h: float = 0.001):
    """Hover at a point of the planning model itself with a constant external ``force`` [N] added: the
    controller, and the largest position error over the last second [m]."""
    model = QuadrotorModel()
    ctrl = TrackingController(model, gains, period=h)
    ref = np.array([0.0, 0.0, 1.5, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    u_ref = np.full(4, model.mass * model.gravity / 4.0)

    def f(s: np.ndarray, u: np.ndarray) -> np.ndarray:
        d = np.array(derivative(model, s, u))
        d[VELOCITY] += force / model.mass
        return d

    s = ref.copy()
    late = 0.0
    steps = round(seconds / h)
    for k in range(steps):
        u = np.array(ctrl.thrusts(s, ref, u_ref))
        k1 = f(s, u)
        k2 = f(s + 0.5 * h * k1, u)
        k3 = f(s + 0.5 * h * k2, u)
        k4 = f(s + h * k3, u)
        s = s + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        s[QUATERNION] /= np.linalg.norm(s[QUATERNION])
        if k >= steps - round(1.0 / h):
            late = max(late, float(np.linalg.norm(s[0:3] - ref[0:3])))
    return ctrl, late


def test_wind_observer_estimates_and_rejects_a_constant_force() -> None:
    """0.6 N across and 0.3 N up (about a 3 m/s wind's drag, docs/model.md) on a hovering vehicle."""
    force = np.array([0.6, -0.4, 0.3])
    plain, plain_error = _hover_under_force(TrackingGains(observer_gain=0.0), force)
    observed, error = _hover_under_force(TrackingGains(observer_gain=5.0), force)
    # without the observer the position loop holds the force with a steady error: 0.72 N / k_x = 16 mm across
    assert plain_error == pytest.approx(float(np.linalg.norm(force[0:2])) / plain.k_x, rel=0.05)
    assert np.all(plain.force_estimate == 0.0)
    # the observer's first-order estimate settles as exp(-5 t): after 3 s within 1e-6 of the force
    # (the model is exact here; the residual is the rectangle rule over a 1 ms step, well under 1%)
    assert np.allclose(observed.force_estimate, force, atol=0.01 * float(np.linalg.norm(force)))
    assert error < 0.001 and error < 0.05 * plain_error


def test_wind_observer_saturates_without_winding_up() -> None:
    """A force beyond the limit: the estimate stays at the limit, in the force's direction."""
    force = np.array([2.0, 0.0, 0.0])
    ctrl, _ = _hover_under_force(TrackingGains(observer_gain=5.0, observer_limit=1.0), force, seconds=2.0)
    assert float(np.linalg.norm(ctrl.force_estimate)) == pytest.approx(1.0, rel=1e-9)
    assert ctrl.force_estimate[0] == pytest.approx(1.0, rel=1e-3)
