"""Collision checker: known distances, rotations, sign convention, solids, mesh versus box."""

from __future__ import annotations

import math

import numpy as np
import pytest
import trimesh
from scipy.optimize import lsq_linear
from scipy.spatial.transform import Rotation

from kat_ompl.world.collision import BROAD_PHASE_MIN, CollisionChecker, CollisionResult
from kat_ompl.world.scene import BoxObstacle, MeshObstacle, RobotGeometry

ROBOT = RobotGeometry(box_size=(0.50, 0.50, 0.12))
LEVEL = (1.0, 0.0, 0.0, 0.0)


def yaw(deg: float) -> tuple[float, float, float, float]:
    h = math.radians(deg) / 2
    return (math.cos(h), 0.0, 0.0, math.sin(h))


def exact_box_distance(c1, q1, half1, c2, q2, half2) -> float:
    """Distance between two boxes as a bounded least-squares problem (independent of FCL)."""
    r1 = Rotation.from_quat(q1, scalar_first=True).as_matrix() * half1
    r2 = Rotation.from_quat(q2, scalar_first=True).as_matrix() * half2
    a = np.hstack([r1, -r2])
    b = np.asarray(c2, float) - np.asarray(c1, float)
    sol = lsq_linear(a, b, bounds=(-1, 1), tol=1e-12)
    return float(np.linalg.norm(a @ sol.x - b))


@pytest.mark.parametrize(
    ("position", "expected"),
    [
        ((2.0, 0.0, 0.0), 1.25),  # face to face along x: 2 - 0.5 - 0.25
        ((0.0, 2.0, 0.0), 1.25),
        ((0.0, 0.0, 2.0), 1.44),  # 2 - 0.5 - 0.06
        ((2.0, 1.3, 0.0), math.hypot(1.25, 0.55)),  # edge to edge
        ((2.0, 1.3, -1.0), math.sqrt(1.25**2 + 0.55**2 + 0.44**2)),  # corner to corner
        ((0.0, 4.0, 0.0), 3.25),
    ],
)
def test_box_to_box_known_distances(position, expected):
    checker = CollisionChecker([BoxObstacle(size=(1, 1, 1), position=position)], ROBOT)
    result = checker.check((0.0, 0.0, 0.0), LEVEL)
    assert result == CollisionResult(False, pytest.approx(expected, abs=1e-9))
    assert checker.clearance((0.0, 0.0, 0.0), LEVEL) == pytest.approx(expected, abs=1e-9)
    assert not checker.in_collision((0.0, 0.0, 0.0), LEVEL)


def test_fcl_issue_508_configuration_is_exact():
    # python-fcl's fcl.Box distance gives 3.16228 here instead of 3 (FCL issue #508)
    unit = RobotGeometry(box_size=(1, 1, 1))
    checker = CollisionChecker([BoxObstacle(size=(1, 1, 1), position=(0, 0, 0))], unit)
    assert checker.clearance((0.0, 4.0, 0.0), LEVEL) == pytest.approx(3.0, abs=1e-9)


def test_rotated_robot():
    long_robot = RobotGeometry(box_size=(1.0, 0.2, 0.2))
    checker = CollisionChecker([BoxObstacle(size=(0.2, 0.2, 0.2), position=(0.0, 1.0, 0.0))], long_robot)
    assert checker.clearance((0, 0, 0), LEVEL) == pytest.approx(1.0 - 0.1 - 0.1, abs=1e-9)
    assert checker.clearance((0, 0, 0), yaw(90)) == pytest.approx(1.0 - 0.1 - 0.5, abs=1e-9)
    assert checker.clearance((0, 0, 0), yaw(-90)) == pytest.approx(0.4, abs=1e-9)
    # at 45 deg the long axis points at (0.354, 0.354): the nearest point is the robot's end face
    d45 = exact_box_distance((0, 0, 0), yaw(45), [0.5, 0.1, 0.1], (0, 1, 0), LEVEL, [0.1, 0.1, 0.1])
    assert checker.clearance((0, 0, 0), yaw(45)) == pytest.approx(d45, abs=1e-9)
    assert not checker.in_collision((0.0, 0.5, 0.0), LEVEL)
    assert checker.in_collision((0.0, 0.5, 0.0), yaw(90))


