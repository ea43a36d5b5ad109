"""Fly a planned trajectory closed-loop in RotorPy, one trial at a time, and check the executed flight with FCL.

A trial (:func:`fly_trial`):

1. draws the vehicle (mass, inertia) and the mean wind from the disturbance
   model and ``(seed, trial)``, and builds a RotorPy multirotor from the
   planning model (:mod:`kat_ompl.sim.vehicle`);
2. starts exactly at the plan's first state and steps the flight in steps of
   at most ``step`` seconds (1 ms by default; each planned control interval
   is split into equal steps). At each step the controller
   (:class:`~kat_ompl.sim.controller.TrackingController`, or another of
   :mod:`kat_ompl.sim.trackers`, knowing only the nominal model) gets the true state plus estimate noise and the planned
   state and thrusts at that instant (the plan re-flown through this
   package's model from its row, :func:`build_reference`), and commands rotor
   speeds ``sqrt(f_i / k_eta)``. With path following (the default,
   :class:`~kat_ompl.sim.controller.TrackingGains`) the planned instant is
   re-timed each step so that the vehicle has no along-track error (at 0.5
   to 1.5 times the clock's rate, where the plan is faster than 0.5 m/s);
   the flight then ends when the plan's last instant is reached, up to
   :data:`STRETCH` times the plan's duration;
3. checks the robot's collision geometry against each obstacle of the scene
   after every step (:class:`ClearanceMonitor`), and stops at the first
   contact: that trial failed at the window (or obstacle) it touched. A
   flight that touches nothing but ends farther than the scene's goal
   tolerance from the plan's end (it lost the plan on the way) failed at
   ``goal``.

The tracking error at a step is the distance between the executed position
and the planned position of the instant followed [m] and the angle between
the executed and the planned attitude [deg]; the time shift is the clock
less that instant's planned time [s].
"""

from __future__ import annotations

import concurrent.futures
import dataclasses
import math
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..dynamics.model import BODY_RATE, QUATERNION, VELOCITY, QuadrotorModel
from ..dynamics.model import rk4_step as model_rk4_step
from ..dynamics.rotations import quat_mul, quat_to_matrix, rotvec_quat, slerp
from ..errors import KATError
from ..io.trajectory import Plan, Trajectory, read_plan
from ..world.collision import CollisionChecker
from ..world.obstacles import WallObstacle
from ..world.scene import Scene
from . import vehicle as rp
from .controller import TrackingGains, attitude_error_deg
from .disturbances import Disturbance, Gust, draw, trial_generators
from .trackers import make_tracker

__all__ = [
    "ClearanceMonitor",
    "NEAR",
    "PATH_PERIOD",
    "Reference",
    "STEP",
    "SUBSTEP_TRAVEL",
    "TrialResult",
    "build_reference",
    "default_gains",
    "fly_plan",
    "fly_trial",
    "run_trials",
]


STEP = 0.001
"""Default simulation and control step [s]."""

PATH_PERIOD = 0.02
"""Executed positions are recorded about this often [s] (for figures)."""

NEAR = 0.3
"""Clearance to an obstacle is measured when the robot's bounding sphere is within this of its box [m]."""

SUBSTEP_TRAVEL = 0.0005
"""Largest body-point travel between the poses checked inside a step that might graze [m]."""

FOLLOW_SPEED = 0.5
"""Path following re-times the plan only where its speed is above this [m/s]."""

FOLLOW_RATE = 0.5
"""Path following moves along the plan at 1 +- this times the clock's rate."""

STRETCH = 3
"""A trial stops after this many times the plan's steps (path following can slow it down)."""


