#!/usr/bin/env python3
"""KAT on a hand-built OMPL problem with a plain ``isStateValid`` function, in the style of OMPL's demos.

Nothing here uses ``control_setup``: the state and control spaces, the propagator, the
propagation step and the validity checker are set with OMPL's own calls. The validity checker is
an ordinary function that only says yes or no (no clearance, no workspace query), here built on
the geometry of ``scenes/two_walls_50.toml`` with python-fcl. KAT then plans its lead path
through the points where the robot fits in one of a few attitudes, and reports its clearance as
not certified (a yes/no checker cannot prove a margin).

Run: ``python examples/plain_checker.py [SCENE] [--time S] [--seed N]``
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from ompl import base as ob
from ompl import control as oc
from ompl import util as ou

from kat_ompl import KAT, QuadrotorModel, QuadrotorPropagator, load_scene, make_control_space, make_state_space

ROOT = Path(__file__).resolve().parent.parent


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scene", nargs="?", default=str(ROOT / "scenes" / "two_walls_50.toml"))
    ap.add_argument("--time", type=float, default=60.0)
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args()
    ou.setLogLevel(ou.LOG_WARN)
    ou.RNG.setSeed(args.seed)

    scene = load_scene(args.scene)  # only for its geometry and start/goal; the problem is built by hand
    checker = scene.collision_checker()
    model = QuadrotorModel()  # any model; KAT reads it from the propagator

    space = make_state_space(scene.bounds_low, scene.bounds_high)
    cspace = make_control_space(space, model)
    ss = oc.SimpleSetup(cspace)
    si = ss.getSpaceInformation()

    calls = [0]

    def isStateValid(state: ob.State) -> bool:  # noqa: N802 (OMPL's demo name)
        calls[0] += 1
        pose = state[0]
        r = pose.rotation()
        inside = space.satisfiesBounds(state)  # the space, not si: si holds this function (no reference cycle)
        return bool(inside and not checker.in_collision((pose.getX(), pose.getY(), pose.getZ()), (r.w, r.x, r.y, r.z)))

    ss.setStateValidityChecker(isStateValid)
    ss.setStatePropagator(QuadrotorPropagator(model))  # RK4 step: DEFAULT_INTEGRATION_STEP, 5 ms
    si.setPropagationStepSize(0.02)
    si.setMinMaxControlDuration(1, 10)
    start, goal = si.allocState(), si.allocState()
    for st, pose in ((start, scene.start), (goal, scene.goal)):
        st[0].setXYZ(*(float(v) for v in pose.position))
        q = st[0].rotation()
        q.w, q.x, q.y, q.z = (float(v) for v in pose.quaternion)
        for i in range(3):
            st[1][i] = 0.0
            st[2][i] = 0.0
    ss.setStartAndGoalStates(start, goal, scene.goal_tolerance)

    planner = KAT(si, seed=args.seed)
    ss.setPlanner(planner)
    t0 = time.perf_counter()
    status = ss.solve(args.time)
    elapsed = time.perf_counter() - t0
    r = planner.report
    print(f"status: {status.asString()}")
    print(f"planning time: {elapsed:.2f} s in {r.attempts} attempt(s), {calls[0]} isStateValid calls")
    print("stage times [s]: " + ", ".join(f"{k} {v:.2f}" for k, v in r.stage_times.items()))
    if not ss.haveExactSolutionPath():
        print(f"last failure: {r.failure}")
        return 1
    path = ss.getSolutionPath()
    print(
        f"solution: {path.getStateCount()} states, flight {r.path_duration:.2f} s, escape speeds {r.escape_speeds} m/s"
    )
    print(f"clearance: {r.clearance_statement()}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
