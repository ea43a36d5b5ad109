"""``benchmarks/sdf_worlds.py``: Gazebo worlds written here become placed geometry and one mesh in metres."""

from __future__ import annotations

import importlib.util
import math
import re
import sys
from pathlib import Path

import numpy as np
import pytest
import trimesh

from kat_ompl.errors import SceneError

_SPEC = importlib.util.spec_from_file_location(
    "sdf_worlds", Path(__file__).resolve().parent.parent / "benchmarks" / "sdf_worlds.py"
)
assert _SPEC is not None and _SPEC.loader is not None
sdf = importlib.util.module_from_spec(_SPEC)
sys.modules["sdf_worlds"] = sdf
_SPEC.loader.exec_module(sdf)

SHELF = """<?xml version="1.0"?>
<sdf version="1.6"><model name="shelf">
  <pose>5 5 5 0 0 0</pose>
  <link name="body"><pose>0 2 0 0 0 0</pose>
    <collision name="c"><pose>0 0 0.5 0 0 0</pose><geometry><box><size>1 2 1</size></box></geometry></collision>
    <visual name="v"><geometry><sphere><radius>9</radius></sphere></geometry></visual>
  </link>
  <link name="lamp">
    <visual name="v"><pose>0 0 2 0 0 0</pose>
      <geometry><cylinder><radius>0.1</radius><length>0.4</length></cylinder></geometry></visual>
  </link>
</model></sdf>
"""
"""A model whose own pose the world's ``<include>`` replaces; one link with collision and visual, one visual only."""
WORLD = """<?xml version="1.0"?>
<sdf version="1.6"><world name="w">
  <model name="ground"><link name="l"><collision name="c"><geometry><plane><normal>0 0 1</normal></plane></geometry>
  </collision></link></model>
  <model name="room_1"><include><uri>model://shelf</uri><pose>1 0 0 0 0 1.5707963267948966</pose></include></model>
  <include><uri>model://chair</uri><name>chair_1</name><pose>0 0 0 0 0 0</pose></include>
  <state world_name="w"><model name="room_1"><pose>99 99 99 0 0 0</pose></model></state>
</world></sdf>
"""


def _models(tmp_path: Path) -> Path:
    """Model folders: ``shelf`` (its config names the newer of two SDF files), ``chair`` (a mesh in centimetres)."""
    root = tmp_path / "models"
    (root / "shelf").mkdir(parents=True)
    (root / "shelf" / "model.config").write_text(
        "<model><name>shelf & co</name><sdf version='1.5'>old.sdf</sdf><sdf version='1.6'>model.sdf</sdf></model>"
    )
    (root / "shelf" / "old.sdf").write_text("not read")
    (root / "shelf" / "model.sdf").write_text(SHELF)
    (root / "chair" / "meshes").mkdir(parents=True)
    dae = trimesh.creation.box(extents=(40, 40, 100)).export(file_type="dae").decode()
    dae = re.sub(r"<asset>", '<asset><unit meter="0.01" name="centimeter"/>', dae, count=1)
    (root / "chair" / "meshes" / "Chair.DAE").write_text(dae)
    (root / "chair" / "model.sdf").write_text(
        '<sdf version="1.6"><model name="chair"><link name="l"><collision name="c"><pose>3 0 0.5 0 0 0</pose>'
        "<geometry><mesh><uri>model://chair/meshes/chair.dae</uri><scale>2 1 1</scale></mesh></geometry>"
        "</collision></link></model></sdf>"
    )
    return root