def test_rotated_obstacle():
    q = Rotation.from_euler("z", 45, degrees=True).as_quat(scalar_first=True)
    checker = CollisionChecker([BoxObstacle(size=(1, 1, 1), position=(2, 0, 0), quaternion=q)], ROBOT)
    # the obstacle's corner points at the robot: 2 - sqrt(0.5) - 0.25
    assert checker.clearance((0, 0, 0), LEVEL) == pytest.approx(2 - math.sqrt(0.5) - 0.25, abs=1e-9)


def test_random_poses_match_exact_box_distances():
    rng = np.random.default_rng(5)
    obstacle = BoxObstacle(size=(1.0, 0.3, 2.0), position=(2.0, 0.1, 0.0), quaternion=yaw(20))
    checker = CollisionChecker([obstacle], ROBOT)
    checked = collided = 0
    for i in range(400):
        p = rng.uniform([0.0, -1.0, -1.5], [4.0, 1.0, 1.5])
        if i % 2:
            q = Rotation.random(random_state=rng).as_quat(scalar_first=True)
        else:  # aligned poses on a grid: where FCL's box-box distance goes wrong
            p = np.round(p * 4) / 4
            q = yaw(90 * rng.integers(4))
        exact = exact_box_distance(p, q, [0.25, 0.25, 0.06], obstacle.position, obstacle.quaternion, [0.5, 0.15, 1.0])
        if exact < 1e-5:
            collided += 1
            if exact < 1e-9:
                assert checker.check(p, q) == CollisionResult(True, 0.0)
            continue
        checked += 1
        result = checker.check(p, q)
        assert not result.collides
        assert result.distance == pytest.approx(exact, abs=1e-6)
    assert checked > 200 and collided > 50


def test_clearance_sign_convention():
    checker = CollisionChecker([BoxObstacle(size=(1, 1, 1), position=(0, 0, 0))], ROBOT)
    deep, touching, free = (0.2, 0.0, 0.0), (0.75, 0.0, 0.0), (0.8, 0.0, 0.0)
    for position in (deep, touching):
        assert checker.in_collision(position, LEVEL)
        assert checker.clearance(position, LEVEL) == 0.0  # never negative: no penetration depth
        assert checker.check(position, LEVEL) == CollisionResult(True, 0.0)
    assert checker.clearance(free, LEVEL) == pytest.approx(0.05, abs=1e-12)
    assert checker.check(free, LEVEL) == CollisionResult(False, pytest.approx(0.05, abs=1e-12))


def test_no_obstacles():
    checker = CollisionChecker([], ROBOT)
    assert not checker.in_collision((0, 0, 0), LEVEL)
    assert checker.check((0, 0, 0), LEVEL) == CollisionResult(False, math.inf)


def test_robot_inside_an_obstacle_and_obstacle_inside_the_robot():
    big = BoxObstacle(size=(4, 4, 4), position=(0, 0, 0))
    pebble = BoxObstacle(size=(0.05, 0.05, 0.05), position=(10, 0, 0))
    checker = CollisionChecker([big, pebble], ROBOT)
    assert checker.in_collision((0.3, -0.2, 0.5), yaw(30))  # no surface contact: robot entirely inside
    assert checker.clearance((0.3, -0.2, 0.5), yaw(30)) == 0.0
    assert checker.in_collision((10.05, 0.0, 0.0), yaw(10))  # pebble entirely inside the robot
    assert not checker.in_collision((10.0, 0.0, 0.2), LEVEL)
    assert checker.clearance((10.0, 0.0, 0.2), LEVEL) == pytest.approx(0.2 - 0.06 - 0.025, abs=1e-9)


