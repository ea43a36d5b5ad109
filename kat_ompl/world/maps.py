"""Voxel maps from files: OctoMap trees (``.bt``, ``.ot``) and point clouds (``.ply``, ``.pcd``, ``.npy``).

Each reader gives the boxes of the occupied cells in the map's own frame (:class:`VoxelBoxes`), the
arrays of a :class:`~kat_ompl.world.obstacles.VoxelObstacle`, and raises a one-line
``_FieldError`` naming the file for anything it cannot read. OctoMap files are read by pyoctomap, the
optional extra ``maps`` (``pip install 'kat_ompl[maps]'``, ``docs/dependencies.md``); point clouds need
nothing more than numpy and trimesh.

OctoMap
    A leaf is occupied, free, or (a child that does not exist) unknown. The boxes are the occupied
    leaves, at the depth each has in the tree (a pruned leaf is one large cube), their corners
    computed in float64 from the leaf's integer key (OctoMap keeps coordinates as float32). With
    ``unknown = "occupied"`` the unknown cubes inside the bounding box of the known leaves
    (``getMetricMin``, ``getMetricMax``) are added, cut to that box.

Point clouds
    Each point marks the cube of the grid of size ``voxel`` (corners at multiples of it) it lies in;
    eight occupied cubes that make up the cube of twice the size are merged into it, level after
    level, as an OctoMap prunes its leaves. Points that are not finite (PCL's invalid points) are left
    out.
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
import sys
import tempfile
from array import array
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import trimesh

from .fields import _FieldError, _one_line, _show

__all__ = ["POINT_FORMATS", "UNKNOWN", "VoxelBoxes", "locate", "read_octomap", "read_points"]

UNKNOWN = ("free", "occupied")
"""How an OctoMap's unknown space may count; the first is the default."""
POINT_FORMATS = (".ply", ".pcd", ".npy")
"""Point cloud files :func:`read_points` reads, by extension."""
_HEADERS = {b"# Octomap OcTree binary file": "binary", b"# Octomap OcTree file": "full"}
_MAX_TREE_DEPTH = 16


@dataclasses.dataclass(frozen=True)
class VoxelBoxes:
    """Boxes of a voxel map in its own frame.

    Attributes
    ----------
    low, high : (n, 3) float
        Corners of the boxes [m].
    note : str
        What they are, for the obstacle's one-line summary.
    """

    low: np.ndarray
    high: np.ndarray
    note: str


def locate(value: Any, folder: Path, allow_outside: bool) -> Path:
    """The map file a scene's ``file`` field names, relative to the scene's folder (and, unless allowed, in it)."""
    if not isinstance(value, str) or not value.strip():
        raise _FieldError("file", f"expected a non-empty string, got {_show(value)}")
    file = folder / value
    if not allow_outside and not file.resolve().is_relative_to(folder.resolve()):
        raise _FieldError(
            "file",
            f"map file {_show(value)} is outside the scene's folder {folder.resolve()}; "
            "move it beside the scene or pass --allow-outside-mesh",
        )
    if not file.is_file():
        raise _FieldError("file", f"map file not found: {file}")
    return file


# ---------------------------------------------------------------------------
# OctoMap
# ---------------------------------------------------------------------------


