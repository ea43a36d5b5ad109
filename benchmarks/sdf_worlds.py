"""Gazebo SDF worlds as one triangle mesh in metres, z up: the geometry ``benchmarks/public_buildings.py`` needs.

A Gazebo world (``.world`` or ``.sdf``) places models: inline ``<model>`` elements and ``<include>`` elements
naming a model folder (``model://NAME`` looked up in the model folders given, as ``GAZEBO_MODEL_PATH`` does;
the folder's ``model.config`` names its SDF file, else ``model.sdf``). A model holds links and nested models
(and includes); a link holds ``<collision>`` and ``<visual>`` elements, each a ``<geometry>``: ``<box>``,
``<cylinder>``, ``<sphere>`` or ``<mesh>`` (a file, with a ``<scale>``). This module reads the XML with the
standard library and gives each geometry its place in the world:

* poses (``<pose>x y z roll pitch yaw</pose>`` [m, rad], rotation Rz(yaw) Ry(pitch) Rx(roll)) compose from the
  world down: model, nested model, link, collision; an ``<include>``'s pose replaces the included model's own;
  ``relative_to`` and ``frame`` attributes naming another frame are refused (every world read here leaves them
  empty);
* a link's collision geometry is used when it has any, else its visual geometry (what the robot would touch
  in the simulator, and the visible shape where a model has no collision);
* a COLLADA file is scaled by its ``<asset><unit meter=...>`` as Gazebo does, and, as Gazebo does, its
  ``<up_axis>`` tag is not applied (the AWS hospital's meshes are tagged ``Y_UP`` but drawn z up); other
  formats are in metres;
* ``<plane>`` (an infinite ground), ``<heightmap>``, lights, actors and the ``<state>`` of a saved world are left
  out and listed in :attr:`World.skipped` (with, on request, the included models that are not there).

Meshes are read with ``kat_ompl.world.meshes.read_mesh`` (COLLADA through pycollada, the ``maps`` extra); boxes,
cylinders (24 sides) and spheres become closed trimesh solids.
"""

from __future__ import annotations

import logging
import math
import re
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import trimesh

from kat_ompl.errors import SceneError
from kat_ompl.world.meshes import read_mesh

__all__ = ["Part", "World", "collada_metres", "placed", "read_world", "world_mesh"]

CYLINDER_SECTIONS = 24
"""Sides of the prism a ``<cylinder>`` becomes."""
_SKIPPED_GEOMETRY = ("plane", "heightmap", "empty")
_SDF_ENTRY = re.compile(r"<sdf(?:\s+version\s*=\s*[\"']([^\"']*)[\"'])?[^>]*>([^<]*)</sdf>")


@dataclass(frozen=True)
class Part:
    """One geometry of a world, placed.

    Attributes
    ----------
    name : str
        Its path in the world, ``model/.../link/collision``.
    kind : str
        ``"mesh"``, ``"box"``, ``"cylinder"`` or ``"sphere"``.
    transform : np.ndarray
        (4, 4) pose of the geometry's frame in the world [m].
    size : tuple of float
        A box's edges [m]; a cylinder's radius and length [m]; a sphere's radius [m]; a mesh's scale (3 factors).
    file : Path or None
        A mesh's file.
    role : str
        ``"collision"`` or ``"visual"`` (a link without collision geometry).
    """

    name: str
    kind: str
    transform: np.ndarray
    size: tuple[float, ...]
    file: Path | None = None
    role: str = "collision"


@dataclass
class World:
    """The placed geometry of a world file, what was left out and what was read otherwise than written."""

    file: Path
    parts: list[Part] = field(default_factory=list)
    skipped: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)


def _error(file: Path, what: str) -> SceneError:
    return SceneError(f"{file}: {what}")


def _floats(file: Path, element: ET.Element, count: int) -> tuple[float, ...]:
    text = (element.text or "").split()
    try:
        values = tuple(float(v) for v in text)
    except ValueError:
        values = ()
    if len(values) != count or not all(math.isfinite(v) for v in values):
        raise _error(file, f"<{element.tag}>: expected {count} numbers, got {element.text!r}")
    return values


