"""Physics of the quadrotor model: mixer, conventions, equilibrium, integration."""

from __future__ import annotations

import math

import numpy as np
import pytest

from kat_ompl.dynamics.model import QuadrotorModel, derivative, integrate, integrate_pieces, rk4_step
from kat_ompl.dynamics.propagator import QuadrotorPropagator
from kat_ompl.dynamics.rotations import quat_to_matrix, tilt_angle
from kat_ompl.errors import DynamicsError

from .conftest import random_aggressive_state

MODEL = QuadrotorModel()
HOVER = [0.0, 0.0, 2.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]


def test_defaults_are_an_aggressive_small_quadrotor() -> None:
    assert MODEL.thrust_to_weight >= 2.5
    assert MODEL.min_thrust <= MODEL.hover_thrust <= MODEL.max_thrust


def test_mixer_is_rotor_geometry_and_yaw_reaction() -> None:
    # moments from r_i x (0, 0, f_i) plus the reaction torque +-c f_i about b3
    rng = np.random.default_rng(0)
    spin = np.array([1.0, -1.0, 1.0, -1.0])
    for _ in range(20):
        f = rng.uniform(0, MODEL.max_thrust, 4)
        moment = sum(np.cross(r, [0.0, 0.0, fi]) for r, fi in zip(MODEL.rotor_positions, f, strict=True))
        moment = moment + np.array([0.0, 0.0, MODEL.torque_coefficient * (spin @ f)])
        expected = np.concatenate([[f.sum()], moment])
        assert np.allclose(MODEL.mixer @ f, expected)
        assert np.allclose(MODEL.wrench(f), expected)
        assert np.allclose(MODEL.rotor_thrusts(*expected), f)


def test_mixer_is_papers_mixer_turned_z_up() -> None:
    d, c = MODEL.arm_length, MODEL.torque_coefficient
    paper = np.array([[1, 1, 1, 1], [0, -d, 0, d], [d, 0, -d, 0], [-c, c, -c, c]])
    flip = np.diag([1.0, 1.0, -1.0, -1.0])  # 180 deg about b1: M2 and M3 change sign
    assert np.allclose(flip @ paper, MODEL.mixer)


def test_hover_is_an_equilibrium() -> None:
    u = [MODEL.hover_thrust] * 4
    assert np.allclose(derivative(MODEL, HOVER, u), 0.0, atol=1e-12)
    s = integrate(MODEL, HOVER, u, 5.0, 0.005)
    assert np.allclose(s, HOVER, atol=1e-9)


def test_z_up_thrust_lifts_and_gravity_pulls_down() -> None:
    up = integrate(MODEL, HOVER, [MODEL.max_thrust] * 4, 0.5, 0.005)
    expected_acc = 4 * MODEL.max_thrust / MODEL.mass - MODEL.gravity
    assert up[2] == pytest.approx(2.0 + 0.5 * expected_acc * 0.25, rel=1e-9)
    fall = integrate(MODEL, HOVER, [0.0] * 4, 0.5, 0.005)
    assert fall[2] == pytest.approx(2.0 - 0.5 * MODEL.gravity * 0.25, rel=1e-9)
    assert fall[9] == pytest.approx(-MODEL.gravity * 0.5, rel=1e-9)


def test_moment_signs_give_right_handed_body_rates() -> None:
    h = MODEL.hover_thrust
    roll = derivative(MODEL, HOVER, [h, h - 0.1, h, h + 0.1])  # f4 > f2: +M1
    pitch = derivative(MODEL, HOVER, [h - 0.1, h, h + 0.1, h])  # f3 > f1: +M2
    yaw = derivative(MODEL, HOVER, [h + 0.1, h - 0.1, h + 0.1, h - 0.1])  # +M3
    assert roll[10] > 0 and abs(roll[11]) < 1e-12 and abs(roll[12]) < 1e-12
    assert pitch[11] > 0 and abs(pitch[10]) < 1e-12
    assert yaw[12] > 0 and abs(yaw[10]) < 1e-12
    # a positive body roll rate turns b3 towards -y of the world (right-handed about +x)
    s = list(HOVER)
    s[10] = 1.0
    later = integrate(MODEL, s, [h] * 4, 0.1, 0.005)
    assert quat_to_matrix(later[3:7])[1, 2] < 0


def test_forward_then_backward_returns_to_start(rng: np.random.Generator) -> None:
    for _ in range(10):
        s0 = random_aggressive_state(rng)
        # thrusts within 0.5 N of hover: up to 70 rad/s^2 of angular acceleration
        u = MODEL.hover_thrust + rng.uniform(-0.5, 0.5, 4)
        s1 = integrate(MODEL, s0, u, 1.0, 0.005)
        back = integrate(MODEL, s1, u, -1.0, 0.005)
        assert np.max(np.abs(np.array(back) - s0)) < 1e-6
        assert abs(np.linalg.norm(s1[3:7]) - 1.0) < 1e-12