def read_octomap(path: Path, unknown: str = UNKNOWN[0]) -> VoxelBoxes:
    """The occupied leaves of an OctoMap file (and its unknown space with ``unknown = "occupied"``).

    Parameters
    ----------
    path : Path
        A ``.bt`` (binary: occupied or free) or ``.ot`` (full, ``id OcTree``) file.
    unknown : {"free", "occupied"}
        How the unknown space inside the known leaves' bounding box counts.

    Raises
    ------
    SceneError
        (``_FieldError`` of the field ``file``) pyoctomap missing, the file not an OctoMap tree,
        truncated, or without occupied cells.
    """
    octomap = _pyoctomap()
    kind = _header(path)
    with _native_stderr() as said:
        if kind == "binary":
            tree = octomap.OcTree(0.1)
            ok = tree.readBinary(str(path))
        else:
            tree = octomap.OcTree(0.1).read(str(path))
            ok = tree is not None
    if not ok:
        why = "; ".join(line.removeprefix("ERROR: ") for line in said if line.strip()) or "pyoctomap refused it"
        raise _FieldError("file", f"cannot read OctoMap file {path}: {_one_line(why)}")
    resolution = float(tree.getResolution())
    centres, depths, occupied = _leaves(tree)
    keys = _keys(centres, depths, resolution)
    low, high = _corners(keys, depths, resolution)
    note = f"{resolution:g} m leaves"
    if unknown == "occupied" and len(keys):
        extra = _unknown_cubes(keys, depths, resolution, low.min(axis=0), high.max(axis=0))
        low, high = np.vstack([low[occupied], extra[0]]), np.vstack([high[occupied], extra[1]])
        note += f", with {len(extra[0]):,} cubes of unknown space counted occupied"
    else:
        low, high = low[occupied], high[occupied]
        note += ", unknown space free"
    if not len(low):
        raise _FieldError("file", f"{path} has no occupied leaves ({len(keys):,} leaves, all free)")
    return VoxelBoxes(low, high, note)