def _pose(file: Path, element: ET.Element | None) -> np.ndarray:
    """The (4, 4) transform of a ``<pose>`` child of ``element`` (identity without one)."""
    pose = element.find("pose") if element is not None else None
    if pose is None:
        return np.eye(4)
    for attribute in ("relative_to", "frame"):
        if pose.get(attribute):
            raise _error(file, f"<pose {attribute}={pose.get(attribute)!r}>: only poses in the parent frame are read")
    x, y, z, roll, pitch, yaw = _floats(file, pose, 6)
    transform = trimesh.transformations.euler_matrix(roll, pitch, yaw, "sxyz")
    transform[:3, 3] = (x, y, z)
    return transform


def collada_metres(file: Path) -> float:
    """Metres per unit of a COLLADA file: its ``<asset><unit meter=...>``, 1 without one."""
    try:
        for _, element in ET.iterparse(file, events=("start",)):
            tag = element.tag.rsplit("}", 1)[-1]
            if tag == "unit" and element.get("meter"):
                return _metres(file, element.get("meter", ""))
            if tag in ("library_geometries", "library_visual_scenes", "scene"):
                break
    except ET.ParseError as exc:
        raise _error(file, f"not XML: {exc}") from None
    return 1.0


def _metres(file: Path, text: str) -> float:
    try:
        metres = float(text)
    except ValueError:
        raise _error(file, f"<unit meter={text!r}>: not a number") from None
    if not metres > 0 or not math.isfinite(metres):
        raise _error(file, f"<unit meter={text!r}>: must be a number > 0")
    return metres