def test_rk4_is_fourth_order() -> None:
    s0 = [0, 0, 0, math.cos(0.4), math.sin(0.4), 0, 0, 1.0, 0.5, 0.0, 2.0, -1.0, 0.5]
    u = [2.0, 1.0, 2.5, 1.5]
    ref = integrate(MODEL, s0, u, 0.4, 0.0005)
    err = [np.max(np.abs(np.array(integrate(MODEL, s0, u, 0.4, h)) - ref)) for h in (0.04, 0.02)]
    assert 10 < err[0] / err[1] < 24  # ~16 for a 4th-order method


def test_rk4_step_is_classical_rk4_of_the_derivative_to_the_last_bit() -> None:
    """The scalar RK4 (written out per stage for speed) against RK4 composed from ``derivative``."""
    model = QuadrotorModel(inertia=(0.006, 0.008, 0.012))  # unequal, so every gyroscopic term counts
    rng = np.random.default_rng(11)
    for _ in range(500):
        s = [float(v) for v in random_aggressive_state(rng)]
        u = [float(v) for v in rng.uniform(model.min_thrust, model.max_thrust, 4)]
        h = float(rng.choice([0.005, -0.005, 0.0013]))
        k1 = derivative(model, s, u)
        k2 = derivative(model, [a + 0.5 * h * b for a, b in zip(s, k1, strict=True)], u)
        k3 = derivative(model, [a + 0.5 * h * b for a, b in zip(s, k2, strict=True)], u)
        k4 = derivative(model, [a + h * b for a, b in zip(s, k3, strict=True)], u)
        h6 = h / 6.0
        out = [a + h6 * (b1 + 2.0 * b2 + 2.0 * b3 + b4) for a, b1, b2, b3, b4 in zip(s, k1, k2, k3, k4, strict=True)]
        n = math.sqrt(out[3] ** 2 + out[4] ** 2 + out[5] ** 2 + out[6] ** 2)
        out[3:7] = [v / n for v in out[3:7]]
        assert rk4_step(model, s, u, h) == out


def test_integrate_splits_duration_into_equal_steps() -> None:
    s0 = random_aggressive_state(np.random.default_rng(3))
    u = [1.0, 2.0, 3.0, 2.0]
    two = integrate(MODEL, integrate(MODEL, s0, u, 0.01, 0.005), u, 0.01, 0.005)
    assert np.allclose(integrate(MODEL, s0, u, 0.02, 0.005), two, atol=1e-14)
    one = rk4_step(MODEL, s0, u, 0.007)
    assert np.allclose(integrate(MODEL, s0, u, 0.007, 0.01), one, atol=1e-15)


def test_integrate_pieces_are_the_states_of_one_integrate_per_piece() -> None:
    s0 = random_aggressive_state(np.random.default_rng(5))
    u = [1.0, 2.0, 3.0, 2.0]
    for duration, pieces in ((0.02, 7), (-0.02, 3), (0.05, 4)):  # 0.05 / 4 > the step: two RK4 steps a piece
        expected, x = [], s0
        for _ in range(pieces):
            x = integrate(MODEL, x, u, duration / pieces, 0.005)
            expected.append(x)
        assert list(integrate_pieces(MODEL, s0, u, duration, pieces, 0.005)) == expected
    prop = QuadrotorPropagator(MODEL, 0.005)
    expected, x = [], s0
    for _ in range(5):
        x = prop.propagate_array(x, [100.0, -5.0, 3.0, 2.0], 0.004)
        expected.append(x)
    assert list(prop.propagate_pieces(s0, [100.0, -5.0, 3.0, 2.0], 0.02, 5)) == expected  # saturated alike
    with pytest.raises(DynamicsError, match="pieces"):
        next(integrate_pieces(MODEL, s0, u, 0.02, 0, 0.005))


def test_propagator_saturates_thrusts() -> None:
    prop = QuadrotorPropagator(MODEL, 0.005)
    high = prop.propagate_array(HOVER, [100.0] * 4, 0.2)
    at_max = prop.propagate_array(HOVER, [MODEL.max_thrust] * 4, 0.2)
    assert np.allclose(high, at_max)
    low = prop.propagate_array(HOVER, [-5.0] * 4, 0.2)
    assert np.allclose(low, prop.propagate_array(HOVER, [MODEL.min_thrust] * 4, 0.2))


def test_tilt_angle() -> None:
    a = math.radians(50)
    assert tilt_angle([math.cos(a / 2), math.sin(a / 2), 0, 0]) == pytest.approx(a)


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("mass", -1.0),
        ("mass", float("nan")),
        ("arm_length", 0.0),
        ("inertia", (0.1, -0.1, 0.1)),
        ("max_thrust", 1.0),
        ("min_thrust", 7.0),
        ("gravity", float("inf")),
    ],
)
def test_bad_model_parameters_name_the_field(field: str, value: object) -> None:
    with pytest.raises(DynamicsError, match=f"model.{field}"):
        QuadrotorModel(**{field: value})
