"""kat_ompl.toolkit.nearest: exact answers against brute force, lazy removal, the SE(3) embedding."""

from __future__ import annotations

import math

import numpy as np
import ompl.base as ob
import pytest

from kat_ompl.errors import KATError
from kat_ompl.toolkit.nearest import NearestNeighbors, SE3Embedding, embedding_for


def brute_nearest(points: dict[int, np.ndarray], q: np.ndarray) -> int:
    """The first node (in insertion order) of the smallest squared distance from any of its rows to ``q``."""
    nodes = list(points)
    rows = np.concatenate([points[k] for k in nodes])
    owner = np.repeat(np.arange(len(nodes)), [len(points[k]) for k in nodes])
    best = np.full(len(nodes), np.inf)
    np.minimum.at(best, owner, ((rows - q) ** 2).sum(axis=1))
    return nodes[int(np.argmin(best))]


def exercise(nn: NearestNeighbors, make_rows, make_query, rng: np.random.Generator, steps: int) -> int:
    """Random adds, removals, queries and whitelist-style query-then-remove; every answer checked."""
    points: dict[int, np.ndarray] = {}
    fixed = make_query()
    checked = 0
    for node in range(steps):
        r = rng.random()
        if r < 0.5 or not points:
            points[node] = make_rows()
            nn.add(points[node], node)
        elif r < 0.6:
            victim = list(points)[rng.integers(len(points))]
            nn.remove(victim)
            del points[victim]
        elif r < 0.65:  # a batch of queries, as a planner's samples drawn ahead
            batch = np.stack([make_query() for _ in range(4)])
            ids, d2 = nn.nearest_many(batch)
            assert ids.tolist() == [brute_nearest(points, q) for q in batch]
            assert np.allclose(d2, [min(((points[i] - q) ** 2).sum(axis=1)) for i, q in zip(ids, batch, strict=True)])
            checked += len(batch)
        else:
            q = fixed if r < 0.8 else make_query()  # a repeated query point, as a fixed goal state
            got = nn.nearest(q)
            assert got == brute_nearest(points, q)
            checked += 1
            if rng.random() < 0.7:
                nn.remove(got)
                del points[got]
        assert len(nn) == len(points)
    return checked


@pytest.mark.parametrize("buffer_factor", [1.0, 4.0, 32.0])
def test_real_vector_points_match_brute_force(buffer_factor: float) -> None:
    rng = np.random.default_rng(7)
    # min_buffer small so that rebuilds, dead rows in the kd-tree and the repeated-query list all happen
    nn = NearestNeighbors(3, min_buffer=8, buffer_factor=buffer_factor)
    checked = exercise(nn, lambda: rng.uniform(-1, 1, (1, 3)), lambda: rng.uniform(-1, 1, 3), rng, 3000)
    assert checked > 500


def test_batched_queries_without_removals_match_brute_force() -> None:
    """The kd-tree and buffer scanned once for a batch (no removed rows): each row's answer is exact."""
    rng = np.random.default_rng(3)
    nn = NearestNeighbors(3, min_buffer=8)
    points: dict[int, np.ndarray] = {}
    for node in range(600):
        points[node] = rng.uniform(-1, 1, (1, 3))
        nn.add(points[node], node)
        if node % 50 == 49:
            batch = rng.uniform(-1, 1, (16, 3))
            ids, d2 = nn.nearest_many(batch)
            assert ids.tolist() == [brute_nearest(points, q) for q in batch]
            assert np.allclose(d2, [((points[i][0] - q) ** 2).sum() for i, q in zip(ids, batch, strict=True)])
    assert nn._tree is not None and nn._buf_n > 0  # both parts answered


def random_se3(space: ob.SE3StateSpace, sampler: ob.StateSampler) -> ob.State:
    state = space.allocState()
    sampler.sampleUniform(state)
    return state


@pytest.fixture
def se3_space() -> ob.SE3StateSpace:
    space = ob.SE3StateSpace()
    bounds = ob.RealVectorBounds(3)
    bounds.setLow(-1)
    bounds.setHigh(1)
    space.setBounds(bounds)
    return space