class _Reader:
    """Walks a world file and its included models, collecting :class:`Part` objects."""

    def __init__(self, world_file: Path, model_paths: Sequence[Path], skip_missing: bool) -> None:
        self.world = World(world_file)
        self.model_paths = list(model_paths)
        self.skip_missing = skip_missing
        self.depth = 0

    def model_folder(self, file: Path, name: str) -> Path:
        for root in self.model_paths:
            if (root / name).is_dir():
                return root / name
        where = ", ".join(str(p) for p in self.model_paths) or "no model folders given"
        raise _error(file, f"model://{name}: no such model folder in {where}")

    def resolve(self, file: Path, uri: str) -> Path:
        """The file or folder a ``model://``, ``file://`` or relative URI names (relative to ``file``'s folder)."""
        if uri.startswith("model://"):
            name, _, rest = uri[len("model://") :].partition("/")
            folder = self.model_folder(file, name)
            return folder / rest if rest else folder
        path = Path(uri[len("file://") :] if uri.startswith("file://") else uri)
        if path.is_absolute():
            return path
        # as Gazebo, a relative path is searched beside the file, then in and beside the model folders
        options = [file.parent / path, *(root.parent / path for root in self.model_paths)]
        options += [root / path for root in self.model_paths]
        found = [p for p in options if p.exists()] or [p for p in options if p.parent.is_dir()] or options
        return found[0]

    def other_case(self, file: Path, mesh_file: Path, where: str) -> Path:
        """The one file beside ``mesh_file`` whose name differs only in case (noted), else raise."""
        same = [p for p in mesh_file.parent.glob("*") if p.name.lower() == mesh_file.name.lower()]
        if len(same) != 1:
            raise _error(file, f"{where}: mesh file {mesh_file} not found")
        self.world.notes.append(f"{mesh_file.name}: read {same[0].name} (the name differs in case)")
        return same[0]

    def include(self, file: Path, element: ET.Element, parent: np.ndarray, prefix: str) -> None:
        uri = (element.findtext("uri") or "").strip()
        if not uri:
            raise _error(file, "<include> without <uri>")
        if uri.startswith(("http://", "https://")):  # a Gazebo Fuel model: downloaded by Gazebo, not here
            if not self.skip_missing:
                raise _error(file, f"<include> {uri}: a model on the web is not read")
            self.world.skipped.append(f"{prefix}{uri}: a model on the web")
            return
        if self.skip_missing and uri.startswith("model://"):
            name = uri[len("model://") :].partition("/")[0]
            if not any((root / name).is_dir() for root in self.model_paths):
                self.world.skipped.append(f"{prefix}{uri}: model folder not found")
                return
        folder = self.resolve(file, uri)
        sdf = folder if folder.is_file() else folder / _model_sdf(folder)
        if not sdf.exists():
            raise _error(file, f"<include> {uri}: {sdf} not found")
        try:
            root = ET.parse(sdf).getroot()
        except ET.ParseError as exc:
            raise _error(sdf, f"not XML: {exc}") from None
        if root.tag == "sdf" and root.find("model") is None and root.find("light") is not None:
            self.world.skipped.append(f"{prefix}{uri}: a light")
            return
        model = _one_model(sdf, root)
        name = (element.findtext("name") or model.get("name") or folder.name).strip()
        here = parent @ (_pose(file, element) if element.find("pose") is not None else _pose(sdf, model))
        self.model(sdf, model, here, prefix, name, posed=True)

    def model(
        self, file: Path, element: ET.Element, parent: np.ndarray, prefix: str, name: str = "", posed: bool = False
    ) -> None:
        path = f"{prefix}{name or element.get('name', '?')}"
        self.depth += 1
        if self.depth > 32:
            raise _error(file, f"{path}: models nested more than 32 deep (an include cycle?)")
        here = parent if posed else parent @ _pose(file, element)
        for child in element:
            if child.tag == "link":
                self.link(file, child, here, f"{path}/")
            elif child.tag == "model":
                self.model(file, child, here, f"{path}/")
            elif child.tag == "include":
                self.include(file, child, here, f"{path}/")
        self.depth -= 1

    def link(self, file: Path, element: ET.Element, parent: np.ndarray, prefix: str) -> None:
        path = f"{prefix}{element.get('name', '?')}"
        here = parent @ _pose(file, element)
        collisions = element.findall("collision")
        role = "collision" if collisions else "visual"
        for item in collisions or element.findall("visual"):
            self.geometry(file, item, here @ _pose(file, item), f"{path}/{item.get('name', '?')}", role)

    def geometry(self, file: Path, element: ET.Element, transform: np.ndarray, path: str, role: str) -> None:
        geometry = element.find("geometry")
        shape = next(iter(geometry), None) if geometry is not None else None
        if shape is None or shape.tag in _SKIPPED_GEOMETRY:
            self.world.skipped.append(f"{path}: {shape.tag if shape is not None else 'no geometry'}")
            return
        where = f"{path}: <{shape.tag}>"
        if shape.tag == "box":
            size = _floats(file, _child(file, shape, "size", where), 3)
            self.world.parts.append(Part(path, "box", transform, size, role=role))
        elif shape.tag == "cylinder":
            radius = _floats(file, _child(file, shape, "radius", where), 1)
            length = _floats(file, _child(file, shape, "length", where), 1)
            self.world.parts.append(Part(path, "cylinder", transform, radius + length, role=role))
        elif shape.tag == "sphere":
            radius = _floats(file, _child(file, shape, "radius", where), 1)
            self.world.parts.append(Part(path, "sphere", transform, radius, role=role))
        elif shape.tag == "mesh":
            if shape.find("submesh") is not None:
                raise _error(file, f"{where}: <submesh> is not read")
            mesh_file = self.resolve(file, (_child(file, shape, "uri", where).text or "").strip())
            if not mesh_file.is_file():
                mesh_file = self.other_case(file, mesh_file, where)
            scale_element = shape.find("scale")
            scale = _floats(file, scale_element, 3) if scale_element is not None else (1.0, 1.0, 1.0)
            self.world.parts.append(Part(path, "mesh", transform, scale, mesh_file, role))
        else:
            raise _error(file, f"{where}: this geometry is not read (box, cylinder, sphere, mesh are)")


def _one_model(file: Path, root: ET.Element) -> ET.Element:
    models = root.findall("model") if root.tag == "sdf" else [root] if root.tag == "model" else []
    if len(models) != 1:
        raise _error(file, f"expected one <model>, found {len(models)}")
    return models[0]


def _child(file: Path, element: ET.Element, tag: str, where: str) -> ET.Element:
    found = element.find(tag)
    if found is None:
        raise _error(file, f"{where}: missing <{tag}>")
    return found