@dataclasses.dataclass(frozen=True)
class Reference:
    """The plan at every simulation step.

    Attributes
    ----------
    times : (N + 1,) float
        [s]
    states : (N + 1, 13) float
        Planned state at each time.
    controls : (N, 4) float
        Planned rotor thrusts over each step [N].
    steps : (N,) float
        Step lengths [s].
    """

    times: np.ndarray
    states: np.ndarray
    controls: np.ndarray
    steps: np.ndarray

    def at(self, phase: float) -> tuple[np.ndarray, float]:
        """The planned state (13,) and time [s] at a fractional step index ``0 <= phase <= N``.

        Linear between the two neighbouring steps (the quaternion renormalized; steps are 1 ms).
        """
        j = min(int(phase), len(self.steps) - 1)
        a = phase - j
        state = (1.0 - a) * self.states[j] + a * self.states[j + 1]
        state[QUATERNION] /= np.linalg.norm(state[QUATERNION])
        return state, float(self.times[j] + a * self.steps[j])


def build_reference(traj: Trajectory, model: QuadrotorModel, step: float = STEP) -> Reference:
    """Split each planned interval into equal steps of at most ``step`` and fly it through the model from its row.

    Each row restarts from the planned state, so the reference never drifts
    from the plan; inside a row it is the plan's own model under the row's
    thrusts (classical RK4 at the step).
    """
    states: list[Sequence[float]] = []
    controls: list[np.ndarray] = []
    steps: list[float] = []
    for k, dt in enumerate(traj.durations):
        n = max(1, math.ceil(float(dt) / step - 1e-9))
        h = float(dt) / n
        s: Sequence[float] = traj.states[k]
        u = traj.controls[k]
        for _ in range(n):
            states.append(s)
            controls.append(u)
            steps.append(h)
            s = model_rk4_step(model, s, u, h)
    states.append(traj.states[-1])
    steps_arr = np.array(steps)
    return Reference(np.concatenate([[0.0], np.cumsum(steps_arr)]), np.array(states), np.array(controls), steps_arr)


class ClearanceMonitor:
    """Contact and clearance of the robot against each obstacle along an executed flight.

    After each step, for every obstacle whose bounding box (grown by the
    robot's bounding radius plus :data:`NEAR`) holds the robot's centre, the
    clearance at the new pose is computed with FCL
    (:meth:`kat_ompl.world.collision.CollisionChecker.clearance`). A step
    whose end clearances are both no larger than the largest travel of any
    body point over it (``|dp| + r angle``, ``r`` the bounding radius) might
    hide a graze, so poses interpolated along it (linear position, slerp
    attitude; the executed motion departs from these by micrometres over a
    1 ms step) are checked too, at most :data:`SUBSTEP_TRAVEL` apart.

    Parameters
    ----------
    scene : Scene
    """

    def __init__(self, scene: Scene) -> None:
        robot = scene.robot
        self.radius = robot.bounding_radius
        grow = self.radius + NEAR
        self.window_of: list[int | None] = []
        self._entries = []
        w = 0
        for ob in scene.obstacles:
            lo, hi = (np.asarray(b, dtype=float) for b in ob.mesh().bounds)
            self._entries.append((CollisionChecker([ob], robot), lo - grow, hi + grow))
            if isinstance(ob, WallObstacle):
                self.window_of.append(w)
                w += 1
            else:
                self.window_of.append(None)
        self.min_clearance = np.full(len(self._entries), math.inf)
        self._last = np.full(len(self._entries), math.inf)

    def label(self, obstacle: int) -> str:
        """``window i`` (1-based, for a wall) or ``obstacle j`` (0-based, the scene file's index)."""
        w = self.window_of[obstacle]
        return f"window {w + 1}" if w is not None else f"obstacle {obstacle}"

    def step(self, p0: np.ndarray, q0: np.ndarray, p1: np.ndarray, q1: np.ndarray) -> int | None:
        """Check the step from pose 0 to pose 1; return the index of an obstacle touched, else None.

        Positions (3,) [m], quaternions (4,) ``[w, x, y, z]``.
        """
        travel = float(np.linalg.norm(p1 - p0)) + self.radius * math.radians(attitude_error_deg(q0, q1))
        for j, (checker, lo, hi) in enumerate(self._entries):
            if np.any(p1 < lo) or np.any(p1 > hi):
                self._last[j] = math.inf
                continue
            d1 = checker.clearance(p1, q1)
            best = d1
            d0 = self._last[j] if math.isfinite(self._last[j]) else checker.clearance(p0, q0)
            if d1 > 0.0 and d0 <= travel and d1 <= travel:
                k = max(2, math.ceil(travel / SUBSTEP_TRAVEL))
                for m in range(1, k):
                    t = m / k
                    d = checker.clearance(p0 + t * (p1 - p0), slerp(q0, q1, t))
                    best = min(best, d)
                    if d <= 0.0:
                        break
            self._last[j] = d1
            self.min_clearance[j] = min(self.min_clearance[j], best)
            if best <= 0.0:
                return j
        return None


