"""The ray-crossing inside test of closed meshes gives the winding number's answer, point for point."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from kat_ompl.world import inside
from kat_ompl.world.inside import GRID_MIN, SolidTest, _Grid, winding_number


def nested_boxes(cavity: bool) -> trimesh.Trimesh:
    """A box in a box: the inner one turned inside out makes a cavity (winding 0), else a double region (2)."""
    outer = trimesh.creation.box(extents=(2.0, 2.0, 2.0))
    inner = trimesh.creation.box(extents=(0.8, 0.6, 0.7))
    if cavity:
        inner.invert()
    return trimesh.util.concatenate([outer, inner])


def rotated_box() -> trimesh.Trimesh:
    box = trimesh.creation.box(extents=(1.0, 0.3, 0.5))
    box.apply_transform(trimesh.transformations.euler_matrix(0.3, 0.2, 0.7))  # faces at every slope
    return box


MESHES = {
    "box": lambda: trimesh.creation.box(extents=(1.0, 2.0, 0.5)),
    "rotated box": rotated_box,
    "sphere": lambda: trimesh.creation.icosphere(subdivisions=2),
    "torus": lambda: trimesh.creation.torus(1.0, 0.3, major_sections=16, minor_sections=16),  # a hole, 512 triangles
    "subdivided slab": lambda: trimesh.creation.box(extents=(6.0, 2.0, 0.2)).subdivide().subdivide(),
    "cavity": lambda: nested_boxes(cavity=True),
    "double": lambda: nested_boxes(cavity=False),
}


def probe_points(mesh: trimesh.Trimesh, rng: np.random.Generator) -> np.ndarray:
    """Random points around the mesh, and points on and next to its vertices, edges and faces."""
    low, high = mesh.bounds
    anywhere = rng.uniform(low - 0.2, high + 0.2, (1500, 3))
    vertices = mesh.vertices[rng.integers(len(mesh.vertices), size=100)]
    edges = mesh.vertices[mesh.edges_unique[rng.integers(len(mesh.edges_unique), size=100)]].mean(axis=1)
    faces = mesh.triangles_center[rng.integers(len(mesh.faces), size=100)]
    special = np.vstack([vertices, edges, faces])
    shifted = [special + offset for offset in ([0, 0, 1e-3], [0, 0, -1e-3], [1e-12, 0, 0], [0, 0, 1e-10])]
    below = special * [1, 1, 0] + [0, 0, low[2] - 0.1]  # rays up through vertices, edges and face centres
    return np.vstack([anywhere, special, *shifted, below])


@pytest.mark.parametrize("name", sorted(MESHES))
def test_the_crossing_test_equals_the_winding_number(name: str, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(inside, "GRID_MIN", 0)  # the crossings also for the meshes of a dozen triangles
    mesh = MESHES[name]()
    assert mesh.is_watertight and mesh.is_winding_consistent
    triangles = np.array(mesh.triangles)
    test = SolidTest(triangles, consistent=True)
    points = probe_points(mesh, np.random.default_rng(3))
    expected = [winding_number(triangles, p) > 0.5 for p in points]
    assert [test(*p) for p in points.tolist()] == expected
    assert 100 < sum(expected) < len(points) - 100  # both answers well represented
    assert test._grid is not None


def test_the_double_region_counts_two_and_the_cavity_none() -> None:
    """The signed count is the winding number itself, not only its parity."""
    for cavity, inner_count in ((True, 0.0), (False, 2.0)):
        grid = _Grid(np.array(nested_boxes(cavity).triangles))
        assert grid.crossings(0.01, 0.02, 0.03) == inner_count
        assert grid.crossings(0.9, 0.37, 0.8) == 1.0
        assert grid.crossings(1.5, 0.1, 0.2) == 0.0


def test_points_on_the_surface_or_under_an_edge_go_to_the_winding_number() -> None:
    """The ray through a vertex or an edge, or a point on a face: no count (the caller sums solid angles)."""
    mesh = trimesh.creation.box(extents=(1.0, 1.0, 1.0))
    grid = _Grid(np.array(mesh.triangles))
    assert grid.crossings(0.5, 0.5, -2.0) is None  # up through a corner
    assert grid.crossings(0.0, 0.0, -2.0) is None  # up through the diagonal edge of the bottom and top faces
    assert grid.crossings(0.1, 0.2, 0.5) is None  # on the top face
    assert grid.crossings(0.1, 0.2, 0.3) == 1.0
    rng = np.random.default_rng(5)
    counted = [grid.crossings(*p) is not None for p in rng.uniform(-0.6, 0.6, (500, 3)).tolist()]
    assert sum(counted) == len(counted)  # random points never need the sum


def test_an_inconsistently_wound_mesh_is_left_to_the_winding_number() -> None:
    mesh = trimesh.creation.box(extents=(1.0, 1.0, 1.0))
    faces = mesh.faces.copy()
    faces[0] = faces[0][::-1]
    flipped = trimesh.Trimesh(mesh.vertices, faces, process=False)
    assert flipped.is_watertight and not flipped.is_winding_consistent
    triangles = np.array(flipped.triangles)
    test = SolidTest(triangles, consistent=flipped.is_winding_consistent)
    points = np.random.default_rng(6).uniform(-0.7, 0.7, (300, 3))
    assert [test(*p) for p in points.tolist()] == [winding_number(triangles, p) > 0.5 for p in points]
    assert test._grid is None  # never built


def test_a_small_mesh_is_summed_and_a_large_one_counted() -> None:
    small = np.array(trimesh.creation.box().triangles)
    large = np.array(trimesh.creation.box().subdivide().subdivide().triangles)
    assert len(small) < GRID_MIN <= len(large)
    for triangles in (small, large):
        test = SolidTest(triangles, consistent=True)
        assert test(0.1, 0.2, 0.3) and not test(0.1, 0.2, 0.7)
        assert (test._grid is None) == (len(triangles) < GRID_MIN)


def test_a_point_not_finite_is_answered_as_the_sum_answers_it(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(inside, "GRID_MIN", 0)
    triangles = np.array(trimesh.creation.box().triangles)
    test = SolidTest(triangles, consistent=True)
    with np.errstate(invalid="ignore"):  # the sum over inf - inf
        for point in ((float("nan"), 0.0, 0.0), (0.0, float("inf"), 0.0), (0.0, 0.0, -float("inf"))):
            assert test(*point) == (winding_number(triangles, point) > 0.5)