def test_poses_compose_and_collision_is_preferred(tmp_path: Path) -> None:
    world_file = tmp_path / "w.world"
    world_file.write_text(WORLD)
    world = sdf.read_world(world_file, [_models(tmp_path)])
    by_name = {p.name: p for p in world.parts}
    assert sorted(by_name) == ["chair_1/l/c", "room_1/shelf/body/c", "room_1/shelf/lamp/v"]
    box = by_name["room_1/shelf/body/c"]
    # include pose (1, 0, 0, yaw 90 deg) o link (0, 2, 0) o collision (0, 0, 0.5): the model's own pose is replaced
    np.testing.assert_allclose(box.transform[:3, 3], (-1.0, 0.0, 0.5), atol=1e-12)
    assert box.kind == "box" and box.size == (1.0, 2.0, 1.0) and box.role == "collision"
    assert by_name["room_1/shelf/lamp/v"].role == "visual"  # no collision in that link: its visual
    assert any("plane" in s for s in world.skipped) and "<state>" in world.skipped
    assert world.notes == ["chair.dae: read Chair.DAE (the name differs in case)"]
    meshes = sdf.placed(world)
    chair = meshes[[p.name for p in world.parts].index("chair_1/l/c")]
    # 40 x 40 x 100 cm, x scaled by 2, centred at (3, 0, 0.5): the unit applied before the scale and the pose
    np.testing.assert_allclose(chair.bounds, [[2.6, -0.2, 0.0], [3.4, 0.2, 1.0]], atol=1e-9)
    lamp = meshes[[p.name for p in world.parts].index("room_1/shelf/lamp/v")]
    np.testing.assert_allclose(lamp.bounds[:, 2], (1.8, 2.2), atol=1e-9)
    combined = sdf.world_mesh(world)
    assert len(combined.faces) == sum(len(m.faces) for m in meshes)


def test_pose_rotation_is_roll_pitch_yaw_about_fixed_axes(tmp_path: Path) -> None:
    """Gazebo's ``<pose>`` rotation is Rz(yaw) Ry(pitch) Rx(roll): a point on x turns by pitch, then by yaw."""
    f = tmp_path / "m.sdf"
    f.write_text(
        '<sdf version="1.6"><model name="m"><pose>0 0 0 0.3 0.5 1.2</pose><link name="l"><collision name="c">'
        "<pose>1 0 0 0 0 0</pose><geometry><sphere><radius>0.1</radius></sphere></geometry></collision></link>"
        "</model></sdf>"
    )
    (part,) = sdf.read_world(f).parts  # a model's own SDF file: that model alone
    p, y = 0.5, 1.2
    np.testing.assert_allclose(
        part.transform[:3, 3], (math.cos(y) * math.cos(p), math.sin(y) * math.cos(p), -math.sin(p))
    )


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("<include><uri>model://gone</uri></include>", "model://gone: no such model folder in"),
        ('<model name="m"><pose>1 2 3</pose></model>', "<pose>: expected 6 numbers, got '1 2 3'"),
        ('<model name="m"><pose relative_to="x">0 0 0 0 0 0</pose></model>', "only poses in the parent frame"),
        (
            '<model name="m"><link name="l"><collision name="c"><geometry><mesh><uri>nothing.stl</uri></mesh>'
            "</geometry></collision></link></model>",
            "m/l/c: <mesh>: mesh file",
        ),
        (
            '<model name="m"><link name="l"><collision name="c"><geometry><capsule/></geometry></collision></link>'
            "</model>",
            "<capsule>: this geometry is not read",
        ),
    ],
)
def test_bad_worlds_fail_in_one_line_naming_file_and_element(tmp_path: Path, text: str, message: str) -> None:
    f = tmp_path / "bad.world"
    f.write_text(f'<sdf version="1.6"><world name="w">{text}</world></sdf>')
    with pytest.raises(SceneError) as caught:
        sdf.world_mesh(sdf.read_world(f, [tmp_path]))
    assert str(caught.value).startswith(str(f)) and message in str(caught.value) and "\n" not in str(caught.value)


def test_missing_and_web_models_are_skipped_on_request(tmp_path: Path) -> None:
    f = tmp_path / "w.world"
    f.write_text(
        '<sdf version="1.6"><world name="w">'
        "<include><uri>https://fuel.gazebosim.org/1.0/OpenRobotics/models/Sun</uri></include>"
        "<include><uri>model://gone</uri></include>"
        '<model name="box"><link name="l"><collision name="c"><geometry><box><size>1 1 1</size></box></geometry>'
        "</collision></link></model></world></sdf>"
    )
    with pytest.raises(SceneError, match="a model on the web is not read"):
        sdf.read_world(f, [tmp_path], skip_missing=False)
    world = sdf.read_world(f, [tmp_path], skip_missing=True)
    assert [p.name for p in world.parts] == ["box/l/c"]
    assert world.skipped == [
        "https://fuel.gazebosim.org/1.0/OpenRobotics/models/Sun: a model on the web",
        "model://gone: model folder not found",
    ]
