"""KAT, the Kinodynamic Aggressive Trajectory planner, as an OMPL control planner.

Y. Guo, Z. Su, D. Berenson, D. Zhao, "A Kinodynamic Aggressive Trajectory
Planner for Narrow Passages" (the paper's Algorithm 1). ``solve(ptc)`` runs
the six stages, each in its own module of :mod:`kat_ompl.stages`:

1. holonomic path in SE(3) (``holonomic``), simplified;
2. narrow points and their clusters (``narrow_points``, Algorithm 2);
3. maximum-margin configuration per passage (``max_margin``);
4. escape-velocity direction (``escape_velocity``, Algorithm 3);
5. dual-direction planning with ``C_f`` and ``C_b`` (``dual_direction``);
6. one forward flight from the start hover through every local path to the
   goal hover (``connection``).

If a stage fails (no passage can be flown, a connection cannot be found) the
attempt is abandoned and a new holonomic path is planned, until the
termination condition fires. A solution is reported exact only after
:func:`kat_ompl.toolkit.verify.check_path` confirms it is dynamically
consistent and keeps ``safety_margin`` from the obstacles in continuous time;
a path that fails it is never returned.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import gc
import math
import time
from collections.abc import Iterator, Sequence
from typing import Any, ClassVar

import numpy as np
from ompl import base as ob
from ompl import control as oc
from ompl import geometric as og
from ompl import util as ou

from ..dynamics.controllers import ControllerGains, GeometricController, headroom_model
from ..dynamics.limits import motion_bounds, point_mass_time
from ..dynamics.model import (
    DEFAULT_INTEGRATION_STEP,
    QUATERNION,
    VELOCITY,
    QuadrotorModel,
    integrate,
    integrate_pieces,
)
from ..dynamics.near_hover import NearHoverSet
from ..dynamics.propagator import propagator_of
from ..dynamics.rotations import tilt_angle, yaw_of
from ..dynamics.spaces import array_to_state, pose_to_array, state_to_array
from ..errors import KATError
from ..options import ConfigurablePlanner, Options, option
from ..stages.connection import (
    Boundary,
    Flight,
    FlightLimits,
    Piece,
    boundary,
    cheapest_sequence,
    direct_time,
    fly_path,
    local_boundary,
)
from ..stages.dual_direction import LocalPath, local_paths
from ..stages.escape_velocity import escape_direction
from ..stages.holonomic import (
    CENTRING_RADIUS,
    LiftFailed,
    PassageSampler,
    PointClearance,
    attitude_probe,
    core_probe,
    lead_setup,
    lift,
    se3_setup,
    solve_path,
)
from ..stages.max_margin import max_margin_pose
from ..stages.narrow_points import NarrowPassage, cluster, find_narrow_points
from ..toolkit.capabilities import capabilities
from ..toolkit.certify import MotionCertifier
from ..toolkit.paths import densify
from ..toolkit.verify import check_path
from ..toolkit.view import PlanningInterrupted, ProblemView
from ..typed import Vector
from .registry import GEOMETRIC_PLANNERS, PlannerFactory
from .whitelist_rrt import WhitelistRRT

__all__ = [
    "KAT",
    "KATOptions",
    "KATReport",
    "PLANNING_FALLBACK_RESOLUTION",
    "REFERENCE_BODY_RADIUS",
    "SCALED_LENGTHS",
]


@dataclasses.dataclass(frozen=True)
class KATOptions(Options):
    """Every parameter of KAT, with OMPL-style names; see ``docs/parameters.md``."""

    owner = "KAT"
    groups: ClassVar[dict[str, tuple[str, ...]]] = {
        "stage 1, lead path": (
            "holonomic_planner", "holonomic_space", "core_radius", "passage_probes", "probe_radius", "lead_domain",
            "lead_in", "lift_offset", "lift_tries", "lift_time", "holonomic_time", "simplify_time", "path_spacing",
        ),
        "stages 2 to 4, passages": (
            "narrow_offset", "narrow_count", "cluster_gap", "margin_samples", "margin_refine", "delta",
            "margin_rotation", "tilt_weight", "escape_directions", "mu_nar", "sigma_nar",
        ),
        "stage 5, local paths": (
            "speed_min", "speed_start", "speed_step", "speed_max", "hold", "release_margin", "rollout_time",
            "exit_clearance", "exit_level", "speed_candidates", "speed_fast", "tracking_allowance",
            "control_headroom", "w_v", "w_omega", "w_r", "epsilon",
        ),
        "stage 6, flight": (
            "connection_time", "max_speed", "thrust_fraction", "max_tilt_deg", "yaw_rate", "aim_rounds", "hold_time",
            "goal_hover",
        ),
        "checking and integration": (
            "safety_margin", "resolution", "body_radius", "length_scale", "integration_step", "max_control_period",
            "seed",
        ),
    }  # fmt: skip
    """The options by the part of KAT they tune (names stay flat, as OMPL's ``setParam`` wants them)."""
    holonomic_planner: str = option("whitelist_rrt", "geometric planner of stage 1", choices=tuple(GEOMETRIC_PLANNERS))
    holonomic_space: str = option(
        "auto",
        "stage 1 in SE(3) directly (se3, the paper) or a lead path lifted to SE(3) (lifted; auto is lifted)",
        choices=("auto", "se3", "lifted"),
    )
    core_radius: float = option(
        0.05, "radius of the robot's core sphere for the lead path [m, x length_scale]", 0.0, None, low_open=True
    )
    passage_probes: int = option(
        64,
        "points probed for an opening where the lead-path tree runs into an obstacle, per blocked extension "
        "(WhitelistRRT with a point_clearance; 0: uniform samples only)",
        0,
        10000,
    )
    probe_radius: float = option(
        2.0,
        "radius of the disc of those probes on the obstacle's surface [m, x length_scale]",
        0.0,
        None,
        low_open=True,
    )
    lead_domain: float = option(
        0.5,
        "with a plain isValid (no point_clearance), the lead path's white-listed RRT restricts uniform samples "
        "to this radius around a node whose extension failed (dynamic-domain RRT) [m, x length_scale]; 0: off",
        0.0,
        None,
    )
    lead_in: float = option(
        0.8,
        "path length over which a lifted attitude is blended in and out [m, x length_scale]",
        0.0,
        None,
        low_open=True,
    )
    lift_offset: float = option(0.12, "largest lateral offset of a lifted blocked run [m, x length_scale]", 0.0, None)
    lift_tries: int = option(20000, "attitude samples per blocked run of the lead path", 1, 10**7)
    holonomic_time: float = option(
        20.0,
        "time limit of one holonomic planning attempt [s]; a lead-path search that runs out is continued by the "
        "next attempt",
        0.0,
        None,
        low_open=True,
    )
    lift_time: float = option(
        2.0,
        "time limit of one lift of a lead path to SE(3) [s]; past it the attempt flies a level route instead",
        0.0,
        None,
        low_open=True,
    )
    simplify_time: float = option(0.3, "time for OMPL's path simplifier per path [s]", 0.0, None)
    path_spacing: float = option(0.02, "spacing of the densified holonomic path [m]", 0.0, 1.0, low_open=True)
    narrow_offset: float = option(
        0.25, "offset of the 4-connected neighbours of a path point [m, x length_scale]", 0.0, None, low_open=True
    )
    narrow_count: int = option(4, "colliding neighbours that make a narrow point (paper: 4)", 1, 4)
    cluster_gap: float = option(
        0.5, "path length between narrow points that starts a new passage [m, x length_scale]", 0.0, None, low_open=True
    )
    margin_samples: int = option(400, "configurations sampled per passage for the maximum margin", 1, 100000)
    margin_refine: int = option(
        200, "samples of the local search refining the maximum margin (with a clearance query; 0: none)", 0, 100000
    )
    delta: float = option(
        0.12,
        "radius of the maximum-margin sampling disc, the paper's delta [m, x length_scale]",
        0.0,
        None,
        low_open=True,
    )
    margin_rotation: float = option(0.25, "largest attitude perturbation of a margin sample [rad]", 0.0, math.pi)
    tilt_weight: float = option(
        0.05, "margin penalty per radian of tilt, to prefer upright poses [m/rad, x length_scale]", 0.0, None
    )
    escape_directions: int = option(2000, "directions sampled on the sphere for the escape velocity", 1, 100000)
    mu_nar: float = option(
        0.3,
        "mean translation of an escape-direction test, the paper's mu_nar [m, x length_scale]",
        0.0,
        None,
        low_open=True,
    )
    sigma_nar: float = option(0.1, "standard deviation of that translation, sigma_nar [m, x length_scale]", 0.0, None)
    speed_min: float = option(0.5, "first escape speed tried [m/s]", 0.0, None, low_open=True)
    speed_start: float = option(
        2.0,
        "escape speeds from here up are tried first, then the slower ones down to speed_min [m/s]",
        0.0,
        None,
    )
    speed_step: float = option(0.25, "escape speed increment [m/s]", 0.0, None, low_open=True)
    speed_max: float = option(10.0, "largest escape speed tried [m/s]", 0.0, None, low_open=True)
    hold: bool = option(True, "hold the narrow attitude until the hover attitude is free (false: the paper)")
    release_margin: float = option(0.1, "look-ahead of the hold release test [m, x length_scale]", 0.0, None)
    rollout_time: float = option(
        4.0, "longest forward or backward rollout until near-holonomic [s]", 0.0, None, low_open=True
    )
    exit_clearance: float = option(
        0.15, "clearance from the obstacles where a local path may end, with S_holo* [m, x length_scale]", 0.0, None
    )
    exit_level: float = option(
        0.15,
        "attitude part of the S_holo* measure below which a local path ends at speed, once exit_clearance clear "
        "(0: brake into S_holo*, the paper)",
        0.0,
        None,
    )
    speed_candidates: int = option(
        4,
        "working escape speeds compared per passage; of those with at least half the largest room, the quickest "
        "sequence to fly is kept",
        1,
        1000,
    )
    speed_fast: float = option(
        5.0,
        "also compare speed_candidates escape speeds from here up in the flight at speed; when it fails, the "
        "sequence of the slower ones is flown [m/s] (0: none)",
        0.0,
        None,
    )
    safety_margin: float = option(
        0.02, "clearance every exact path keeps from the obstacles in continuous time [m]", 0.0, 1.0
    )
    tracking_allowance: float = option(
        0.005, "clearance the local paths keep beyond safety_margin, for the flight's tracking error [m]", 0.0, 1.0
    )
    control_headroom: float = option(
        0.15,
        "share of each rotor's thrust range the flight's controllers leave free at both bounds, for feedback "
        "on the vehicle",
        0.0,
        0.2,
    )
    connection_time: float = option(
        3.0,
        "time limit of one route search (RRTConnect on level poses; in SE(3) when the lift fails) in the first "
        "attempt, doubled in each later one up to 8 times [s]",
        0.0,
        None,
        low_open=True,
    )
    max_speed: float = option(8.0, "largest reference speed of the connections [m/s]", 0.0, None, low_open=True)
    thrust_fraction: float = option(
        0.6, "largest reference thrust of the connections, as a fraction of 4 f_max", 0.0, 1.0, low_open=True
    )
    max_tilt_deg: float = option(45.0, "largest reference tilt of the connections [deg]", 0.0, 89.0, low_open=True)
    yaw_rate: float = option(4.0, "largest reference yaw rate of the connections [rad/s]", 0.0, None, low_open=True)
    aim_rounds: int = option(
        3,
        "flights in the model that move a connection's end by what the tracked flight misses a local path's "
        "first state by (0: none)",
        0,
        10,
    )
    hold_time: float = option(5.0, "longest hold at the goal until the goal test holds [s]", 0.0, None, low_open=True)
    goal_hover: float = option(
        0.25, "S_holo* measure below which the flight counts as hovering at the goal", 0.0, None, low_open=True
    )
    resolution: float = option(
        0.02, "largest distance between checked poses along geometric motions [m]", 0.0, 1.0, low_open=True
    )
    body_radius: float = option(
        0.0, "radius of a sphere containing the robot [m]; 0: the validity checker's robot, else 0.5", 0.0, None
    )
    length_scale: float = option(
        0.0,
        "factor on the robot-size lengths (SCALED_LENGTHS); 0: body radius / 0.359 m, or 1 when the robot is unknown",
        0.0,
        100.0,
    )
    integration_step: float = option(0.0, "RK4 step [s]; 0: the propagator's", 0.0, 1.0)
    max_control_period: float = option(
        0.05,
        "longest zero-order hold KAT accepts; each control lasts one propagation step [s]",
        0.0,
        1.0,
        low_open=True,
    )
    w_v: float = option(NearHoverSet.w_v, "S_holo* weight of |v| [s/m]", 0.0, None)
    w_omega: float = option(NearHoverSet.w_omega, "S_holo* weight of |omega| [s/rad]", 0.0, None)
    w_r: float = option(NearHoverSet.w_r, "S_holo* weight of |r - r0|", 0.0, None)
    epsilon: float = option(NearHoverSet.epsilon, "S_holo* threshold", 0.0, None, low_open=True)
    seed: int = option(-1, "seed of KAT's own generator; -1: drawn from OMPL's RNG", -1, 2**31 - 1)

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.speed_max < self.speed_min:
            raise KATError(f"KAT.speed_max: got {self.speed_max}, must be >= speed_min ({self.speed_min})")

    def scaled(self, scale: float) -> KATOptions:
        """The options with every length of :data:`SCALED_LENGTHS` multiplied by ``scale`` (the rest as they are)."""
        if scale == 1.0:
            return self
        return dataclasses.replace(self, **{name: scale * getattr(self, name) for name in SCALED_LENGTHS})


SCALED_LENGTHS = (
    "core_radius",
    "probe_radius",
    "lead_domain",
    "lead_in",
    "lift_offset",
    "narrow_offset",
    "cluster_gap",
    "delta",
    "tilt_weight",
    "mu_nar",
    "sigma_nar",
    "release_margin",
    "exit_clearance",
)
"""The options that are lengths of the robot's size [m]: their defaults fit the default robot (a
0.50 x 0.50 x 0.12 m box, body radius :data:`REFERENCE_BODY_RADIUS`), and KAT multiplies them by
``length_scale`` (by default the planning robot's body radius over the reference), so a small quadrotor
in a small scene gets small probes, discs and clearances. The safety margin and the resolutions are not
scaled: they are the user's tolerances, not the robot's size."""

REFERENCE_BODY_RADIUS = math.sqrt(0.25**2 + 0.25**2 + 0.06**2)
"""Body radius [m] of the robot the length defaults are tuned for (a 0.50 x 0.50 x 0.12 m box), 0.359 m."""


@dataclasses.dataclass
class KATReport:
    """What the last ``solve`` did: stage times [s], passages, escape speeds, path figures.

    ``consistency_error`` is the largest propagation mismatch :func:`~kat_ompl.toolkit.verify.check_path`
    found on the returned path. ``min_clearance`` [m] is the smallest clearance measured along it
    (states and certification sub-states), ``certified_clearance`` [m] the proven lower bound of its
    continuous clearance (``>= safety_margin``; 0 when ``certified`` is false, i.e. the validity
    checker gives no clearance), ``window_clearances`` [m] the smallest clearance along each local
    path. ``path_duration`` [s] is the flight time, ``lower_bound`` [s] the point-mass bound of
    :func:`~kat_ompl.dynamics.limits.point_mass_time` for the same start, goal and thrust. Without
    certification, ``checked_spacing`` [m] is the body travel between the states found valid along
    every motion, bounded for a body of radius ``body_radius`` [m], whose source ``body_radius_from``
    names ("option", "checker", or "default": nobody gave the robot's size);
    :meth:`clearance_statement` says in one sentence what was proven.
    """

    solved: bool = False
    attempts: int = 0
    stage_times: dict[str, float] = dataclasses.field(default_factory=dict)
    passages: int = 0
    escape_speeds: list[float] = dataclasses.field(default_factory=list)
    passage_times: list[float] = dataclasses.field(default_factory=list)
    holonomic_nodes: int = 0
    path_duration: float = 0.0
    max_speed: float = 0.0
    max_tilt_deg: float = 0.0
    consistency_error: float = 0.0
    safety_margin: float = 0.0
    certified: bool = False
    min_clearance: float = 0.0
    min_clearance_time: float = 0.0
    certified_clearance: float = 0.0
    window_clearances: list[float] = dataclasses.field(default_factory=list)
    lower_bound: float = 0.0
    checked_spacing: float = 0.0
    body_radius: float = 0.0
    body_radius_from: str = ""
    failure: str = ""

    def clearance_statement(self) -> str:
        """What the check of the returned path proved about its clearance, in one sentence."""
        if self.certified:
            return (
                f"smallest {1000 * self.min_clearance:.1f} mm at t = {self.min_clearance_time:.2f} s, certified "
                f">= {1000 * self.certified_clearance:.1f} mm in continuous time "
                f"(safety margin {1000 * self.safety_margin:.0f} mm)"
            )
        radius = f"a body radius of {self.body_radius:g} m"
        if self.body_radius_from == "default":
            radius += " (KAT's default: the robot's size was not given, set body_radius)"
        return (
            "not certified: the validity checker answers only yes or no, so no margin is proven; isValid held "
            f"at states at most {1000 * self.checked_spacing:g} mm of body travel apart along every motion, "
            f"for {radius}"
        )

    @property
    def duration_ratio(self) -> float:
        """Flight duration over the point-mass lower bound (``inf`` when the bound is 0)."""
        return self.path_duration / self.lower_bound if self.lower_bound > 0 else math.inf

    def as_dict(self) -> dict[str, Any]:
        """Flat record for logs and benchmark tables."""
        out = dataclasses.asdict(self)
        out.pop("stage_times")
        for k, v in self.stage_times.items():
            out[f"time_{k}"] = v
        out["escape_speeds"] = ";".join(f"{v:.2f}" for v in self.escape_speeds)
        out["passage_times"] = ";".join(f"{v:.3f}" for v in self.passage_times)
        out["window_clearances"] = ";".join(f"{v:.4f}" for v in self.window_clearances)
        out["duration_ratio"] = self.duration_ratio
        return out


def _capped(ptc: ob.PlannerTerminationCondition, seconds: float) -> ob.PlannerTerminationCondition:
    """``ptc`` or ``seconds`` from now, whichever comes first."""
    deadline = time.monotonic() + seconds
    return ob.plannerOrTerminationCondition(ptc, ob.PlannerTerminationCondition(lambda: time.monotonic() > deadline))


PLANNING_FALLBACK_RESOLUTION = 0.005
"""Body travel [m] between validity checks along the planner's own motions when the checker gives no
clearance; the final :func:`~kat_ompl.toolkit.verify.check_path` checks at 1 mm."""

REFERENCE_ALLOWANCE = 0.03
"""Clearance [m] beyond the safety margin that the connections' references keep where a clearance
query exists: the flight tracks them to centimetres (``FlightLimits.reference_clearance``)."""


def escape_speeds(low: float, start: float, high: float, step: float) -> np.ndarray:
    """The escape speeds in the order stage 5 tries them [m/s]: ``start`` and up, then down from it to ``low``.

    The speeds are the grid ``low, low + step, ..., high``. The paper takes the smallest speed that
    works; the speed a window is crossed at is also the speed the flight slows to around it, so
    brisk speeds are tried first, and a passage that only a slow crossing fits still finds one.
    """
    grid = np.arange(low, high + 1e-9, step)
    return np.concatenate([grid[grid >= start - 1e-9], grid[grid < start - 1e-9][::-1]])


class _Failed(Exception):
    """One attempt failed at a stage (the message says which)."""


class _LiftFailed(_Failed):
    """The lead path could not be lifted to SE(3) (in ``lift_time``)."""


class KAT(ob.Planner):
    """The KAT planner for quadrotor control problems on ``SE(3) x R^3 x R^3``.

    Parameters
    ----------
    si : ompl.control.SpaceInformation
        Built on the package's spaces (``kat_ompl.dynamics.spaces``).
    options : KATOptions, optional
    model : QuadrotorModel, optional
        The quadrotor; by default the model of the package's propagator set on ``si``.
    gains : ControllerGains, optional
        Gains of ``C_f``, ``C_b`` and the tracking controller.
    point_clearance : callable, optional
        ``point_clearance(x, y, z) -> float``: distance [m] from a point to the
        obstacles, for the lifted holonomic stage; by default the validity
        checker's ``point_clearance`` method when it has one (the package's
        ``SceneValidityChecker`` does).
    **overrides
        Options by name, e.g. ``KAT(si, speed_step=0.5)``.
    """

    def __init__(
        self,
        si: oc.SpaceInformation,
        options: KATOptions | None = None,
        model: QuadrotorModel | None = None,
        gains: ControllerGains | None = None,
        point_clearance: PointClearance | None = None,
        **overrides: Any,
    ) -> None:
        ob.Planner.__init__(self, si, "KAT")
        self._csi = si
        self.options = (options or KATOptions()).replace(**overrides)
        self._model = model
        self._gains = gains or ControllerGains()
        self._point_clearance = point_clearance
        self._ompl_rng = ou.RNG()
        self.report = KATReport()
        self.local_paths: list[LocalPath] = []
        self.holonomic_path: np.ndarray | None = None

    # nanobind types take a single base: the option methods are assigned, not inherited
    setParam = ConfigurablePlanner.setParam
    getParam = ConfigurablePlanner.getParam
    settings = ConfigurablePlanner.settings

    def clear(self) -> None:
        """Forget the last solution's by-products (OMPL's lifecycle)."""
        ob.Planner.clear(self)
        self.report = KATReport()
        self.local_paths = []
        self.holonomic_path = None

    def setup(self) -> None:
        """OMPL's setup; then log, once, which mode KAT plans in and why (:meth:`mode`)."""
        ob.Planner.setup(self)
        ou.OMPL_INFORM(f"KAT: {self.mode()}")

    def mode(self) -> str:
        """How KAT plans on this problem, and why: stage 1, the clearance certification and the length scale."""
        checker = self._csi.getStateValidityChecker()
        o = self.options
        if o.holonomic_space == "se3":
            lead = "stage 1 in SE(3) (holonomic_space = se3)"
        elif self.point_clearance() is not None:
            source = "given to KAT" if self._point_clearance is not None else "of the validity checker"
            core = o.core_radius * self.length_scale()
            lead = f"stage 1: lead path where a {core:.3g} m core sphere fits, from point_clearance ({source})"
        else:
            lead = (
                "stage 1: lead path where the robot fits in one of a few attitudes, by isValid alone (no "
                "point_clearance: KAT(si, point_clearance=f) is faster)"
            )
        offers = capabilities(checker)
        if offers.clearance:
            check = f"clearance from the checker's clearance(): margin {o.safety_margin:g} m certified"
        else:
            check = (
                f"no clearance() on the checker: motions checked every {1000 * PLANNING_FALLBACK_RESOLUTION:g} mm, "
                "clearance not certified"
            )
        known = o.body_radius > 0 or offers.body_radius is not None
        size = f"body radius {self.body_radius():.3g} m" if known else "body radius unknown: set body_radius"
        return f"{lead}; {check}; length scale {self.length_scale():.3g}, {size}"

    def model(self) -> QuadrotorModel:
        """The quadrotor model used (explicit, else the attached propagator's)."""
        if self._model is not None:
            return self._model
        prop = propagator_of(self._csi)
        if prop is None:
            raise KATError(
                "KAT: no quadrotor model: pass model=... or set a kat_ompl QuadrotorPropagator "
                "on the SpaceInformation with kat_ompl.dynamics.propagator.attach"
            )
        return prop.model

    def point_clearance(self) -> PointClearance | None:
        """The workspace query of the lifted holonomic stage, if any."""
        if self._point_clearance is not None:
            return self._point_clearance
        return capabilities(self._csi.getStateValidityChecker()).point_clearance

    @property
    def gains(self) -> ControllerGains:
        """Gains of ``C_f``, ``C_b`` and the tracking controller."""
        return self._gains

    def control_space_information(self) -> oc.SpaceInformation:
        """The control SpaceInformation KAT was built on (``getSpaceInformation`` returns the base class)."""
        return self._csi

    def body_radius(self) -> float:
        """Radius of a sphere around the centre holding the robot [m]: the option, else the checker's robot."""
        if self.options.body_radius > 0:
            return self.options.body_radius
        return capabilities(self._csi.getStateValidityChecker()).radius()

    def _radius_from(self) -> str:
        """Where :meth:`body_radius` comes from: "option", "checker" or "default"."""
        if self.options.body_radius > 0:
            return "option"
        return "checker" if capabilities(self._csi.getStateValidityChecker()).body_radius is not None else "default"

    def length_scale(self) -> float:
        """Factor on the lengths of :data:`SCALED_LENGTHS`: the option, else the body radius over the reference.

        1 when neither the option nor the validity checker gives the robot's size (a plain ``isValid``).
        """
        if self.options.length_scale > 0:
            return self.options.length_scale
        if self.options.body_radius <= 0 and capabilities(self._csi.getStateValidityChecker()).body_radius is None:
            return 1.0
        scale = self.body_radius() / REFERENCE_BODY_RADIUS
        return 1.0 if math.isclose(scale, 1.0, rel_tol=1e-9) else scale

    def integration_step(self) -> float:
        """RK4 step used to fly the model [s]: the option, else the attached propagator's."""
        if self.options.integration_step > 0:
            return self.options.integration_step
        prop = propagator_of(self._csi)
        return prop.step if prop is not None else DEFAULT_INTEGRATION_STEP

    # ------------------------------------------------------------------ solve
    def solve(self, ptc: ob.PlannerTerminationCondition) -> ob.PlannerStatus:
        """Run Algorithm 1 until a verified path is found or ``ptc`` fires.

        The objects that exist when it starts (the scene, its obstacles and collision structures)
        are frozen out of Python's cyclic garbage collector until it returns (``gc.freeze``, then
        ``gc.unfreeze``): with 10^5 obstacles one full collection takes about 0.25 s, longer than
        the 0.2 s by which a deadline may be overrun.
        """
        gc.freeze()
        try:
            with contextlib.ExitStack() as polls:
                return self._solve(ptc, polls)
        finally:
            gc.unfreeze()

    def _solve(self, ptc: ob.PlannerTerminationCondition, polls: contextlib.ExitStack) -> ob.PlannerStatus:
        """:meth:`solve`; long queries poll ``ptc`` inside too, until ``polls`` closes (:meth:`ProblemView.polling`)."""
        t_start = time.perf_counter()
        self.checkValidity()
        self.report = KATReport()
        try:
            model = self.model()
        except KATError as exc:
            ou.OMPL_ERROR(str(exc))
            return ob.PlannerStatus(ob.PlannerStatus.ABORT)
        st = self.getPlannerInputStates().nextStart()
        if not st:
            ou.OMPL_ERROR("KAT: no valid start state")
            return ob.PlannerStatus(ob.PlannerStatus.INVALID_START)
        start = state_to_array(st)
        goal = self.getProblemDefinition().getGoal()
        if not hasattr(goal, "getState"):
            ou.OMPL_ERROR("KAT: the goal must be a GoalState (a hover state)")
            return ob.PlannerStatus(ob.PlannerStatus.UNRECOGNIZED_GOAL_TYPE)
        goal_state = goal.getState()
        goal_pose = pose_to_array(goal_state[0])
        o = self.options
        seed = o.seed if o.seed >= 0 else self._ompl_rng.uniformInt(0, 2**31 - 2)
        rng = np.random.default_rng(seed)
        view = ProblemView(self._csi, o.resolution, self.body_radius(), interrupt=lambda: bool(ptc()))
        polls.enter_context(view.polling())
        view.probe_clearance(start[:7])
        impassable = capabilities(self._csi.getStateValidityChecker()).impassable_windows
        blocked = [] if impassable is None else impassable(o.safety_margin)
        if blocked:
            self.report.failure = f"impassable window: {blocked[0]}"
            ou.OMPL_ERROR(f"KAT: {self.report.failure}")
            return ob.PlannerStatus(ob.PlannerStatus.INFEASIBLE)
        if view.has_clearance:
            for label, pose, status in (
                ("start", start[:7], ob.PlannerStatus.INVALID_START),
                ("goal", goal_pose, ob.PlannerStatus.INVALID_GOAL),
            ):
                c = view.clearance(pose)
                if c < o.safety_margin:
                    ou.OMPL_ERROR(
                        f"KAT.safety_margin: the {label} hover pose is {c:.4f} m from an obstacle, closer than "
                        f"the margin {o.safety_margin} m"
                    )
                    return ob.PlannerStatus(status)
        try:
            env = _Attempt(self, model, view, rng, start, goal, goal_state, goal_pose, ptc)
        except KATError as exc:
            ou.OMPL_ERROR(str(exc))
            return ob.PlannerStatus(ob.PlannerStatus.ABORT)
        closed = env.closed_end()
        if closed is not None:  # every attempt would fail the same way: say it once
            label, why = closed
            self.report.failure = why
            self.report.stage_times["total"] = time.perf_counter() - t_start
            ou.OMPL_ERROR(f"KAT: {why}")
            return ob.PlannerStatus(
                ob.PlannerStatus.INVALID_START if label == "start" else ob.PlannerStatus.INVALID_GOAL
            )
        path, check = None, None
        try:
            while not ptc() and path is None:
                self.report.attempts += 1
                try:
                    states, controls, durations = env.run()
                except _Failed as exc:
                    self.report.failure = str(exc)
                    ou.OMPL_INFORM(f"KAT: attempt {self.report.attempts} failed: {exc}")
                    continue
                t0 = time.perf_counter()
                env.current = "verify"
                candidate = self._path_control(states, controls, durations)
                check = check_path(
                    self._csi,
                    candidate,
                    start=st,
                    goal=goal,
                    near_hover=env.near_hover,
                    margin=o.safety_margin,
                    body_radius=view.body_radius,
                    should_stop=lambda: bool(ptc()),
                )
                env._timed("verify", t0)
                env.current = "the next attempt"
                if check.ok:
                    path = candidate
                    self.report.failure = ""
                else:
                    self.report.failure = f"path check: {check.reason}"
                    ou.OMPL_WARN(f"KAT: attempt {self.report.attempts}: the path failed its check: {check.reason}")
        except PlanningInterrupted:
            self.report.failure = f"the time ran out in {env.current}" + (
                f" (the attempt before failed: {self.report.failure})" if self.report.failure else ""
            )
        spent = self.report.stage_times
        total = time.perf_counter() - t_start
        spent["other"] = max(0.0, total - sum(spent.values()))  # setup, the path's OMPL copy, the report
        spent["total"] = total
        if path is None and not self.report.failure:
            self.report.failure = "the time ran out before the first attempt ended"
        if path is None or check is None:
            # a path that failed its check is never offered, not even as an approximate solution
            ou.OMPL_INFORM(f"KAT: no verified solution after {self.report.attempts} attempt(s)")
            return ob.PlannerStatus(ob.PlannerStatus.TIMEOUT)
        r = self.report
        r.consistency_error = check.max_error
        r.certified, r.safety_margin = check.certified, o.safety_margin
        r.min_clearance, r.min_clearance_time = check.min_clearance, check.min_clearance_time
        r.certified_clearance = check.certified_clearance
        r.checked_spacing, r.body_radius, r.body_radius_from = check.spacing, view.body_radius, self._radius_from()
        r.window_clearances = env.window_clearances(check.motion_clearances)
        r.lower_bound = point_mass_time(start[:3], goal_pose[:3], model)
        self._record_path(states, durations)
        self.getProblemDefinition().addSolutionPath(path, False, 0.0, self.getName())
        times = ", ".join(f"{k} {v:.2f}" for k, v in r.stage_times.items())
        ou.OMPL_INFORM(
            f"KAT: solved in {r.stage_times['total']:.2f} s ({times}), {r.passages} passage(s), escape speeds "
            f"{r.escape_speeds} m/s, flight {r.path_duration:.2f} s ({r.duration_ratio:.1f} x the point-mass bound), "
            f"clearance {r.clearance_statement()}"
        )
        return ob.PlannerStatus(ob.PlannerStatus.EXACT_SOLUTION)

    def _path_control(self, states: np.ndarray, controls: np.ndarray, durations: np.ndarray) -> oc.PathControl:
        si = self._csi
        path = oc.PathControl(si)
        st = si.allocState()
        array_to_state(states[0], st)
        path.append(st)
        c = si.allocControl()
        for k in range(len(controls)):
            for i in range(4):
                c[i] = float(controls[k, i])
            array_to_state(states[k + 1], st)
            path.append(st, c, float(durations[k]))
        return path

    def _record_path(self, states: np.ndarray, durations: np.ndarray) -> None:
        r = self.report
        r.solved = True
        r.path_duration = float(durations.sum())
        r.max_speed = float(np.linalg.norm(states[:, VELOCITY], axis=1).max())
        r.max_tilt_deg = float(max(math.degrees(tilt_angle(s[QUATERNION])) for s in states))


class _Attempt:
    """State shared by the stages of one solve call; ``run`` is one pass of Algorithm 1."""

    def __init__(
        self,
        planner: KAT,
        model: QuadrotorModel,
        view: ProblemView,
        rng: np.random.Generator,
        start: np.ndarray,
        goal: Any,
        goal_state: Any,
        goal_pose: np.ndarray,
        ptc: ob.PlannerTerminationCondition,
    ) -> None:
        o = planner.options.scaled(planner.length_scale())
        self.planner, self.o, self.model, self.view, self.rng = planner, o, model, view, rng
        self.start, self.goal, self.goal_state, self.goal_pose, self.ptc = start, goal, goal_state, goal_pose, ptc
        self.ctrl = GeometricController(headroom_model(model, o.control_headroom), planner.gains)
        self.near_hover = NearHoverSet(w_v=o.w_v, w_omega=o.w_omega, w_r=o.w_r, epsilon=o.epsilon)
        si = planner.control_space_information()
        bounds = si.getStateSpace().getSubspace(0).getBounds()
        self.low, self.high = list(bounds.low), list(bounds.high)
        self.period = si.getPropagationStepSize()
        if self.period > o.max_control_period:
            raise KATError(
                f"KAT: the propagation step size {self.period:.3g} s is longer than max_control_period "
                f"({o.max_control_period} s): too coarse for the quadrotor's feedback controllers; "
                "call si.setPropagationStepSize(0.02)"
            )
        self.step = planner.integration_step()
        self.lifted = o.holonomic_space in ("auto", "lifted")
        raw_clearance = planner.point_clearance()
        self.point_clearance = point_clearance = None if raw_clearance is None else view.polled(raw_clearance)
        self.open_point = (
            core_probe(point_clearance, o.core_radius)
            if point_clearance is not None
            else attitude_probe(view, yaw_of(start[QUATERNION]))
        )
        self.report = planner.report
        self.certifier = MotionCertifier(
            lambda s, u, d: integrate(model, s, u, d, self.step),
            view.state_clearance if view.has_clearance else None,
            view.state_valid,
            motion_bounds(model),
            body_radius=view.body_radius,
            margin=o.safety_margin,
            fallback_resolution=PLANNING_FALLBACK_RESOLUTION,
            pieces=lambda s, u, d, n: integrate_pieces(model, s, u, d, n, self.step),
        )
        # local paths keep a little more than the margin: the flight follows them with a small error
        self.local_certifier = self.certifier.with_margin(o.safety_margin + o.tracking_allowance)
        self.limits = FlightLimits(
            max_speed=o.max_speed,
            thrust_fraction=o.thrust_fraction,
            max_tilt=math.radians(o.max_tilt_deg),
            yaw_rate=o.yaw_rate,
            route_clearance=o.exit_clearance,
            reference_clearance=o.safety_margin + REFERENCE_ALLOWANCE,
        )
        self.local_starts: list[int] = []
        self.local_lengths: list[int] = []
        self.guide: np.ndarray | None = None
        """The route guide of the connections (:meth:`_guide`): the holonomic path, else the lead path."""
        self.lead_search: tuple[og.SimpleSetup, ob.Planner] | None = None
        """The lead-path problem and planner of an attempt whose search ran out of time (the next one goes on)."""
        self.current = "setup"
        """The stage running now (for the failure of an interrupted attempt)."""

    def window_clearances(self, motion_clearances: Vector) -> list[float]:
        """Smallest clearance along each local path of the last flight and the motions either side [m]."""
        return [
            float(min(motion_clearances[max(0, a - 1) : a + n + 1], default=math.inf))
            for a, n in zip(self.local_starts, self.local_lengths, strict=True)
        ]

    def _timed(self, name: str, t0: float) -> None:
        self.report.stage_times[name] = self.report.stage_times.get(name, 0.0) + time.perf_counter() - t0

    @contextlib.contextmanager
    def stage(self, name: str) -> Iterator[None]:
        """Time the block under ``name`` in the report's stage times, also when it is interrupted."""
        t0, self.current = time.perf_counter(), name
        try:
            yield
        finally:
            self._timed(name, t0)

    def closed_end(self) -> tuple[str, str] | None:
        """``("start" | "goal", reason)`` when the lead-path problem of stage 1 rejects its start or goal, else None.

        The full checker has accepted both poses; a point query that disagrees would make every
        attempt fail in the same way, so KAT says so once instead of retrying.
        """
        if not self.lifted:
            return None
        for label, p in (("start", self.start[:3]), ("goal", self.goal_pose[:3])):
            if not self.open_point(float(p[0]), float(p[1]), float(p[2])):
                where = ", ".join(f"{v:.3f}" for v in p)
                if self.point_clearance is not None:
                    c = self.point_clearance(float(p[0]), float(p[1]), float(p[2]))
                    why = (
                        f"point_clearance {c:.3f} m is not above core_radius {self.o.core_radius:.3g} m, while the "
                        "robot's hover pose there is valid (the checker's point and robot queries disagree)"
                    )
                else:
                    why = "the robot fits there in none of the probe attitudes"
                return label, f"stage 1: the {label} ({where}) is closed to the lead path: {why}"
        return None

    def run(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        try:
            dense = self._holonomic()
        except _LiftFailed as exc:
            # the lead path ran where the body does not fit (under a table, between shelves): a route on
            # level poses may still exist, and without passages the connection is the whole flight
            ou.OMPL_INFORM(f"KAT: {exc}; flying a level route instead")
            with self.stage("connection"):
                flight = self._fly([])
            if flight.failure:
                raise _Failed(f"{exc}; and the level route: {flight.failure}") from None
            self.planner.local_paths, self.report.passages, self.report.escape_speeds = [], 0, []
            self.local_starts, self.local_lengths, self.report.passage_times = [], [], []
            ro = flight.rollout
            return ro.states, ro.controls, ro.durations
        with self.stage("narrow"):
            o, view = self.o, self.view
            passages = cluster(dense, find_narrow_points(dense, view, o.narrow_offset, o.narrow_count), o.cluster_gap)
        self.report.passages = len(passages)
        ou.OMPL_INFORM(f"KAT: {len(passages)} narrow passage(s)")
        crossings = [self._crossing(i, passage) for i, passage in enumerate(passages)]
        # local paths that end at speed leave the connections less room between close passages (at 85
        # degrees the ballistic arc of the rolled hold leaves the two walls' local paths a few metres
        # apart with vertical speeds of opposite sign); the paper's ends, braked into S_holo*, can always
        # be joined by a slower connection, so they are the fallback within the same attempt, after local paths
        # that are flown into braked and left at speed
        levels: list[tuple[float | None, bool]] = [(None, False)]
        if o.exit_level > 0 and passages:
            levels = [(o.exit_level, False), (o.exit_level, True), *levels]
        for level, braked_entry in levels:
            found = [self._local_paths(i, c, level, braked_entry) for i, c in enumerate(crossings)]
            if o.speed_fast > 0 and level is not None and not braked_entry:
                # the quickest flight may cross at speeds the first candidates do not reach (a level window)
                fast = [self._local_paths(i, c, level, braked_entry, o.speed_fast) for i, c in enumerate(crossings)]
                locals_ = self._quickest([a + b for a, b in zip(found, fast, strict=True)])
                with self.stage("connection"):
                    flight = self._fly(locals_)
                if not flight.failure:
                    break
                # the slower sequence is another one when the flown one took a fast local path
                slower = any(lp is x for lp, f in zip(locals_, fast, strict=True) for x in f)
                if slower:
                    ou.OMPL_INFORM(f"KAT: {flight.failure} with the fast escape speeds; the slower ones")
            else:
                slower = True
            if slower:
                locals_ = self._quickest(found)
                with self.stage("connection"):
                    flight = self._fly(locals_)
                if not flight.failure:
                    break
            if level is not None:
                again = "braked into S_holo* at both ends" if braked_entry else "flown into braked"
                ou.OMPL_INFORM(f"KAT: {flight.failure} at speed; the local paths again, {again}")
        self.planner.local_paths = locals_
        self.report.escape_speeds = [lp.speed for lp in locals_]
        if flight.failure:
            raise _Failed(flight.failure)
        self.local_starts = flight.local_starts
        self.local_lengths = [len(lp.rollout.controls) for lp in locals_]
        self.report.passage_times = [
            (k0 + lp.narrow_index) * self.period for k0, lp in zip(flight.local_starts, locals_, strict=True)
        ]
        ro = flight.rollout
        return ro.states, ro.controls, ro.durations

    def _holonomic(self) -> np.ndarray:
        """Stage 1: the dense SE(3) holonomic path (lead path and lift, or directly in SE(3)).

        When the lift fails (the lead path runs where the body fits in no attitude near it), the path is
        planned directly in SE(3) with OMPL's RRTConnect (which finds routes through buildings in
        tenths of a second, and none through a narrow window) for the time of a route search
        (:meth:`_route_time`); when that fails too, :class:`_LiftFailed`.
        """
        try:
            return self._stage_one()
        except _LiftFailed as exc:
            ou.OMPL_INFORM(f"KAT: {exc}; planning in SE(3) instead")
            t0 = time.perf_counter()
            budget = self._route_time()
            dense, planner = self._in_se3(_capped(self.ptc, budget), GEOMETRIC_PLANNERS["rrtconnect"])
            if dense is None:
                raise _LiftFailed(f"{exc}; and no SE(3) route in {budget:g} s") from None
            return self._keep(dense, planner, t0)

    def _route_time(self) -> float:
        """The time of one route search [s]: ``connection_time``, doubled on each later attempt up to 8 times it
        (a route that takes RRTConnect longer is then found by a later attempt)."""
        return self.o.connection_time * 2.0 ** min(max(self.planner.report.attempts - 1, 0), 3)

    def _in_se3(self, ptc: ob.PlannerTerminationCondition, factory: PlannerFactory) -> tuple[np.ndarray | None, Any]:
        """A dense holonomic path planned directly in SE(3) (None when none is found), and the planner."""
        o, view = self.o, self.view
        with self.stage("holonomic"):
            ss = se3_setup(view, self.low, self.high, self.start[:7], self.goal_pose, self.goal.getThreshold())
            path, planner = solve_path(ss, factory, ptc, o.simplify_time, view.interrupt)
            return (None if path is None else densify(path, o.path_spacing)), planner

    def _keep(self, dense: np.ndarray, planner: Any, t0: float) -> np.ndarray:
        self.guide = self._guide(dense[:, :3], [yaw_of(q) for q in dense[:, QUATERNION]])
        self.report.holonomic_nodes = int(getattr(planner, "num_nodes", 0))
        self.planner.holonomic_path = dense
        ou.OMPL_INFORM(f"KAT: holonomic path of {len(dense)} poses in {time.perf_counter() - t0:.2f} s")
        return dense

    def _guide(self, points: np.ndarray, yaws: Sequence[float]) -> np.ndarray:
        """The route guide of the connections: ``(n, 4)`` of ``(x, y, z, yaw)``, the yaw unwrapped from the start's."""
        yaw = np.unwrap(np.asarray(yaws, dtype=float))
        yaw += 2 * math.pi * round((yaw_of(self.start[QUATERNION]) - yaw[0]) / (2 * math.pi))
        return np.column_stack([points, yaw])

    def _stage_one(self) -> np.ndarray:
        """Stage 1 as the mode says: the lead path and its lift, or directly in SE(3)."""
        o, view = self.o, self.view
        t0 = time.perf_counter()
        ptc = _capped(self.ptc, o.holonomic_time)
        tol = self.goal.getThreshold()
        if self.lifted:
            resolution = o.core_radius / 2
            with self.stage("lead"):
                ss, planner = self.lead_search or (
                    lead_setup(
                        self.open_point,
                        resolution=resolution,
                        low=self.low,
                        high=self.high,
                        start=self.start[:3],
                        goal=self.goal_pose[:3],
                        tolerance=tol,
                    ),
                    None,
                )
                factory = self._lead_planner(ss, resolution)
                lead, planner = solve_path(ss, factory, ptc, o.simplify_time, view.interrupt, planner)
            self.lead_search = (ss, planner) if lead is None else None
            if lead is None:
                raise _Failed("stage 1: no lead path found")
            self.guide = self._guide(lead[:, :3], [yaw_of(self.start[QUATERNION])] * len(lead))
            outer = view.interrupt
            deadline = time.monotonic() + o.lift_time
            view.interrupt = lambda: outer() or time.monotonic() > deadline
            with self.stage("lift"):
                try:
                    dense = lift(
                        view,
                        lead,
                        self.start[QUATERNION],
                        self.goal_pose[QUATERNION],
                        self.rng,
                        spacing=o.path_spacing,
                        lead_in=o.lead_in,
                        offset_radius=o.lift_offset,
                        tries=o.lift_tries,
                        point_clearance=self.point_clearance,
                        centring_radius=CENTRING_RADIUS * self.planner.length_scale(),
                    )
                except LiftFailed as exc:
                    raise _LiftFailed(str(exc)) from None
                except PlanningInterrupted:
                    if outer():
                        raise
                    raise _LiftFailed(
                        f"lift: no SE(3) path along the lead path in lift_time ({o.lift_time} s)"
                    ) from None
                finally:
                    view.interrupt = outer
            if dense is None:
                raise _LiftFailed("stage 1: the lead path could not be lifted to SE(3)")
        else:
            dense, planner = self._in_se3(ptc, GEOMETRIC_PLANNERS[o.holonomic_planner])
            if dense is None:
                raise _Failed("stage 1: no holonomic path found in SE(3)")
        return self._keep(dense, planner, t0)

    def _lead_planner(self, ss: og.SimpleSetup, resolution: float) -> PlannerFactory:
        """The lead path's planner: ``holonomic_planner``; the white-listed RRT sampling with a
        :class:`PassageSampler` when a point clearance is known and ``passage_probes`` > 0, or with a
        dynamic domain of ``lead_domain`` when the lead path is found by ``isValid`` alone
        (:func:`attitude_probe`)."""
        o, factory = self.o, GEOMETRIC_PLANNERS[self.o.holonomic_planner]
        if self.point_clearance is None:
            if o.holonomic_planner == "whitelist_rrt" and o.lead_domain > 0:
                return functools.partial(WhitelistRRT, dynamic_domain=o.lead_domain)
            return factory
        if o.passage_probes == 0:
            return factory
        sampler = PassageSampler(
            ss.getSpaceInformation().allocStateSampler(),
            self.point_clearance,
            core_radius=o.core_radius,
            resolution=resolution,
            radius=o.probe_radius,
            low=self.low,
            high=self.high,
            rng=self.rng,
            probes=o.passage_probes,
        )

        def make(si: ob.SpaceInformation) -> ob.Planner:
            planner = factory(si)
            if isinstance(planner, WhitelistRRT):
                planner.set_sampler(sampler)
            return planner

        return make

    def _crossing(self, i: int, passage: NarrowPassage) -> tuple[np.ndarray, list[np.ndarray]]:
        """Stages 3 and 4 for passage ``i``: the maximum-margin pose and the directions to cross it in."""
        o, view = self.o, self.view
        with self.stage("margin"):
            margin = max_margin_pose(
                view,
                passage,
                self.rng,
                samples=o.margin_samples,
                radius=o.delta,
                rotation=o.margin_rotation,
                tilt_weight=o.tilt_weight,
                refine=o.margin_refine,
                heading=yaw_of(self.start[QUATERNION]),
            )
        if margin is None:
            raise _Failed(f"passage {i + 1}: no valid maximum-margin sample")
        with self.stage("escape"):
            esc = escape_direction(
                view,
                margin.pose,
                passage.tangent,
                self.rng,
                directions=o.escape_directions,
                mu=o.mu_nar,
                sigma=o.sigma_nar,
            )
        directions = [esc.direction]
        if esc.direction @ passage.tangent < math.cos(math.radians(2.0)):
            directions.append(passage.tangent)  # the holonomic path's own direction as the fallback
        ou.OMPL_DEBUG(
            f"KAT: passage {i + 1}: length {passage.length:.2f} m, margin tilt "
            f"{math.degrees(tilt_angle(margin.pose[QUATERNION])):.1f} deg, clearance {margin.clearance:.3f} m, "
            f"escape direction {np.round(esc.direction, 3).tolist()} ({esc.kept}/{esc.sampled} kept)"
        )
        return margin.pose, directions

    def _local_paths(
        self,
        i: int,
        crossing: tuple[np.ndarray, list[np.ndarray]],
        exit_level: float | None,
        braked_entry: bool,
        fast: float = 0.0,
    ) -> list[LocalPath]:
        """Stage 5 for passage ``i``: local paths through its maximum-margin pose, ending as ``exit_level`` and
        ``braked_entry`` say (the first ``speed_candidates`` that work; with ``fast`` [m/s] > 0, from that
        escape speed up)."""
        o, view = self.o, self.view
        pose, directions = crossing
        with self.stage("dual"):
            found = local_paths(
                view,
                self.ctrl,
                self.near_hover,
                self.local_certifier,
                pose,
                directions,
                escape_speeds(o.speed_min, fast or o.speed_start, o.speed_max, o.speed_step),
                hold=o.hold,
                release_margin=o.release_margin,
                control_period=self.period,
                step=self.step,
                max_time=o.rollout_time,
                exit_clearance=o.exit_clearance,
                candidates=o.speed_candidates,
                should_stop=lambda: bool(self.ptc()),
                exit_level=exit_level,
                braked_entry=braked_entry,
            )
        if not found:
            keeps = f"keeps the {o.safety_margin} m margin" if view.has_clearance else "is collision-free"
            raise _Failed(f"passage {i + 1}: no escape speed up to {o.speed_max} m/s {keeps}")
        return found

    def _quickest(self, found: list[list[LocalPath]]) -> list[LocalPath]:
        """One local path per passage: the sequence that makes the flight quickest (dynamic programming).

        Per passage only the local paths that leave at least half its largest room beyond the margin
        compete. A sequence costs first the number of its connections with no direct reference that
        stays in the free space (:func:`~kat_ompl.stages.connection.direct_time`; they are routed or
        fail), then the durations of its local paths and of the direct references from the start hover
        into the first, between them and out of the last to the goal hover, then the clearances (larger
        first).
        """
        margin, model, limits, view, period = self.certifier.margin, self.model, self.limits, self.view, self.period
        zero = np.zeros(4)
        yaw = yaw_of(self.start[QUATERNION])
        start = boundary(model, self.start, [model.hover_thrust] * 4, yaw)
        goal = (np.array([*self.goal_pose[:3], yaw_of(self.goal_pose[QUATERNION])]), zero, zero, zero)

        def leg(a: Boundary, b: Boundary) -> np.ndarray:
            t = direct_time(view, a, b, model, limits, period)
            return np.array([1.0, 0.0, 0.0]) if t == math.inf else np.array([0.0, t, 0.0])

        def roomy(paths: list[LocalPath]) -> list[LocalPath]:
            widest = max(lp.clearance for lp in paths)
            return [lp for lp in paths if lp.clearance - margin >= 0.5 * (widest - margin)]

        with self.stage("connection"):
            chosen = cheapest_sequence(
                [roomy(paths) for paths in found],
                start,
                goal,
                entry=lambda lp: local_boundary(model, lp.rollout, 0, yaw),
                exit=lambda lp: local_boundary(model, lp.rollout, -1, yaw),
                own=lambda lp: np.array([0.0, float(lp.rollout.durations.sum()), -lp.clearance]),
                leg=leg,
            )
        for i, lp in enumerate(chosen):
            ou.OMPL_INFORM(
                f"KAT: passage {i + 1}: escape speed {lp.speed:.2f} m/s, clearance "
                f"{1000 * lp.clearance:.1f} mm, after {lp.tries} tries"
            )
        return chosen

    def _fly(self, locals_: list[LocalPath]) -> Flight:
        """Stage 6: one forward flight from the start through the local paths to the goal."""
        o, model = self.o, self.model
        pieces = [Piece(entry=local_boundary(model, lp.rollout, 0, 0.0), local=lp.rollout) for lp in locals_]
        goal_yaw = yaw_of(self.goal_pose[QUATERNION])
        zero = np.zeros(4)
        pieces.append(Piece(entry=(np.array([*self.goal_pose[:3], goal_yaw]), zero, zero, zero), local=None))
        dist_tol = 0.5 * self.goal.getThreshold()
        si = self.planner.control_space_information()
        scratch = si.allocState()

        def at_goal(s: Any) -> bool:
            array_to_state(s, scratch)
            return si.distance(scratch, self.goal_state) < dist_tol and self.near_hover.measure(s) < o.goal_hover

        return fly_path(
            self.view,
            model,
            self.ctrl,
            self.certifier,
            self.start,
            pieces,
            goal_yaw=goal_yaw,
            arrived=at_goal,
            limits=self.limits,
            period=self.period,
            step=self.step,
            hold_time=o.hold_time,
            low=self.low,
            high=self.high,
            ptc=self.ptc,
            simplify_time=o.simplify_time,
            route_time=self._route_time(),
            aim_rounds=o.aim_rounds,
            guide=self.guide,
        )