def test_se3_embedding_matches_brute_force_over_both_signs(se3_space: ob.SE3StateSpace) -> None:
    rng = np.random.default_rng(11)
    sampler = se3_space.allocDefaultStateSampler()
    emb = embedding_for(se3_space)
    assert isinstance(emb, SE3Embedding) and emb.dim == 7
    nn = NearestNeighbors(emb.dim, min_buffer=8)
    checked = exercise(
        nn,
        lambda: emb.rows(random_se3(se3_space, sampler)),
        lambda: emb.vector(random_se3(se3_space, sampler)),
        rng,
        2000,
    )
    assert checked > 300


def test_se3_embedding_is_close_to_ompl_distance(se3_space: ob.SE3StateSpace) -> None:
    sampler = se3_space.allocDefaultStateSampler()
    emb = embedding_for(se3_space)
    for _ in range(500):
        a, b = random_se3(se3_space, sampler), random_se3(se3_space, sampler)
        embedded = float(np.min(np.linalg.norm(emb.rows(a) - emb.vector(b), axis=1)))
        ompl_d = se3_space.distance(a, b)
        assert 0.9 / math.sqrt(2) * ompl_d - 1e-9 <= embedded <= ompl_d + 1e-9


def set_pose(state: ob.State, x: float, angle: float, sign: float) -> None:
    """Position (x, 0, 0), rotation by ``angle`` about z, quaternion stored with ``sign``."""
    state.setXYZ(x, 0.0, 0.0)
    r = state.rotation()
    r.w, r.x, r.y, r.z = sign * math.cos(angle / 2), 0.0, 0.0, sign * math.sin(angle / 2)


def test_quaternion_sign_does_not_matter(se3_space: ob.SE3StateSpace) -> None:
    emb = embedding_for(se3_space)
    query, near_flipped, far_same = (se3_space.allocState() for _ in range(3))
    set_pose(query, 0.0, 0.0, 1.0)
    set_pose(near_flipped, 0.0, 0.2, -1.0)  # a small rotation stored as -q: far from q as 4-vectors
    set_pose(far_same, 0.0, 1.2, 1.0)
    assert se3_space.distance(query, near_flipped) < se3_space.distance(query, far_same)
    naive = np.linalg.norm(emb.vector(near_flipped) - emb.vector(query))
    assert naive > np.linalg.norm(emb.vector(far_same) - emb.vector(query))
    nn = NearestNeighbors(emb.dim)
    nn.add(emb.rows(near_flipped), 1)
    nn.add(emb.rows(far_same), 2)
    assert nn.nearest(emb.vector(query)) == 1
    set_pose(query, 0.0, 0.0, -1.0)
    assert nn.nearest(emb.vector(query)) == 1


def test_real_vector_embedding_is_the_coordinates() -> None:
    space = ob.RealVectorStateSpace(4)
    space.setBounds(-1, 1)
    state = space.allocState()
    for i, v in enumerate([0.1, -0.2, 0.3, -0.4]):
        state[i] = v
    emb = embedding_for(space)
    assert np.allclose(emb.vector(state), [0.1, -0.2, 0.3, -0.4])
    assert emb.rows(state).shape == (1, 4)


def test_unsupported_space_is_a_kat_error() -> None:
    with pytest.raises(KATError, match="SE2StateSpace"):
        embedding_for(ob.SE2StateSpace())


def test_errors_and_bookkeeping() -> None:
    nn = NearestNeighbors(2, min_buffer=4)
    with pytest.raises(LookupError):
        nn.nearest([0.0, 0.0])
    for i in range(20):
        nn.add([float(i), 0.0], i)
    with pytest.raises(ValueError, match="already present"):
        nn.add([0.0, 0.0], 3)
    with pytest.raises(ValueError, match="shape"):
        nn.add([0.0, 0.0, 0.0], 99)
    nn.remove(3)
    assert 3 not in nn and 4 in nn and len(nn) == 19
    with pytest.raises(KeyError):
        nn.remove(3)
    assert nn.nearest([3.1, 0.0]) == 4
    nn.add([3.0, 0.0], 3)  # an id may come back after removal
    assert nn.nearest([3.1, 0.0]) == 3
    nn.clear()
    assert len(nn) == 0