@dataclasses.dataclass(frozen=True)
class TrialResult:
    """One executed flight.

    Attributes
    ----------
    trial : int
    passed : bool
        No contact with any obstacle over the whole flight, and it ended within the scene's goal
        tolerance of the plan's end.
    failed_at : str
        ``""`` when passed, else ``window i`` or ``obstacle j`` (the first contact), or ``goal``
        (no contact, but the flight ended farther than the goal tolerance from the plan's end).
    contact_time : float or None
        Time of the first contact [s].
    windows_passed : tuple of bool
        Per window: passed (the flight went past its planned passage time and did not touch it).
    min_clearance : float
        Smallest clearance to any obstacle along the executed flight [m] (0 at contact).
    min_clearance_at : str
        Where it happened (``window i`` or ``obstacle j``).
    window_clearance : tuple of float
        Smallest clearance to each window's wall [m] (``inf`` if never within reach).
    max_position_error : float
        Largest distance between executed and planned position [m].
    max_attitude_error_deg : float
        Largest angle between executed and planned attitude [deg].
    max_time_shift : float
        Largest difference between the clock and the planned time of the state followed [s]
        (0 without path following).
    end_error : float
        Distance between the flight's last position and the plan's [m].
    duration : float
        Simulated time [s] (the plan's duration, stretched by path following, unless the
        flight stopped at a contact).
    disturbance : dict
        The drawn vehicle and mean wind.
    path : (k, 3) float
        Executed positions about every :data:`PATH_PERIOD` [m] (not in :meth:`record`).
    """

    trial: int
    passed: bool
    failed_at: str
    contact_time: float | None
    windows_passed: tuple[bool, ...]
    min_clearance: float
    min_clearance_at: str
    window_clearance: tuple[float, ...]
    max_position_error: float
    max_attitude_error_deg: float
    max_time_shift: float
    end_error: float
    duration: float
    disturbance: dict[str, Any]
    path: np.ndarray = dataclasses.field(repr=False, compare=False)

    def record(self) -> dict[str, Any]:
        """Plain values for JSON (``inf`` clearances as None)."""
        out = {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.name != "path"}
        out["windows_passed"] = list(self.windows_passed)
        out["window_clearance"] = [c if math.isfinite(c) else None for c in self.window_clearance]
        if not math.isfinite(self.min_clearance):
            out["min_clearance"] = None
        return out


