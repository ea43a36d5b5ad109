"""Insert and query time of ``kat_ompl.toolkit.nearest`` against a brute-force numpy scan.

Points are random ``SE3StateSpace`` states in the planner's embedding (7-D,
two rows per node for the two quaternion signs). For each tree size the script
measures, per node or per query:

- insert: growing the structure from empty to that size;
- nearest: a random query on the grown structure;
- white list: query at one fixed point (a goal state) and remove the answer,
  as WhitelistRRT does when its goal bias fires.

The brute force keeps the rows in a doubling numpy array, scans all of them
per query and removes a node by overwriting its rows with infinity. Prints a
Markdown table and writes nothing. Run: ``python benchmarks/nn_scaling.py``.
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable

import numpy as np
import ompl.base as ob

from kat_ompl.toolkit.nearest import NearestNeighbors, embedding_for

SIZES = (10_000, 50_000)
QUERIES = 1000
WHITELIST_QUERIES = 500
REPEATS = 3


class BruteForce:
    """Rows in a growing array; every query scans all of them."""

    def __init__(self, dim: int) -> None:
        self._pts = np.empty((1024, dim))
        self._ids = np.empty(1024, dtype=np.int64)
        self._n = 0
        self._where: dict[int, slice] = {}

    def add(self, rows: np.ndarray, node_id: int) -> None:
        n, k = self._n, len(rows)
        if n + k > len(self._pts):
            self._pts = np.resize(self._pts, (2 * len(self._pts), self._pts.shape[1]))
            self._ids = np.resize(self._ids, 2 * len(self._ids))
        self._pts[n : n + k] = rows
        self._ids[n : n + k] = node_id
        self._where[node_id] = slice(n, n + k)
        self._n = n + k

    def remove(self, node_id: int) -> None:
        self._pts[self._where.pop(node_id)] = np.inf

    def nearest(self, q: np.ndarray) -> int:
        diff = self._pts[: self._n] - q
        return int(self._ids[np.einsum("ij,ij->i", diff, diff).argmin()])


def se3_rows(count: int) -> tuple[np.ndarray, np.ndarray]:
    """``count`` random states embedded as (count, 2, 7) insertion rows and (count, 7) query points."""
    space = ob.SE3StateSpace()
    bounds = ob.RealVectorBounds(3)
    bounds.setLow(-5)
    bounds.setHigh(5)
    space.setBounds(bounds)
    emb = embedding_for(space)
    sampler = space.allocDefaultStateSampler()
    state = space.allocState()
    rows = np.empty((count, 2, emb.dim))
    for i in range(count):
        sampler.sampleUniform(state)
        rows[i] = emb.rows(state)
    return rows, rows[:, 0, :]


def per_call(fn: Callable[[int], None], calls: int) -> float:
    """Median over REPEATS of the time of ``calls`` calls of ``fn(i)``, per call [µs]."""
    times = []
    for _ in range(REPEATS):
        start = time.perf_counter()
        for i in range(calls):
            fn(i)
        times.append((time.perf_counter() - start) / calls * 1e6)
    return statistics.median(times)


def measure(make: Callable[[], NearestNeighbors | BruteForce], rows: np.ndarray, queries: np.ndarray) -> list[float]:
    n = len(rows)
    start = time.perf_counter()
    structure = make()
    for i in range(n):
        structure.add(rows[i], i)
    insert = (time.perf_counter() - start) / n * 1e6
    nearest = per_call(lambda i: structure.nearest(queries[i % len(queries)]), QUERIES)
    goal = queries[0]
    whitelist = per_call(lambda i: structure.remove(structure.nearest(goal)), WHITELIST_QUERIES)
    return [insert, nearest, whitelist]


def main() -> None:
    dim = 7
    methods: list[tuple[str, Callable[[], NearestNeighbors | BruteForce]]] = [
        ("kat_ompl.toolkit.nearest", lambda: NearestNeighbors(dim)),
        ("kat_ompl.toolkit.nearest, buffer_factor 16 (white list)", lambda: NearestNeighbors(dim, buffer_factor=16.0)),
        ("brute-force numpy scan", lambda: BruteForce(dim)),
    ]
    rng = np.random.default_rng(0)
    print("| nodes | structure | insert [µs/node] | nearest [µs/query] | white list query + remove [µs] |")
    print("| ---: | --- | ---: | ---: | ---: |")
    for size in SIZES:
        rows, points = se3_rows(size)
        queries = points[rng.permutation(size)[:QUERIES]] + rng.normal(scale=0.05, size=(QUERIES, dim))
        for name, make in methods:
            insert, nearest, whitelist = measure(make, rows, queries)
            print(f"| {size} | {name} | {insert:.1f} | {nearest:.1f} | {whitelist:.1f} |")


if __name__ == "__main__":
    main()