def test_mesh_obstacle_matches_the_equivalent_box(tmp_path):
    quaternion = Rotation.from_euler("xyz", [10, 20, 30], degrees=True).as_quat(scalar_first=True)
    box = BoxObstacle(size=(1.5, 0.8, 1.2), position=(1.0, 0.5, 0.0), quaternion=quaternion)
    box.mesh().export(tmp_path / "box.stl")  # through a file, as a scene would load it
    mesh = MeshObstacle(source_mesh=trimesh.load(tmp_path / "box.stl", force="mesh"))
    assert mesh.is_solid
    a, b = CollisionChecker([box], ROBOT), CollisionChecker([mesh], ROBOT)
    rng = np.random.default_rng(2)
    answers = []
    for _ in range(600):
        p = rng.uniform([0.0, -0.5, -1.0], [2.0, 1.5, 1.0])
        q = Rotation.random(random_state=rng).as_quat(scalar_first=True)
        answers.append(a.in_collision(p, q))
        assert b.in_collision(p, q) == answers[-1]
        assert b.clearance(p, q) == pytest.approx(a.clearance(p, q), abs=1e-5)  # STL stores float32
    assert 150 < sum(answers) < 450
    # aligned with the box at its centre, the robot is entirely inside: no surface contact at all
    assert a.in_collision(box.position, quaternion) and b.in_collision(box.position, quaternion)


def test_open_mesh_is_only_a_surface():
    cube = trimesh.creation.box(extents=(2, 2, 2))
    open_cube = trimesh.Trimesh(cube.vertices, cube.faces[2:])  # one face missing
    obstacle = MeshObstacle(source_mesh=open_cube)
    assert not obstacle.is_solid
    checker = CollisionChecker([obstacle], ROBOT)
    assert checker.in_collision((0.9, 0.0, 0.0), LEVEL)  # crossing a side
    assert not checker.in_collision((0.0, 0.0, 0.0), LEVEL)  # enclosed, not touching: documented limitation


def test_mesh_robot_matches_the_box_robot():
    offset_mesh = trimesh.creation.box(extents=(0.5, 0.5, 0.12))
    mesh_robot = RobotGeometry(source_mesh=offset_mesh)
    # a robot whose body origin lies outside its own mesh: the containment test must use one of its points
    shifted = offset_mesh.copy()
    shifted.apply_translation((1.0, 0.0, 0.0))
    shifted_robot = RobotGeometry(source_mesh=shifted)
    big = BoxObstacle(size=(3, 3, 3), position=(0, 0, 0))
    wall = BoxObstacle(size=(0.1, 4, 4), position=(3, 0, 0))
    reference = CollisionChecker([big, wall], ROBOT)
    with_mesh = CollisionChecker([big, wall], mesh_robot)
    with_shifted = CollisionChecker([big, wall], shifted_robot)
    rng = np.random.default_rng(9)
    for _ in range(300):
        p = rng.uniform([-2.0, -2.0, -2.0], [4.0, 2.0, 2.0])
        q = Rotation.random(random_state=rng).as_quat(scalar_first=True)
        assert with_mesh.in_collision(p, q) == reference.in_collision(p, q)
        # the shifted robot at p is the box robot at p + R (1, 0, 0)
        centre = p + Rotation.from_quat(q, scalar_first=True).apply([1.0, 0.0, 0.0])
        assert with_shifted.in_collision(p, q) == reference.in_collision(centre, q)
    assert with_shifted.in_collision((0.0, 0.0, 0.0), LEVEL)  # entirely inside the big box