def fly_trial(
    plan: Plan,
    reference: Reference,
    disturbance: Disturbance,
    seed: int,
    trial: int,
    gains: TrackingGains | None = None,
    controller: str = "kat",
) -> TrialResult:
    """Execute the plan once under a disturbance drawn from ``(seed, trial)``.

    Parameters
    ----------
    plan : Plan
    reference : Reference
        ``build_reference(plan.trajectory, plan.model, step)``.
    disturbance : Disturbance
    seed, trial : int
        Together they fix every random draw of the trial.
    gains : TrackingGains, optional
        The ``kat`` controller's gains; ``thrust_lead`` applies to every controller.
    controller : str
        A name of :data:`kat_ompl.sim.trackers.CONTROLLERS`.

    Returns
    -------
    TrialResult
    """
    model = plan.model
    params_rng, noise_rng, gust_rng = trial_generators(seed, trial)
    drawn = draw(disturbance, model.mass, model.inertia, params_rng)
    params = rp.rotorpy_params(
        model, drawn.mass, drawn.inertia, disturbance.motor_time_constant, disturbance.aerodynamics
    )
    vehicle = rp.make_vehicle(params, disturbance.aerodynamics)
    k_eta = params["k_eta"]
    ideal_motors = disturbance.motor_time_constant == 0.0
    gains = gains or TrackingGains()
    tracker = make_tracker(controller, model, gains, float(np.median(reference.steps)))
    aero = None
    if gains.aero_compensation and controller == "kat":
        aero = tuple(rp.make_vehicle(rp.rotorpy_params(model, aerodynamics=on), on) for on in (True, False))
    monitor = ClearanceMonitor(plan.scene)
    gust = Gust(disturbance.gust_std, disturbance.gust_time_constant, gust_rng)
    wind_mean = np.array(drawn.wind_mean)
    sigma = np.concatenate(
        [
            np.full(3, disturbance.position_noise),
            np.full(3, math.radians(disturbance.attitude_noise_deg)),
            np.full(3, disturbance.velocity_noise),
            np.full(3, math.radians(disturbance.rate_noise_deg)),
        ]
    )

    s = np.array(reference.states[0], dtype=float)
    r = rp.to_rotorpy(s, np.sqrt(np.maximum(reference.controls[0], 0.0) / k_eta), wind_mean + gust.value)
    every = max(1, round(PATH_PERIOD / float(np.median(reference.steps))))
    lead = round(gains.thrust_lead / float(np.median(reference.steps)))
    n = len(reference.steps)
    path = [s[0:3].copy()]
    max_pos = max_att = max_shift = 0.0
    contact: int | None = None
    t = phase = 0.0
    ref, t_plan = reference.at(phase)  # the planned instant followed, updated after each step
    for k in range(1, STRETCH * n + 1):
        if phase >= n:
            break
        i = min(int(phase), n - 1)
        h = float(reference.steps[i])
        noise = sigma * noise_rng.standard_normal(12)
        est = s.copy()
        est[0:3] += noise[0:3]
        est[QUATERNION] = quat_mul(s[QUATERNION], rotvec_quat(noise[3:6]))
        est[7:13] += noise[6:12]
        u_ff = reference.controls[min(i + lead, n - 1)]
        external = _aero_wrench(aero, est, np.sqrt(np.maximum(reference.controls[i], 0.0) / k_eta)) if aero else None
        weight = gains.axis_weight(t_plan, plan.passage_times)
        u = np.asarray(tracker.thrusts(est, ref, u_ff, external, weight))
        speeds = np.sqrt(np.maximum(u, 0.0) / k_eta)
        if ideal_motors:
            r[16:20] = np.clip(speeds, vehicle.rotor_speed_min, vehicle.rotor_speed_max)
        r[13:16] = wind_mean + gust.step(h)
        r = rp.rk4_step(vehicle, r, speeds, h)
        s_next = rp.from_rotorpy(r)
        t += h
        if not np.isfinite(s_next).all():
            raise KATError(f"trial {trial}: the simulated state is not finite at t = {t:.3f} s")
        phase = _advance(reference, phase + 1.0, s_next[0:3], tracker.follows_path)
        ref, t_plan = reference.at(phase)
        max_shift = max(max_shift, abs(t - t_plan))
        max_pos = max(max_pos, float(np.linalg.norm(s_next[0:3] - ref[0:3])))
        max_att = max(max_att, attitude_error_deg(s_next[QUATERNION], ref[QUATERNION]))
        contact = monitor.step(s[0:3], s[QUATERNION], s_next[0:3], s_next[QUATERNION])
        s = s_next
        if k % every == 0 or contact is not None:
            path.append(s[0:3].copy())
        if contact is not None:
            break
    end_error = float(np.linalg.norm(s[0:3] - reference.states[-1][0:3]))
    arrived = phase >= n and end_error <= plan.scene.goal_tolerance
    flight = _Ending(t, t_plan, max_pos, max_att, max_shift, end_error, arrived)
    return _result(plan, monitor, trial, contact, flight, drawn.as_dict(), np.array(path))


