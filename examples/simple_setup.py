"""KAT as a drop-in planner in an ordinary OMPL script.

``control_setup`` builds an ``oc.SimpleSetup`` (quadrotor state and control
spaces, propagator, validity checker, start and goal) from a scene file; from
there on this is plain OMPL: set the planner, solve, read the solution path.

Run from the repository root (or give a scene file as the argument)::

    python examples/simple_setup.py [scenes/two_walls_50.toml]
"""

from __future__ import annotations

import sys
from pathlib import Path

from ompl import util as ou

from kat_ompl import KAT, control_setup, load_scene

SCENE = Path(__file__).resolve().parent.parent / "scenes" / "two_walls_50.toml"


def main(scene_file: str | Path = SCENE) -> int:
    """Plan ``scene_file`` with KAT through ``oc.SimpleSetup``; print the result; 0 when solved exactly."""
    ou.setLogLevel(ou.LOG_WARN)
    ou.RNG.setSeed(1)  # OMPL's generator; KAT draws its own seed from it
    ss = control_setup(load_scene(scene_file))
    ss.setPlanner(KAT(ss.getSpaceInformation()))
    status = ss.solve(60.0)
    print(f"status: {status.asString()}")
    if not (status and ss.haveExactSolutionPath()):
        return 1
    path = ss.getSolutionPath()
    duration = sum(path.getControlDuration(i) for i in range(path.getControlCount()))
    end = path.getState(path.getStateCount() - 1)
    print(f"solution: {path.getStateCount()} states, {path.getControlCount()} controls, duration {duration:.2f} s")
    x, y, z = (round(v, 2) + 0.0 for v in (end[0].getX(), end[0].getY(), end[0].getZ()))  # + 0.0: no "-0.00"
    print(f"final position: ({x:.2f}, {y:.2f}, {z:.2f}) m")
    return 0


if __name__ == "__main__":
    sys.exit(main(*sys.argv[1:]))
