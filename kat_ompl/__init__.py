"""kat_ompl: the KAT kinodynamic aggressive trajectory planner as an OMPL planner.

The public API is importable from the top: ``from kat_ompl import KAT, load_scene, control_setup``.
Names load on first use, so ``import kat_ompl`` (and ``kat --help``) stays cheap.

Layers, each importing only the ones below it (``docs/index.md``):

* ``errors``, ``options``, ``files``: exceptions, validated options, atomic writes;
* ``dynamics``: rotations, the quadrotor model, controllers, rollouts, ``S_holo*``, OMPL spaces and propagator;
* ``world``: scenes, obstacles, robot geometry, collision and clearance;
* ``problem``: OMPL problems from scenes (validity checker, ``control_setup``);
* ``planning``: how planners see a problem, path geometry, nearest neighbours, path checking;
* ``stages``: the six stages of KAT; ``planners``: ``KAT`` and ``WhitelistRRT``;
* ``io``: trajectory files; ``viz``: plots and the viewer; ``bench``: benchmarks; ``cli``: the ``kat`` command.
"""

from __future__ import annotations

import importlib
from typing import Any

__version__ = "0.2.0"

_EXPORTS = {
    "KAT": "kat_ompl.planners.kat",
    "KATOptions": "kat_ompl.planners.kat",
    "KATReport": "kat_ompl.planners.kat",
    "WhitelistRRT": "kat_ompl.planners.whitelist_rrt",
    "load_scene": "kat_ompl.world.scene",
    "Scene": "kat_ompl.world.scene",
    "control_setup": "kat_ompl.setup",
    "geometric_setup": "kat_ompl.setup",
    "SceneValidityChecker": "kat_ompl.setup",
    "check_path": "kat_ompl.toolkit.verify",
    "PathCheck": "kat_ompl.toolkit.verify",
    "status_text": "kat_ompl.toolkit.status",
    "QuadrotorModel": "kat_ompl.dynamics.model",
    "QuadrotorPropagator": "kat_ompl.dynamics.propagator",
    "ControllerGains": "kat_ompl.dynamics.controllers",
    "NearHoverSet": "kat_ompl.dynamics.near_hover",
    "KATError": "kat_ompl.errors",
    "make_state_space": "kat_ompl.dynamics.spaces",
    "make_control_space": "kat_ompl.dynamics.spaces",
    "Trajectory": "kat_ompl.io.trajectory",
    "Plan": "kat_ompl.io.trajectory",
    "read_csv": "kat_ompl.io.trajectory",
    "read_plan": "kat_ompl.io.trajectory",
    "write_plan": "kat_ompl.io.trajectory",
    "write_view": "kat_ompl.viz.viewer",
    "Pose": "kat_ompl.world.scene",
    "RobotGeometry": "kat_ompl.world.scene",
    "BoxObstacle": "kat_ompl.world.scene",
    "MeshObstacle": "kat_ompl.world.scene",
    "WallObstacle": "kat_ompl.world.scene",
    "VoxelObstacle": "kat_ompl.world.scene",
}

__all__ = ["__version__", *sorted(_EXPORTS)]


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        value = getattr(importlib.import_module(_EXPORTS[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'kat_ompl' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