def _advance(reference: Reference, phase: float, position: np.ndarray, follow: bool) -> float:
    """The next step index along the plan: ``phase`` itself, or with path following moved so
    that the position has no along-track error (by at most :data:`FOLLOW_RATE` steps, where
    the plan is faster than :data:`FOLLOW_SPEED`)."""
    n = len(reference.steps)
    if not follow or phase >= n:
        return min(phase, float(n))
    state, _ = reference.at(phase)
    v = state[VELOCITY]
    vv = float(v @ v)
    if vv <= FOLLOW_SPEED**2:
        return phase
    shift = float((position - state[0:3]) @ v) / vv / float(reference.steps[min(int(phase), n - 1)])
    return min(phase + max(-FOLLOW_RATE, min(FOLLOW_RATE, shift)), float(n))


@dataclasses.dataclass(frozen=True)
class _Ending:
    """How an executed flight ended: clock and plan times [s], largest errors, the end's distance [m]."""

    time: float
    plan_time: float
    max_position_error: float
    max_attitude_error_deg: float
    max_time_shift: float
    end_error: float
    arrived: bool


def _aero_wrench(vehicles: tuple[Any, Any], s: np.ndarray, speeds: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """RotorPy's wrench with aerodynamics less the one without, at state ``s`` in still air.

    ``vehicles`` are the nominal vehicle with and without aerodynamics; returns the force in the
    world frame [N] and the moment in the body frame [N m].
    """
    r = quat_to_matrix(s[QUATERNION])
    airspeed = r.T @ s[VELOCITY]
    force, moment = vehicles[0].compute_body_wrench(s[BODY_RATE], speeds, airspeed)
    force0, moment0 = vehicles[1].compute_body_wrench(s[BODY_RATE], speeds, airspeed)
    return r @ (force - force0), moment - moment0


def _result(
    plan: Plan,
    monitor: ClearanceMonitor,
    trial: int,
    contact: int | None,
    flight: _Ending,
    drawn: dict[str, Any],
    path: np.ndarray,
) -> TrialResult:
    n_windows = len(plan.scene.windows)
    failed_window = monitor.window_of[contact] if contact is not None else None
    passed_windows = []
    for w in range(n_windows):
        reached = contact is None or (w < len(plan.passage_times) and plan.passage_times[w] < flight.plan_time)
        passed_windows.append(bool(reached and failed_window != w))
    window_clearance = [math.inf] * n_windows
    for j, index in enumerate(monitor.window_of):
        if index is not None:
            window_clearance[index] = float(monitor.min_clearance[j])
    j_min = int(np.argmin(monitor.min_clearance)) if len(monitor.min_clearance) else -1
    failed_at = monitor.label(contact) if contact is not None else "" if flight.arrived else "goal"
    return TrialResult(
        trial=trial,
        passed=failed_at == "",
        failed_at=failed_at,
        contact_time=flight.time if contact is not None else None,
        windows_passed=tuple(passed_windows),
        min_clearance=float(monitor.min_clearance[j_min]) if j_min >= 0 else math.inf,
        min_clearance_at=monitor.label(j_min) if j_min >= 0 and math.isfinite(monitor.min_clearance[j_min]) else "",
        window_clearance=tuple(window_clearance),
        max_position_error=flight.max_position_error,
        max_attitude_error_deg=flight.max_attitude_error_deg,
        max_time_shift=flight.max_time_shift,
        end_error=flight.end_error,
        duration=flight.time,
        disturbance=drawn,
        path=path,
    )


def default_gains(disturbance: Disturbance) -> TrackingGains:
    """The controller ``kat fly`` uses under ``disturbance``: default gains, the thrusts led by the motor lag."""
    return TrackingGains(thrust_lead=disturbance.motor_time_constant)


def fly_plan(
    plan: Plan,
    disturbance: Disturbance,
    seed: int,
    trials: int,
    gains: TrackingGains | None = None,
    step: float = STEP,
) -> list[TrialResult]:
    """Trials ``0 .. trials - 1`` of a plan held in memory, one after another in this process.

    The same trials as :func:`run_trials` gives for the plan's files with the same arguments.
    """
    reference = build_reference(plan.trajectory, plan.model, step)
    return [fly_trial(plan, reference, disturbance, seed, i, gains) for i in range(trials)]


_WORKER: dict[str, Any] = {}
"""The plan and reference a worker process last loaded, so its trials of one plan read the files once."""


def _trial_task(
    json_path: str,
    scene_path: str | None,
    step: float,
    disturbance: Disturbance,
    seed: int,
    trial: int,
    gains: TrackingGains | None,
    controller: str = "kat",
) -> TrialResult:
    key = (json_path, scene_path, step)
    if _WORKER.get("key") != key:
        plan = read_plan(json_path, scene_path)
        _WORKER.update(key=key, plan=plan, reference=build_reference(plan.trajectory, plan.model, step))
    return fly_trial(_WORKER["plan"], _WORKER["reference"], disturbance, seed, trial, gains, controller)


def run_trials(
    json_path: str | Path,
    disturbance: Disturbance,
    seed: int,
    trials: int,
    *,
    scene_path: str | Path | None = None,
    gains: TrackingGains | None = None,
    controller: str = "kat",
    workers: int = 1,
    client: Any = None,
    step: float = STEP,
    on_result: Callable[[TrialResult], None] | None = None,
) -> list[TrialResult]:
    """Trials ``0 .. trials - 1`` of one plan: in this process, in ``workers`` local processes, or on a Dask cluster.

    Parameters
    ----------
    json_path, scene_path : str or Path
        As for :func:`kat_ompl.io.trajectory.read_plan`; with ``client`` they must be readable by the cluster's workers.
    disturbance : Disturbance
    seed, trials : int
    gains : TrackingGains, optional
    controller : str
        A name of :data:`kat_ompl.sim.trackers.CONTROLLERS` (``gains`` are the ``kat`` one's).
    workers : int
        Local worker processes (1: this process); ignored with ``client``.
    client : dask.distributed.Client, optional
        Send each trial to this cluster's workers instead.
    step : float
        Simulation step [s].
    on_result : callable, optional
        Called with each result as it finishes (in completion order).

    Returns
    -------
    list of TrialResult
        In trial order; the same whatever ``workers`` or ``client``.
    """
    args = (str(json_path), None if scene_path is None else str(scene_path), step, disturbance, seed)
    results: list[TrialResult] = []

    def done(result: TrialResult) -> None:
        results.append(result)
        if on_result is not None:
            on_result(result)

    if client is not None:
        from dask.distributed import as_completed

        for future in as_completed(
            [client.submit(_trial_task, *args, i, gains, controller, pure=False) for i in range(trials)]
        ):
            done(future.result())
    elif workers <= 1:
        for i in range(trials):
            done(_trial_task(*args, i, gains, controller))
    else:
        with concurrent.futures.ProcessPoolExecutor(max_workers=workers) as pool:
            for future in concurrent.futures.as_completed(
                [pool.submit(_trial_task, *args, i, gains, controller) for i in range(trials)]
            ):
                done(future.result())
    return sorted(results, key=lambda r: r.trial)
