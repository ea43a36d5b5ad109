"""Stage 3: the maximum-margin configuration of each narrow passage.

Configurations are sampled uniformly in a disc of radius ``radius`` in the
plane through the cluster centre perpendicular to the holonomic path, each
with the centre's attitude turned by a random rotation of at most
``rotation`` rad. The paper writes the objective as an argmin of summed
squared distances to colliding samples; what is meant is the pose farthest
from the obstacles. Where the validity checker gives a clearance (the
package's FCL checker does) that real distance is maximized; otherwise the
clearance is estimated from collision tests only, as the distance to the
nearest colliding sample. The best sample is then refined by a local search
in shrinking neighbourhoods, on the clearance or, with a yes/no checker, on
the room that validity tests find around the pose (:func:`probe_margin`).
The attitude is also sampled around the centre's attitude turned upside
down (180° about ``b1``): for a robot whose collision body has that symmetry
both are equally valid, and a small penalty ``tilt_weight`` per radian of
tilt picks the one a quadrotor can reach.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable

import numpy as np

from ..dynamics.rotations import FLIP_B1, quat_mul, quat_to_matrix, rotvec_quat, tilt_angle, yaw_of
from ..toolkit.paths import perpendicular_basis
from ..toolkit.view import ProblemView
from .narrow_points import NarrowPassage

__all__ = ["MarginResult", "max_margin_pose", "probe_margin"]

Measure = Callable[[np.ndarray, float], float]
"""``measure(pose, above) -> float``: the clearance or room [m] of a pose, where only a value above
``above`` [m] matters (a pose that has no more may be answered 0 after fewer checks)."""


@dataclasses.dataclass(frozen=True)
class MarginResult:
    """The chosen pose, its (real or estimated) clearance [m], and the sample counts."""

    pose: np.ndarray
    clearance: float
    valid_samples: int
    samples: int


def max_margin_pose(
    view: ProblemView,
    passage: NarrowPassage,
    rng: np.random.Generator,
    *,
    samples: int,
    radius: float,
    rotation: float,
    tilt_weight: float,
    refine: int = 0,
    heading: float | None = None,
) -> MarginResult | None:
    """Sample around a passage's centre and return the valid pose with the largest margin (None if none is valid).

    With ``heading`` [rad], the chosen pose is turned about its own ``b3`` by a quarter or half
    turn when the robot occupies the same space that way (its validity and clearance unchanged:
    a box is symmetric under a half turn, a square one under a quarter turn) and its heading then
    lies nearer ``heading``; the flight then has less yaw to turn. ``refine`` more samples then
    climb the clearance from the best one (:func:`_refine`), or with a yes/no checker the room
    :func:`probe_margin` measures.
    """
    n1, n2 = perpendicular_basis(passage.tangent)
    centre = passage.centre
    bases = (centre[3:], quat_mul(centre[3:], FLIP_B1))
    poses, valid = [], []
    for k in range(samples):
        r, phi = radius * math.sqrt(rng.uniform()), rng.uniform(0, 2 * math.pi)
        pos = centre[:3] + r * (math.cos(phi) * n1 + math.sin(phi) * n2)
        axis = rng.normal(size=3)
        turn = rotation * rng.uniform() ** (1 / 3) * axis / np.linalg.norm(axis)
        q = quat_mul(rotvec_quat(turn), bases[k % 2])
        pose = np.concatenate([pos, q / np.linalg.norm(q)])
        poses.append(pose)
        valid.append(view.pose_valid(pose))
    poses_arr, ok = np.array(poses), np.array(valid)
    if not ok.any():
        return None
    free, hit = poses_arr[ok], poses_arr[~ok]
    if view.has_clearance:
        margin = np.array([view.clearance(p) for p in free])
    elif len(hit):
        dots = np.clip(np.abs(free[:, 3:] @ hit[:, 3:].T), 0.0, 1.0)
        dist = np.linalg.norm(free[:, None, :3] - hit[None, :, :3], axis=2) + 2 * np.arccos(dots) * view.body_radius
        margin = dist.min(axis=1)
    else:
        margin = np.full(len(free), radius)
    score = margin - tilt_weight * np.array([tilt_angle(p[3:]) for p in free])
    best = int(np.argmax(score))
    pose, clearance = free[best], float(margin[best])
    if refine > 0:
        measure: Measure
        if view.has_clearance:

            def measure(p: np.ndarray, above: float) -> float:
                return view.clearance(p)

        else:
            # a yes/no checker: the estimate above only ranks; probe the best few for their real room
            def measure(p: np.ndarray, above: float) -> float:
                return probe_margin(view, p, n1, n2, radius, max(above, 0.0))

            pose, clearance, top = free[0], 0.0, -math.inf
            for i in np.argsort(-score)[:PROBED]:
                penalty = tilt_weight * tilt_angle(free[i][3:])
                room = measure(free[i], top + penalty)
                if room - penalty > top:
                    pose, clearance, top = free[i], room, room - penalty
        pose, clearance = _refine(view, measure, pose, clearance, rng, n1, n2, refine, radius, rotation, tilt_weight)
    if heading is not None:
        pose = _nearest_symmetric_heading(view, pose, clearance, heading)
    return MarginResult(pose=pose, clearance=clearance, valid_samples=int(ok.sum()), samples=samples + refine)


PROBED = 8
"""Samples whose room :func:`probe_margin` measures, with a yes/no checker, before the refinement."""
PROBE_DIRECTIONS = 8
"""Directions in the passage's plane along which :func:`probe_margin` moves the pose."""
PROBE_STEPS = 7
"""Bisection steps of :func:`probe_margin` (``radius / 2**7``: about 1 mm for the default disc)."""