def _model_sdf(folder: Path) -> str:
    """The SDF file a model folder's ``model.config`` names (the highest ``version``), else ``model.sdf``.

    The config is searched with a pattern, not parsed: some configs in the wild are not well-formed XML (a bare
    ``&``), and Gazebo reads them.
    """
    config = folder / "model.config"
    if not config.exists():
        return "model.sdf"
    named = [(_version(v), f.strip()) for v, f in _SDF_ENTRY.findall(config.read_text(errors="replace")) if f.strip()]
    return max(named)[1] if named else "model.sdf"


def _version(text: str) -> tuple[int, ...]:
    try:
        return tuple(int(v) for v in text.split("."))
    except ValueError:
        return (0,)


def read_world(world_file: Path, model_paths: Sequence[Path] = (), skip_missing: bool = False) -> World:
    """The placed geometry of a Gazebo world file.

    Parameters
    ----------
    world_file : Path
        An SDF file whose ``<sdf>`` holds one ``<world>`` (or one ``<model>``: that model alone).
    model_paths : sequence of Path
        Folders holding model folders, searched in order for ``model://NAME``.
    skip_missing : bool
        Leave out (and list in :attr:`World.skipped`) an ``<include>`` of a ``model://`` folder that none of
        ``model_paths`` holds, or of a model on the web (Gazebo Fuel), instead of raising.

    Raises
    ------
    SceneError
        One line naming the file and the element: not XML, no ``<world>``, a missing model or mesh file, a
        pose that is not 6 numbers, a geometry type not read.
    """
    try:
        root = ET.parse(world_file).getroot()
    except (OSError, ET.ParseError) as exc:
        raise _error(world_file, f"cannot read SDF: {exc}") from None
    world = root.find("world")
    reader = _Reader(world_file, model_paths, skip_missing)
    if world is None and root.find("model") is not None:  # a model's own SDF file: that model alone
        reader.model(world_file, _one_model(world_file, root), np.eye(4), "")
        return reader.world
    if world is None:
        raise _error(world_file, "no <world> or <model> element")
    for child in world:
        if child.tag == "model":
            reader.model(world_file, child, np.eye(4), "")
        elif child.tag == "include":
            reader.include(world_file, child, np.eye(4), "")
        elif child.tag in ("actor", "state"):
            reader.world.skipped.append(f"<{child.tag}>")
    return reader.world


def _solid(part: Part) -> trimesh.Trimesh:
    if part.kind == "box":
        return trimesh.creation.box(extents=part.size)
    if part.kind == "cylinder":
        return trimesh.creation.cylinder(radius=part.size[0], height=part.size[1], sections=CYLINDER_SECTIONS)
    return trimesh.creation.icosphere(subdivisions=2, radius=part.size[0])


def placed(world: World) -> list[trimesh.Trimesh]:
    """Each part of ``world`` as a triangle mesh in metres, placed in the world (mesh files read once each).

    Raises
    ------
    SceneError
        A mesh file that cannot be read (one line naming it).
    """
    logging.getLogger("trimesh").setLevel(logging.CRITICAL)  # COLLADA textures that are not there: not needed
    cache: dict[Path, trimesh.Trimesh] = {}
    pieces = []
    for part in world.parts:
        if part.file is None:
            mesh = _solid(part)
        else:
            if part.file not in cache:
                unit = collada_metres(part.file) if part.file.suffix.lower() == ".dae" else 1.0
                cache[part.file] = read_mesh(part.name, part.file, unit)
            mesh = cache[part.file].copy()
            if part.size != (1.0, 1.0, 1.0):
                mesh.apply_transform(np.diag([*part.size, 1.0]))
        mesh.apply_transform(part.transform)
        pieces.append(trimesh.Trimesh(mesh.vertices, mesh.faces, process=False))
    return pieces


def world_mesh(world: World) -> trimesh.Trimesh:
    """Every part of ``world`` as one triangle mesh in metres (:func:`placed`, concatenated).

    Raises
    ------
    SceneError
        A mesh file that cannot be read (one line naming it), or a world without parts.
    """
    if not world.parts:
        raise _error(world.file, "no geometry found (every model skipped)")
    combined = trimesh.util.concatenate(placed(world))
    assert isinstance(combined, trimesh.Trimesh)
    return combined