@pytest.mark.parametrize(
    ("position", "quaternion"),
    [
        ([0.3, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0]),
        ((0.3, 0.0, 0.0), (1, 0, 0, 0)),
        (np.array([0.3, 0.0, 0.0]), np.array([1.0, 0.0, 0.0, 0.0])),
        (np.array([0.3, 0.0, 0.0], dtype=np.float32), np.array([1.0, 0.0, 0.0, 0.0], dtype=np.float32)),
    ],
)
def test_accepts_plain_sequences(position, quaternion):
    checker = CollisionChecker([BoxObstacle(size=(1, 1, 1), position=(1.5, 0, 0))], ROBOT)
    assert not checker.in_collision(position, quaternion)
    assert checker.clearance(position, quaternion) == pytest.approx(0.45, abs=1e-6)
    assert checker.in_collision([0.8, 0.0, 0.0], LEVEL)
    # the robot object is reused: a later query does not see the previous pose
    assert checker.clearance(position, quaternion) == pytest.approx(0.45, abs=1e-6)


def test_far_obstacles_are_skipped_but_still_counted_for_clearance():
    near = BoxObstacle(size=(1, 1, 1), position=(2, 0, 0))
    far = BoxObstacle(size=(1, 1, 1), position=(50, 0, 0))
    checker = CollisionChecker([far, near], ROBOT)
    assert checker.clearance((0, 0, 0), LEVEL) == pytest.approx(1.25, abs=1e-9)
    assert checker.clearance((49, 0, 0), LEVEL) == pytest.approx(0.25, abs=1e-9)
    assert checker.in_collision((49.4, 0, 0), LEVEL) and not checker.in_collision((25, 0, 0), LEVEL)


def test_point_clearance_equals_the_exhaustive_distance_on_random_worlds() -> None:
    """The bounding-box skip and the closed-form box distance change nothing: FCL's distance to every box, to 1e-8 m."""
    import fcl

    from kat_ompl.world.collision import PointClearance

    rng = np.random.default_rng(7)
    for _ in range(5):
        boxes = [
            BoxObstacle(size=rng.uniform(0.1, 1.0, 3), position=rng.uniform(-3, 3, 3), quaternion=q / np.linalg.norm(q))
            for q in rng.normal(size=(8, 4))
        ]
        fast = PointClearance(boxes)
        point = fcl.CollisionObject(fcl.Sphere(1e-9))
        request = fcl.DistanceRequest()
        for p in rng.uniform(-4, 4, (300, 3)):
            point.setTranslation(p)
            inside = any(b.contains(*p) for b in boxes)
            exact = (
                0.0
                if inside
                else min(fcl.distance(point, b.fcl_object(), request, fcl.DistanceResult()) for b in boxes)
            )
            assert fast(*p) == pytest.approx(max(exact, 0.0), abs=1e-8)
            assert (fast(*p) == 0.0) == inside


def random_world(rng: np.random.Generator, count: int) -> list:
    """Boxes of many sizes (some small enough to fit in the robot, some rotated, two with a shared centre), a wall."""
    from kat_ompl.world.scene import WallObstacle

    obstacles: list = []
    for i in range(count):
        size = rng.uniform(0.02, 0.3, 3) if i % 3 else rng.uniform(0.3, 2.0, 3)
        q = rng.normal(size=4) if i % 2 else np.array([1.0, 0.0, 0.0, 0.0])
        obstacles.append(BoxObstacle(size=size, position=rng.uniform(-4, 4, 3), quaternion=q / np.linalg.norm(q)))
    obstacles.append(BoxObstacle(size=(0.4, 0.1, 0.1), position=obstacles[0].position))  # same centre as box 0
    obstacles.append(WallObstacle((0.0, 0.0, 0.0), (6.0, 6.0), 0.1, 0.7, 0.25, 30.0))  # 0.7 x 0.25 m window at 30 deg
    return obstacles


def random_poses(rng: np.random.Generator, obstacles: list, count: int) -> list:
    """Poses anywhere and poses next to an obstacle (so that many queries collide or nearly do)."""
    poses = []
    for i in range(count):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        if i % 2:
            near = obstacles[int(rng.integers(len(obstacles)))].vertices
            p = near[int(rng.integers(len(near)))] + rng.normal(scale=0.3, size=3)
        else:
            p = rng.uniform(-5, 5, 3)
        poses.append((tuple(float(v) for v in p), tuple(float(v) for v in q)))
    return poses


