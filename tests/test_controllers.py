"""The forward and time-reversed controllers, saturation and the near-hover set S_holo*."""

from __future__ import annotations

import math

import numpy as np
import pytest

from kat_ompl.dynamics.controllers import ControllerGains, GeometricController, allocate, mirror
from kat_ompl.dynamics.model import QuadrotorModel
from kat_ompl.dynamics.near_hover import NearHoverSet
from kat_ompl.dynamics.rollout import fly
from kat_ompl.errors import OptionsError

from .conftest import random_aggressive_state

MODEL = QuadrotorModel()
CTRL = GeometricController(MODEL)
HOLO = NearHoverSet()
TIME_BOUND = 4.0  # s, the bound on the time to reach S_holo*
HOVER = [1.0, 2.0, 3.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]


def _in_bounds(controls: np.ndarray) -> bool:
    return bool(np.all(controls >= MODEL.min_thrust - 1e-12) and np.all(controls <= MODEL.max_thrust + 1e-12))


def test_forward_and_backward_closed_loops_reach_near_hover(rng: np.random.Generator) -> None:
    for _ in range(60):
        s = random_aggressive_state(rng, max_tilt_deg=85.0, max_speed=8.0, max_rate=5.0)
        stop = lambda x, t: HOLO.contains(x)  # noqa: E731
        fwd = fly(
            MODEL, lambda x, t: CTRL.forward(x), s, control_period=0.01, step=0.005, max_time=TIME_BOUND, stop=stop
        )
        bwd = fly(
            MODEL,
            lambda x, t: CTRL.backward(x),
            s,
            control_period=0.01,
            step=0.005,
            max_time=TIME_BOUND,
            stop=stop,
            backward=True,
        )
        assert fwd.reached and HOLO.contains(fwd.states[-1])
        assert bwd.reached and HOLO.contains(bwd.states[0])
        assert np.allclose(fwd.states[0], s) and np.allclose(bwd.states[-1], s)
        assert _in_bounds(fwd.controls) and _in_bounds(bwd.controls)


def test_closed_loop_converges_to_hover_not_just_near_it(rng: np.random.Generator) -> None:
    s = random_aggressive_state(rng)
    fwd = fly(
        MODEL, lambda x, t: CTRL.forward(x), s, control_period=0.01, step=0.005, max_time=8.0, stop=lambda x, t: False
    )
    end = fwd.states[-1]
    assert np.linalg.norm(end[7:13]) < 1e-5
    assert HOLO.measure(end) < 1e-5


def test_hover_is_an_equilibrium_of_both_controllers() -> None:
    assert np.allclose(CTRL.forward(HOVER), [MODEL.hover_thrust] * 4)
    assert np.allclose(CTRL.backward(HOVER), [MODEL.hover_thrust] * 4)
    fwd = fly(
        MODEL,
        lambda x, t: CTRL.forward(x),
        HOVER,
        control_period=0.01,
        step=0.005,
        max_time=2.0,
        stop=lambda x, t: False,
    )
    assert np.allclose(fwd.states, HOVER, atol=1e-10)


def test_backward_loop_is_the_mirror_of_the_forward_loop(rng: np.random.Generator) -> None:
    s = random_aggressive_state(rng)
    never = lambda x, t: False  # noqa: E731
    bwd = fly(
        MODEL,
        lambda x, t: CTRL.backward(x),
        s,
        control_period=0.01,
        step=0.005,
        max_time=1.0,
        stop=never,
        backward=True,
    )
    fwd = fly(MODEL, lambda x, t: CTRL.forward(x), mirror(s), control_period=0.01, step=0.005, max_time=1.0, stop=never)
    # the backward flight read in reverse time is the forward flight of the mirrored state
    mirrored = np.array([mirror(x) for x in bwd.states[::-1]])
    assert np.allclose(mirrored, fwd.states, atol=1e-9)
    assert np.allclose(bwd.controls[::-1], fwd.controls, atol=1e-9)


def test_backward_rollout_replays_forward(rng: np.random.Generator) -> None:
    s = random_aggressive_state(rng)
    bwd = fly(
        MODEL,
        lambda x, t: CTRL.backward(x),
        s,
        control_period=0.02,
        step=0.005,
        max_time=1.0,
        stop=lambda x, t: False,
        backward=True,
    )
    from kat_ompl.dynamics.model import integrate

    for k in range(len(bwd.controls)):
        nxt = integrate(MODEL, bwd.states[k], bwd.controls[k], bwd.durations[k], 0.005)
        assert np.max(np.abs(np.array(nxt) - bwd.states[k + 1])) < 1e-9


def test_allocation_saturates_and_keeps_attitude_priority() -> None:
    # an impossible demand: huge roll moment and thrust
    f = allocate(MODEL, 40.0, (5.0, 0.0, 1.0))
    assert all(MODEL.min_thrust <= v <= MODEL.max_thrust for v in f)
    f1, m1, m2, m3 = MODEL.wrench(f)
    assert m1 == pytest.approx(MODEL.arm_length * (MODEL.max_thrust - MODEL.min_thrust))  # full roll authority
    assert abs(m2) < 1e-12
    # a feasible demand is met exactly
    want = (7.0, 0.1, -0.05, 0.01)
    assert np.allclose(MODEL.wrench(allocate(MODEL, want[0], want[1:])), want)


def test_tracking_controller_holds_a_setpoint() -> None:
    s = list(HOVER)
    s[0] += 0.5
    track = lambda x, t: CTRL.track(x, HOVER[:3], [0, 0, 0], [0, 0, 0], 0.3)  # noqa: E731
    fl = fly(MODEL, track, s, control_period=0.02, step=0.005, max_time=8.0, stop=lambda x, t: False)
    end = fl.states[-1]
    assert np.allclose(end[:3], HOVER[:3], atol=1e-4)
    yaw = math.atan2(2 * (end[3] * end[6] + end[4] * end[5]), 1 - 2 * (end[5] ** 2 + end[6] ** 2))
    assert yaw == pytest.approx(0.3, abs=1e-3)


def test_near_hover_set() -> None:
    assert HOLO.contains(HOVER)
    fast = list(HOVER)
    fast[7] = 1.0
    assert not HOLO.contains(fast)
    a = math.radians(80)
    tilted = list(HOVER)
    tilted[3:7] = [math.cos(a / 2), math.sin(a / 2), 0, 0]
    assert HOLO.measure(tilted) == pytest.approx(HOLO.w_r * 2 * math.sin(a / 4))
    # heading does not matter
    yawed = list(HOVER)
    yawed[3:7] = [math.cos(1.0), 0, 0, math.sin(1.0)]
    assert HOLO.measure(yawed) == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize(("name", "value"), [("epsilon", 0.0), ("w_v", -1.0), ("epsilon", "abc")])
def test_bad_near_hover_options(name: str, value: object) -> None:
    with pytest.raises(OptionsError, match=f"near_hover.{name}"):
        NearHoverSet().replace(**{name: value})


def test_bad_gains() -> None:
    with pytest.raises(OptionsError, match="controller.max_tilt_deg"):
        ControllerGains(max_tilt_deg=95.0)