def probe_margin(
    view: ProblemView, pose: np.ndarray, n1: np.ndarray, n2: np.ndarray, reach: float, above: float = 0.0
) -> float:
    """The room [m] around ``pose`` by validity tests alone: the largest ``d <= reach`` that every test passes.

    The tests: the pose moved by ``d`` along :data:`PROBE_DIRECTIONS` directions of the plane
    ``(n1, n2)``, and turned by ``d / body_radius`` either way about each body axis (which moves
    no point of the body more than ``d``); found by bisection to ``reach / 2**PROBE_STEPS``. 0 when
    ``pose`` is invalid. An estimate, not a distance: what lies between the directions is not tested.

    With ``above`` > 0 only a room larger than ``above`` is measured: when the tests fail at ``above``
    (a pose that cannot beat one of that room), ``0.0`` is returned after those few tests, and
    otherwise the bisection starts from ``above``. Within one call the test that failed last is tried
    first (the same answers, fewer checks).
    """
    if not view.pose_valid(pose):
        return 0.0
    angles = np.arange(PROBE_DIRECTIONS) * 2 * math.pi / PROBE_DIRECTIONS
    axes = quat_to_matrix(pose[3:]).T  # rows: the body axes in the world frame
    tests: list[tuple[np.ndarray, np.ndarray | None]] = [(math.cos(a) * n1 + math.sin(a) * n2, None) for a in angles]
    tests += [(np.zeros(3), sign * axis) for axis in axes for sign in (1.0, -1.0)]

    def room(d: float) -> bool:
        for k, (move, turn) in enumerate(tests):
            q = pose[3:] if turn is None else quat_mul(rotvec_quat(d / view.body_radius * turn), pose[3:])
            if not view.pose_valid(np.concatenate([pose[:3] + d * move, q])):
                tests.insert(0, tests.pop(k))
                return False
        return True

    if above > 0.0 and (above >= reach or not room(above)):
        return 0.0
    lo, hi = above, reach
    if room(hi):
        return hi
    while hi - lo > reach / 2**PROBE_STEPS:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if room(mid) else (lo, mid)
    return lo


REFINE_ROUNDS = 5
"""Rounds of the local refinement; each halves the neighbourhood's radius and rotation."""


def _refine(
    view: ProblemView,
    measure: Measure,
    pose: np.ndarray,
    clearance: float,
    rng: np.random.Generator,
    n1: np.ndarray,
    n2: np.ndarray,
    samples: int,
    radius: float,
    rotation: float,
    tilt_weight: float,
) -> tuple[np.ndarray, float]:
    """Climb ``measure`` (the clearance, or :func:`probe_margin`) from ``pose`` in shrinking neighbourhoods.

    ``samples`` poses in :data:`REFINE_ROUNDS` rounds; round ``k`` samples around the best pose so
    far within ``radius / 2**(k+1)`` in the passage's plane and ``rotation / 2**(k+1)`` of turn; a
    sample replaces the best when it scores higher (margin less ``tilt_weight`` per radian of tilt).
    The uniform samples land a few millimetres and degrees from the best pose at best; a window
    with 40 mm of room per side needs the margin found to the millimetre.
    """
    score = clearance - tilt_weight * tilt_angle(pose[3:])
    per_round = max(1, samples // REFINE_ROUNDS)
    for k in range(REFINE_ROUNDS):
        scale = 0.5 ** (k + 1)
        for _ in range(per_round):
            r, phi = scale * radius * math.sqrt(rng.uniform()), rng.uniform(0, 2 * math.pi)
            axis = rng.normal(size=3)
            turn = scale * rotation * rng.uniform() ** (1 / 3) * axis / np.linalg.norm(axis)
            q = quat_mul(rotvec_quat(turn), pose[3:])
            cand = np.concatenate([pose[:3] + r * (math.cos(phi) * n1 + math.sin(phi) * n2), q / np.linalg.norm(q)])
            if not view.pose_valid(cand):
                continue
            penalty = tilt_weight * tilt_angle(cand[3:])
            c = measure(cand, score + penalty)
            sc = c - penalty
            if sc > score:
                pose, clearance, score = cand, c, sc
    return pose, clearance


def _nearest_symmetric_heading(view: ProblemView, pose: np.ndarray, clearance: float, heading: float) -> np.ndarray:
    """``pose`` turned about ``b3`` by 0, +-90 or 180 degrees (where a symmetry of the robot), nearest ``heading``."""
    best, best_gap = pose, abs(math.remainder(yaw_of(pose[3:]) - heading, 2 * math.pi))
    for turn in (math.pi, math.pi / 2, -math.pi / 2):
        q = quat_mul(pose[3:], np.array([math.cos(turn / 2), 0.0, 0.0, math.sin(turn / 2)]))
        candidate = np.concatenate([pose[:3], q])
        gap = abs(math.remainder(yaw_of(q) - heading, 2 * math.pi))
        if gap >= best_gap - 1e-9 or not view.pose_valid(candidate):
            continue
        if view.has_clearance and abs(view.clearance(candidate) - clearance) > 1e-6:
            continue  # not a symmetry of this robot
        best, best_gap = candidate, gap
    return best