OFFSET_ROBOT = RobotGeometry(
    source_mesh=trimesh.creation.box(
        extents=(0.6, 0.1, 0.08), transform=trimesh.transformations.translation_matrix((0.2, 0.05, -0.03))
    )
)
"""A mesh robot whose body origin is off the middle of its mesh (a long arm to one side)."""


@pytest.mark.parametrize("robot", [ROBOT, OFFSET_ROBOT], ids=["box", "offset-mesh"])
def test_broad_phase_probe_holds_the_robot_and_no_more_than_its_sphere(robot: RobotGeometry) -> None:
    """The probe's box holds every robot vertex at random poses (turned by scipy), within the sphere's box.

    A transposed rotation or a lost body offset would leave vertices outside for some pose.
    """
    checker = CollisionChecker([], robot)
    rng = np.random.default_rng(4)
    vertices = robot.mesh().vertices
    radius = robot.bounding_radius
    tighter = 0
    for _ in range(500):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        p = rng.uniform(-3, 3, 3)
        world = Rotation.from_quat(q, scalar_first=True).apply(vertices) + p
        lx, ly, lz, hx, hy, hz = checker._reach(*p.tolist(), tuple(q.tolist()))
        low, high = np.array([lx, ly, lz]), np.array([hx, hy, hz])
        assert np.all(world >= low - 1e-12) and np.all(world <= high + 1e-12)
        assert np.all(low >= p - radius - 1e-15) and np.all(high <= p + radius + 1e-15)
        tighter += float(np.prod(high - low)) < 0.5 * (2 * radius) ** 3
    assert tighter > 250  # often less than half the sphere's box, which is the point of it
    level = checker._reach(0.0, 0.0, 0.0, LEVEL)
    box_low, box_high = vertices.min(axis=0), vertices.max(axis=0)
    assert np.allclose(level, [*box_low, *box_high], atol=1e-15)  # level: the robot's own box


def test_broad_phase_probe_follows_the_attitude_at_one_position() -> None:
    """A box 0.15 m over the robot: level (0.12 m tall) it is free, rolled 90 degrees (0.5 m tall) it is not.

    Asked in turn at one position, the checker must not reuse the level pose's probe for the rolled one.
    """
    over = BoxObstacle(size=(0.2, 0.2, 0.1), position=(0.0, 0.0, 0.2))
    far = [BoxObstacle(size=(0.1, 0.1, 0.1), position=(5.0 + i, 5.0, 5.0)) for i in range(BROAD_PHASE_MIN)]
    rolled = (math.cos(math.pi / 4), math.sin(math.pi / 4), 0.0, 0.0)
    checker = CollisionChecker([over, *far], ROBOT, broad_phase=True)
    for q, collides in ((LEVEL, False), (rolled, True), (LEVEL, False)):
        assert checker.in_collision((0.0, 0.0, 0.0), q) is collides
        fresh = CollisionChecker([over, *far], ROBOT, broad_phase=True)
        assert checker.check((0.0, 0.0, 0.0), q) == fresh.check((0.0, 0.0, 0.0), q)


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_broad_phase_answers_equal_the_loop_on_random_worlds(seed: int) -> None:
    """Collision, clearance and point clearance through FCL's AABB tree equal the loop over every obstacle, exactly."""
    from kat_ompl.world.collision import PointClearance

    rng = np.random.default_rng(seed)
    obstacles = random_world(rng, 120)
    robots = [ROBOT, RobotGeometry(box_size=(0.05, 0.05, 0.05)), OFFSET_ROBOT]  # the small one is inside many boxes
    collided = 0
    for robot in robots:
        broad = CollisionChecker(obstacles, robot, broad_phase=True)
        loop = CollisionChecker(obstacles, robot, broad_phase=False)
        for p, q in random_poses(rng, obstacles, 400):
            assert broad.in_collision(p, q) == loop.in_collision(p, q)
            assert broad.check(p, q) == loop.check(p, q)
            collided += loop.in_collision(p, q)
    assert 150 < collided < 1050  # both outcomes are well represented
    broad_points, loop_points = (
        PointClearance(obstacles, broad_phase=True),
        PointClearance(obstacles, broad_phase=False),
    )
    shared = broad.point_clearance()  # the checker's tree and FCL objects, queried in turn with the checker's
    inside = 0
    for p, q in random_poses(rng, obstacles, 600):
        assert broad_points(*p) == loop_points(*p) == shared(*p)
        assert broad.check(p, q) == loop.check(p, q)
        inside += loop_points(*p) == 0.0
    assert 10 < inside < 500