def _leaves(tree: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Centres (float32 as OctoMap keeps them), depths and occupancy of the tree's leaves."""
    occupied = tree.isNodeOccupied
    xyz, depth, state = array("d"), array("l"), array("b")
    for leaf in tree.begin_leafs():
        xyz.extend(leaf.getCoordinate())
        depth.append(leaf.getDepth())
        state.append(bool(occupied(leaf)))
    return (
        np.frombuffer(xyz).reshape(-1, 3),
        np.frombuffer(depth, dtype=np.int64),
        np.frombuffer(state, dtype=np.int8).astype(bool),
    )


def _pyoctomap() -> Any:
    try:
        import pyoctomap
    except ImportError:
        raise _FieldError(
            "file", "reading OctoMap files needs pyoctomap, of the optional extra maps: pip install 'kat_ompl[maps]'"
        ) from None
    return pyoctomap


def _header(path: Path) -> str:
    """``"binary"`` or ``"full"``, after checking the header OctoMap writes (its first line, ``id``, ``data``)."""
    try:
        with open(path, "rb") as f:
            head = f.read(4096)
    except OSError as exc:
        raise _FieldError("file", f"cannot read map file {path}: {exc.strerror or exc}") from None
    lines = head.split(b"\n")
    kind = _HEADERS.get(lines[0].rstrip(b"\r"))
    if kind is None:
        raise _FieldError(
            "file", f"{path} is not an OctoMap file (its first line is not '# Octomap OcTree binary file' or '# ...')"
        )
    fields = dict(line.split(b" ", 1) for line in lines[1:] if b" " in line and not line.startswith(b"#"))
    if b"data" not in (line.strip() for line in lines[1:]):
        raise _FieldError("file", f"{path}: the OctoMap header has no 'data' line")
    tree_id = fields.get(b"id", b"").strip().decode(errors="replace")
    if kind == "full" and tree_id != "OcTree":
        raise _FieldError(
            "file",
            f"{path} holds an OctoMap {tree_id or 'tree without id'}; .ot files are read for OcTree only (use .bt)",
        )
    return kind


def _keys(centres: np.ndarray, depths: np.ndarray, resolution: float) -> np.ndarray:
    """OctoMap's integer keys of nodes at their depths (``0 .. 2^depth - 1`` per axis), from their float32 centres.

    At depth ``d`` a node's centre is ``(k + 1/2 - 2^(d-1)) size`` for the key ``k``; the root's key is 0.
    """
    size = resolution * np.exp2(_MAX_TREE_DEPTH - depths)[:, None]
    return np.floor(centres / size + np.exp2(depths - 1)[:, None]).astype(np.int64)


def _corners(keys: np.ndarray, depths: np.ndarray, resolution: float) -> tuple[np.ndarray, np.ndarray]:
    """Low and high corners [m] of the cubes of keys at depths: integer multiples of the resolution, exact."""
    step = (1 << (_MAX_TREE_DEPTH - depths))[:, None]
    half = 1 << (_MAX_TREE_DEPTH - 1)
    return (keys * step - half) * resolution, ((keys + 1) * step - half) * resolution


def _unknown_cubes(
    keys: np.ndarray, depths: np.ndarray, resolution: float, box_low: np.ndarray, box_high: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The cubes no node of the tree covers (unknown space), cut to the box ``box_low`` .. ``box_high`` [m].

    The inner nodes are the leaves' ancestors, found level by level from the deepest up; a child of an
    inner node that is neither a leaf nor an inner node is unknown.
    """
    lows, highs = [], []
    codes = _codes(keys)
    inner = np.zeros(0, dtype=np.int64)  # codes of the inner nodes one level down, found so far
    for depth in range(_MAX_TREE_DEPTH, 0, -1):
        known = np.union1d(codes[depths == depth], inner)
        parents = np.unique((known >> 1) & _HALVES)  # a key halved on each axis: the parent's
        children = ((parents << 1)[:, None] | _OCTANT_CODES[None, :]).ravel()
        at = np.minimum(np.searchsorted(known, children), len(known) - 1)
        missing = _decoded(children[known[at] != children])
        low, high = _corners(missing, np.full(len(missing), depth), resolution)
        lows.append(np.maximum(low, box_low))
        highs.append(np.minimum(high, box_high))
        inner = parents
    low, high = np.vstack(lows), np.vstack(highs)
    inside = (high > low).all(axis=1)
    return low[inside], high[inside]


def _codes(keys: np.ndarray) -> np.ndarray:
    """One int64 per key of one depth, 16 bits an axis (x, y, z from the high bits down)."""
    return (keys[:, 0] << 32) | (keys[:, 1] << 16) | keys[:, 2]


def _decoded(codes: np.ndarray) -> np.ndarray:
    """The keys of :func:`_codes`."""
    return np.column_stack([codes >> 32, (codes >> 16) & 0xFFFF, codes & 0xFFFF])


_HALVES = (0x7FFF << 32) | (0x7FFF << 16) | 0x7FFF
"""After a right shift of a code by one, the bits of the three halved keys."""
_OCTANT_CODES = _codes(np.array([[i >> 2 & 1, i >> 1 & 1, i & 1] for i in range(8)], dtype=np.int64))
"""Codes of a node's eight children, less twice its own code."""


@contextlib.contextmanager
def _native_stderr() -> Iterator[list[str]]:
    """The lines native code writes to the process's stderr inside the block, kept from the terminal.

    OctoMap reports a bad file on ``std::cerr`` and returns false; its words go into the one-line error.
    """
    said: list[str] = []
    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile() as tmp:
        os.dup2(tmp.fileno(), 2)
        try:
            yield said
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            tmp.seek(0)
            said.extend(tmp.read().decode(errors="replace").splitlines())


# ---------------------------------------------------------------------------
# Point clouds
# ---------------------------------------------------------------------------


def read_points(path: Path, voxel: float) -> VoxelBoxes:
    """The occupied voxels of a point cloud file, merged eight to one where they fill a cube of twice the size.

    Parameters
    ----------
    path : Path
        ``.npy`` (an ``(n, 3)`` array), ``.ply`` (its vertices) or ``.pcd`` (fields ``x y z``, ``DATA``
        ``ascii`` or ``binary``).
    voxel : float
        Edge of the grid's cubes [m], > 0.
    """
    suffix = path.suffix.lower()
    if suffix not in POINT_FORMATS:
        raise _FieldError("file", f"{path}: expected a point cloud file ({', '.join(POINT_FORMATS)})")
    try:
        points = {".npy": _npy_points, ".ply": _ply_points, ".pcd": _pcd_points}[suffix](path)
    except _FieldError:
        raise
    except Exception as exc:  # noqa: BLE001 - numpy and trimesh raise many types for unreadable files
        raise _FieldError("file", f"cannot read points from {path}: {_one_line(exc)}") from None
    points = points[np.isfinite(points).all(axis=1)]
    if not len(points):
        raise _FieldError("file", f"{path} has no finite points")
    level, cells = _merged(np.unique(np.floor(points / voxel).astype(np.int64), axis=0))
    size = voxel * np.exp2(level)[:, None]
    merged = f", merged into {len(cells):,} boxes" if len(cells) < len(points) else ""
    return VoxelBoxes(cells * size, (cells + 1) * size, f"{len(points):,} points in {voxel:g} m voxels{merged}")


def _merged(cells: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Levels and indices of the cubes left after merging eight siblings into their parent, repeatedly.

    A cube of level ``l`` and index ``k`` spans ``k 2^l .. (k + 1) 2^l`` voxels on each axis.
    """
    levels, done = [], []
    level = 0
    while len(cells):
        parents, group, counts = np.unique(cells >> 1, axis=0, return_inverse=True, return_counts=True)
        full = counts[group.ravel()] == 8
        levels.append(np.full(int((~full).sum()), level))
        done.append(cells[~full])
        cells = parents[counts == 8]
        level += 1
    return np.concatenate(levels), np.concatenate(done)


def _npy_points(path: Path) -> np.ndarray:
    data = np.load(path, allow_pickle=False)
    if data.ndim != 2 or data.shape[1] != 3 or not np.issubdtype(data.dtype, np.number):
        raise _FieldError(
            "file", f"{path}: expected an (n, 3) array of numbers, got {data.dtype} of shape {data.shape}"
        )
    return data.astype(float)


def _ply_points(path: Path) -> np.ndarray:
    loaded = trimesh.load(path, process=False)
    vertices = getattr(loaded, "vertices", None)
    if vertices is None or not len(vertices):
        raise _FieldError("file", f"{path} has no vertices (points)")
    return np.asarray(vertices, dtype=float)


_PCD_TYPES = {("F", 4): "f4", ("F", 8): "f8", ("I", 1): "i1", ("I", 2): "i2", ("I", 4): "i4", ("I", 8): "i8"}
_PCD_TYPES |= {("U", 1): "u1", ("U", 2): "u2", ("U", 4): "u4", ("U", 8): "u8"}


def _pcd_points(path: Path) -> np.ndarray:
    """The x, y, z of a PCD file (PCL's format), ``DATA ascii`` or ``binary``."""
    raw = path.read_bytes()
    header: dict[str, list[str]] = {}
    offset = 0
    while "DATA" not in header:
        end = raw.find(b"\n", offset)
        if end < 0:
            raise _FieldError("file", f"{path}: the PCD header has no DATA line")
        words = raw[offset:end].decode("ascii", errors="replace").split()
        offset = end + 1
        if words and not words[0].startswith("#"):
            header[words[0].upper()] = words[1:]
    names = header.get("FIELDS", [])
    if not {"x", "y", "z"} <= set(names):
        raise _FieldError("file", f"{path}: the PCD fields {' '.join(names) or '(none)'} have no x, y and z")
    sizes, types = header.get("SIZE", []), header.get("TYPE", [])
    counts = header.get("COUNT", ["1"] * len(names))
    if not len(names) == len(sizes) == len(types) == len(counts):
        raise _FieldError("file", f"{path}: the PCD header's FIELDS, SIZE, TYPE and COUNT differ in length")
    try:
        dtype = np.dtype(
            [(n, _PCD_TYPES[t, int(s)], (int(c),)) for n, s, t, c in zip(names, sizes, types, counts, strict=True)]
        )
        total = int(header["POINTS"][0]) if "POINTS" in header else int(header["WIDTH"][0]) * int(header["HEIGHT"][0])
    except (KeyError, ValueError, IndexError):
        raise _FieldError("file", f"{path}: unreadable PCD header (SIZE, TYPE, COUNT, POINTS)") from None
    mode = (header["DATA"] or ["?"])[0].lower()
    if mode == "ascii":
        values = np.loadtxt(raw[offset:].decode("ascii").splitlines(), ndmin=2)
        columns = np.cumsum([0] + [int(c) for c in counts[:-1]])
        return values[:, [columns[names.index(axis)] for axis in "xyz"]].astype(float)
    if mode != "binary":
        raise _FieldError("file", f"{path}: PCD DATA {mode} is not read; save the cloud as ascii or binary")
    if len(raw) - offset < total * dtype.itemsize:
        raise _FieldError("file", f"{path}: {total:,} points announced, {len(raw) - offset:,} bytes of data")
    data = np.frombuffer(raw, dtype=dtype, count=total, offset=offset)
    return np.column_stack([data[axis][:, 0] for axis in "xyz"]).astype(float)