def test_broad_phase_is_used_from_the_threshold_on_and_agrees_with_single_obstacles() -> None:
    """Chosen by count; a broad-phase checker of one obstacle and an empty one behave like the loop."""
    from kat_ompl.world.collision import PointClearance

    rng = np.random.default_rng(4)
    many = random_world(rng, BROAD_PHASE_MIN)
    assert CollisionChecker(many, ROBOT)._broad is not None
    assert CollisionChecker(many[: BROAD_PHASE_MIN - 1], ROBOT)._broad is None
    one = [BoxObstacle(size=(1, 1, 1), position=(0, 0, 0))]
    broad, loop = CollisionChecker(one, ROBOT, broad_phase=True), CollisionChecker(one, ROBOT, broad_phase=False)
    for p, q in random_poses(rng, one, 200):
        assert broad.check(p, q) == loop.check(p, q)
    assert CollisionChecker([], ROBOT, broad_phase=True).clearance((0, 0, 0), LEVEL) == math.inf
    assert PointClearance([], broad_phase=True)(0.0, 0.0, 0.0) == math.inf


class Stop(Exception):
    """Raised by the poll of the polling tests."""


def test_a_poll_that_raises_ends_the_query_and_the_checker_stays_usable() -> None:
    """``polling(poll)``: every ``POLL_WORK`` units the poll runs inside the query, in FCL's callbacks too.

    Its exception ends the query and propagates (FCL alone would print and swallow it); afterwards the
    checker answers as a fresh one, and outside the block nothing polls.
    """
    from kat_ompl.world.collision import POLL_WORK, PointClearance

    rng = np.random.default_rng(8)
    centres = rng.uniform((0.0, 0.0, 0.0), (0.2, 0.2, 0.04), (3000, 3))  # a dense block of 1 cm boxes
    boxes = BoxObstacle.axis_aligned(np.full((3000, 3), 0.01), centres)
    checker = CollisionChecker(boxes, ROBOT)
    rolled = (math.cos(0.2), math.sin(0.2), 0.0, 0.0)
    poses = [
        ((x, 0.1, z), q) for x in np.linspace(-0.3, 0.5, 40) for z in (0.3, 0.15) for q in (LEVEL, yaw(30), rolled)
    ]
    calls = []

    def poll() -> None:
        calls.append(checker.work)
        if len(calls) == 3:
            raise Stop

    stopped = 0
    with checker.polling(poll):
        for p, q in poses:
            try:
                checker.check(p, q)
            except Stop:
                stopped += 1
    assert stopped == 1 and len(calls) > 10
    assert all(b - a <= POLL_WORK + 128 for a, b in zip(calls, calls[1:], strict=False))
    fresh, points = CollisionChecker(boxes, ROBOT), PointClearance(boxes)
    shared = checker.point_clearance()
    after = len(calls)
    for p, q in poses:
        assert checker.check(p, q) == fresh.check(p, q)
        assert shared(*p) == points(*p)
    assert len(calls) == after  # no poll outside the block
