"""One benchmark run in a fresh process, and a shard of such runs.

A run is one planner solving one scene once inside ``ompl.tools.Benchmark``
(run count 1), with OMPL's generator seeded with ``seed + run``. The bindings
cannot add run properties from Python (``setPostRunEvent`` sees a copy of the
run's map), so the post-run event reads the planner's state instead: OMPL's
own run properties, the solution path, which it re-checks
(:func:`kat_ompl.toolkit.verify.check_path` for control paths, validity and goal for
geometric ones) and measures, ``planner.report`` when the planner has one
(KAT) and ``planner.settings()`` when it has them (KAT, WhitelistRRT).

:func:`run_isolated` runs one :class:`RunSpec` as
``python -m kat_ompl.bench.runner SPEC RESULT`` in a private working folder
(which catches the ``.console`` file OMPL writes into the current folder) and
returns the result as a JSON-ready dict; :func:`run_shard` runs several, one
after another, and is what a Dask task executes. A run that crashes or hangs
gives a failure dict (``{"spec": ..., "error": ...}``) instead of a result.

Executed success (``kat bench --fly N``): a run whose spec has ``fly > 0`` and
whose path was verified is then flown ``fly`` times closed-loop in RotorPy
(:func:`kat_ompl.sim.execute.fly_plan`, the controller of ``kat fly``) under the
spec's disturbance, with the trial seed ``seed + run``; the result gets a
``fly`` dict (:func:`fly_record`). Only KAT's runs are flown (the sweep sets
``fly`` on them alone).
"""

from __future__ import annotations

import ctypes
import dataclasses
import json
import math
import os
import platform
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
from collections.abc import Callable, Sequence
from importlib.metadata import version
from pathlib import Path
from typing import Any

import numpy as np
from ompl import base as ob
from ompl import control as oc
from ompl import geometric as og
from ompl import tools as ot
from ompl import util as ou

from ..dynamics.model import QUATERNION, VELOCITY
from ..dynamics.rotations import tilt_angle
from ..dynamics.spaces import array_to_pose, array_to_state, pose_to_array, state_to_array
from ..errors import KATError
from ..files import Terminated, terminate_as_exception, write_atomic
from ..io.trajectory import Plan, Trajectory
from ..planners.kat import KAT
from ..planners.registry import GEOMETRIC_PLANNERS
from ..setup import control_setup, geometric_setup, hover_vector
from ..toolkit.status import status_text
from ..toolkit.verify import check_path
from ..world.scene import Scene, load_scene

__all__ = [
    "CONTROL_PLANNERS",
    "HOLONOMIC_PLANNERS",
    "PR_SET_PDEATHSIG",
    "RECORD_FIELDS",
    "RUN_TIMEOUT_EXTRA",
    "RUN_TIMEOUT_FACTOR",
    "RunSpec",
    "allow_runs",
    "check_geometric",
    "die_with_parent",
    "FLY_TIMEOUT_PER_TRIAL",
    "failure",
    "fly_record",
    "make_planner",
    "ompl_version",
    "path_figures",
    "planner_table",
    "run_isolated",
    "run_one",
    "run_shard",
    "stop_runs",
]


PlannerFactory = Callable[[Any], ob.Planner]


CONTROL_PLANNERS: dict[str, PlannerFactory] = {
    "kat": KAT,
    "rrt": oc.RRT,
    "kpiece": oc.KPIECE1,
    "est": oc.EST,
    "sst": oc.SST,
    "pdst": oc.PDST,
}
"""Planners of the kinodynamic problem (``control_setup``), by ``--planners`` name."""

HOLONOMIC_PLANNERS: dict[str, PlannerFactory] = GEOMETRIC_PLANNERS
"""Planners of the holonomic problem (``geometric_setup``, the paper's Table I), by ``--planners`` name."""

RECORD_FIELDS: dict[str, str] = {
    "ompl_status": "TEXT",
    "ompl_solved": "BOOLEAN",
    "approximate": "BOOLEAN",
    "time": "REAL",
    "verified": "BOOLEAN",
    "verify_reason": "TEXT",
    "path_states": "INTEGER",
    "path_length": "REAL",
    "path_duration": "REAL",
    "max_speed": "REAL",
    "max_tilt_deg": "REAL",
    "min_clearance": "REAL",
}
"""What :func:`run_one` records about every run, with SQLite types, in table and CSV order.

``ompl_*``, ``approximate`` and ``time`` are OMPL's run properties (status, ``solved``,
``approximate solution``, ``time`` [s]); ``verified`` whether the planner's exact solution
path passed the re-check (approximate solutions never count), ``verify_reason`` why not; the path
figures are measured on verified paths only (``min_clearance`` [m] is the smallest clearance
``check_path`` measured along a control path, certified in continuous time; empty for holonomic runs):
number of states, length of the position polyline [m], duration [s] (control paths), largest
speed [m/s] (control paths) and largest tilt from upright [deg].
"""

RUN_TIMEOUT_FACTOR = 2.0
"""A run process gets ``RUN_TIMEOUT_FACTOR * time + RUN_TIMEOUT_EXTRA`` seconds before it is killed."""
RUN_TIMEOUT_EXTRA = 300.0
FLY_TIMEOUT_PER_TRIAL = 120.0
"""A run with ``fly`` trials gets this many more seconds per trial [s]."""


def ompl_version() -> str:
    """Version of the installed ``ompl`` Python package."""
    return version("ompl")


def planner_table(holonomic: bool) -> dict[str, PlannerFactory]:
    """The planners of one mode, by ``--planners`` name."""
    return HOLONOMIC_PLANNERS if holonomic else CONTROL_PLANNERS


def make_planner(key: str, si: Any, holonomic: bool) -> ob.Planner:
    """Construct the planner named ``key`` on ``si``.

    Raises
    ------
    KATError
        If ``key`` is not a planner of the mode, or the bindings cannot construct it
        (OMPL 2.0.1's ``oc.SST`` and ``oc.PDST``: tried each time, so an upstream fix is
        picked up).
    """
    table = planner_table(holonomic)
    if key not in table:
        mode = "--holonomic" if holonomic else "the control problem (without --holonomic)"
        raise KATError(f"--planners: unknown planner {key!r} for {mode}; known: {', '.join(table)}")
    factory = table[key]
    try:
        return factory(si)
    except TypeError as exc:
        where = f"{factory.__module__.replace('._ompl', '')}.{factory.__name__}"
        raise KATError(
            f"--planners {key}: OMPL {ompl_version()}'s Python bindings cannot construct {where} ({exc})"
        ) from None


@dataclasses.dataclass(frozen=True)
class RunSpec:
    """One run of a sweep.

    Attributes
    ----------
    scene : str
        Absolute path of the scene file (a Dask worker must see it at the same path).
    scene_name : str
        The scene's name: OMPL's experiment name.
    planner : str
        Planner name of :data:`CONTROL_PLANNERS` or :data:`HOLONOMIC_PLANNERS`.
    run : int
        Run index, from 0.
    seed : int
        Base seed of the sweep; OMPL's generator gets ``seed + run``.
    time : float
        Planning time limit [s].
    holonomic : bool
        The geometric problem (``geometric_setup``) instead of the control one.
    fly : int
        Closed-loop trials of a verified path (0: none).
    disturbance : str
        With ``fly``: the disturbance model, a name of ``kat fly`` or the absolute path of a TOML file.
    """

    scene: str
    scene_name: str
    planner: str
    run: int
    seed: int
    time: float
    holonomic: bool = False
    fly: int = 0
    disturbance: str = ""

    @property
    def rng_seed(self) -> int:
        """The seed given to ``ompl.util.RNG.setSeed``."""
        return self.seed + self.run

    @property
    def label(self) -> str:
        """``scene planner run N``, for progress lines and messages."""
        return f"{self.scene_name} {self.planner} run {self.run}"

    @property
    def timeout(self) -> float:
        """Seconds the run's process gets before it is killed."""
        return RUN_TIMEOUT_FACTOR * self.time + RUN_TIMEOUT_EXTRA + FLY_TIMEOUT_PER_TRIAL * self.fly

    def as_dict(self) -> dict[str, Any]:
        """The fields as a plain dict (JSON); without ``fly`` and ``disturbance`` when ``fly`` is 0.

        (So a sweep without ``--fly`` keeps the run files of earlier versions.)
        """
        out = dataclasses.asdict(self)
        if not self.fly:
            del out["fly"], out["disturbance"]
        return out

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> RunSpec:
        """Inverse of :meth:`as_dict`."""
        return cls(**data)


def failure(spec: RunSpec, error: str) -> dict[str, Any]:
    """The result of a run that gave no result: ``{"spec": ..., "error": error}``."""
    return {"spec": spec.as_dict(), "error": error}


def _start_state(scene: Scene, si: Any, holonomic: bool) -> Any:
    """The scene's start state in the problem's space (``pdef.getStartState`` segfaults inside Benchmark)."""
    state = si.allocState()
    if holonomic:
        array_to_pose(np.concatenate([scene.start.position, scene.start.quaternion]), state)
    else:
        array_to_state(hover_vector(scene.start.position, scene.start.quaternion), state)
    return state


def check_geometric(si: ob.SpaceInformation, path: og.PathGeometric, start: Any, goal: ob.Goal) -> tuple[bool, str]:
    """Check a geometric path: starts at ``start``, valid states and motions, last state in the goal.

    Returns
    -------
    ok : bool
    reason : str
        Empty when ``ok``; else the first failure, naming the state index.
    """
    n = path.getStateCount()
    if n == 0:
        return False, "empty path"
    if si.distance(path.getState(0), start) > 1e-9:
        return False, "state 0 is not the start state"
    for i in range(n):
        state = path.getState(i)
        if not (si.satisfiesBounds(state) and si.isValid(state)):
            return False, f"state {i} is invalid or out of bounds"
    for i in range(n - 1):
        if not si.checkMotion(path.getState(i), path.getState(i + 1)):
            return False, f"the motion from state {i} to {i + 1} is invalid"
    if not goal.isSatisfied(path.getState(n - 1)):
        return False, "the last state does not satisfy the goal"
    return True, ""


def path_figures(path: Any, holonomic: bool) -> dict[str, Any]:
    """Number of states, position length [m], duration [s], largest speed [m/s] and tilt [deg] of a path.

    Duration and speed are ``None`` for a geometric path.
    """
    n = path.getStateCount()
    if holonomic:
        rows = np.array([pose_to_array(path.getState(i)) for i in range(n)])
        duration = speed = None
    else:
        rows = np.array([state_to_array(path.getState(i)) for i in range(n)])
        duration = float(sum(path.getControlDuration(k) for k in range(path.getControlCount())))
        speed = float(np.linalg.norm(rows[:, VELOCITY], axis=1).max())
    return {
        "path_states": n,
        "path_length": float(np.linalg.norm(np.diff(rows[:, :3], axis=0), axis=1).sum()),
        "path_duration": duration,
        "max_speed": speed,
        "max_tilt_deg": float(max(math.degrees(tilt_angle(r[QUATERNION])) for r in rows)),
    }


def _inspect(planner: ob.Planner, props: dict[str, str], start: Any, holonomic: bool) -> dict[str, Any]:
    """The record of one finished run (the keys of :data:`RECORD_FIELDS`)."""
    status = ob.PlannerStatus.PlannerStatusType(int(props["status ENUM"]))
    record: dict[str, Any] = dict.fromkeys(RECORD_FIELDS)
    record.update(
        ompl_status=status_text(status),
        ompl_solved=props.get("solved BOOLEAN") == "1",
        approximate=props.get("approximate solution BOOLEAN") == "1",
        time=float(props["time REAL"]),
        verified=False,
        verify_reason="no solution path",
    )
    pdef = planner.getProblemDefinition()
    if pdef.hasSolution() and not pdef.hasExactSolution():
        record.update(verify_reason="approximate solution: the planner does not claim it")
    elif pdef.hasSolution():
        si, path, goal = planner.getSpaceInformation(), pdef.getSolutionPath(), pdef.getGoal()
        if holonomic:
            ok, reason = check_geometric(si, path, start, goal)
        else:
            check = check_path(si, path, start=start, goal=goal)
            ok, reason = check.ok, check.reason
            if ok and check.certified:
                record.update(min_clearance=check.min_clearance)
        record.update(verified=ok, verify_reason=reason)
        if ok:
            record.update(path_figures(path, holonomic))
    return record


def run_one(spec: RunSpec, workdir: Path) -> dict[str, Any]:
    """Run one benchmark run in this process; OMPL's ``.console`` file goes to the current folder.

    Parameters
    ----------
    spec : RunSpec
    workdir : Path
        Folder for OMPL's log file of the run.

    Returns
    -------
    dict
        ``spec``, ``planner_name`` (OMPL's), ``log`` (the text ``Benchmark.saveResultsToFile``
        wrote), ``record`` (:data:`RECORD_FIELDS`), ``kat`` (``planner.report.as_dict()`` or
        ``None``), ``settings`` (``planner.settings()`` or ``None``) and ``host``.
    """
    ou.setLogLevel(ou.LOG_INFO)  # what the planners say goes into the run's console file
    ou.RNG.setSeed(spec.rng_seed)
    scene = load_scene(spec.scene, allow_outside_mesh=True)  # the sweep refused it unless allowed
    ss = geometric_setup(scene) if spec.holonomic else control_setup(scene)
    si = ss.getSpaceInformation()
    planner = make_planner(spec.planner, si, spec.holonomic)
    start = _start_state(scene, si, spec.holonomic)
    bench = ot.Benchmark(ss, spec.scene_name)
    bench.addPlanner(planner)
    seen: dict[str, Any] = {}

    def post_run(p: ob.Planner, run: Any) -> None:
        try:  # nothing may be raised back into OMPL's loop
            seen["record"] = _inspect(p, run.to_dict(), start, spec.holonomic)
            report = getattr(p, "report", None)
            seen["kat"] = report.as_dict() if report is not None else None
            if spec.fly and seen["record"]["verified"] and report is not None:
                traj = Trajectory.from_path(p.getProblemDefinition().getSolutionPath())
                passages = np.array(report.passage_times, dtype=float)
                seen["plan"] = Plan(traj, scene, Path(spec.scene), scene.model, passages)
        except Exception as exc:  # noqa: BLE001 (reported with the run)
            seen["error"] = f"{type(exc).__name__}: {exc}"

    bench.setPostRunEvent(post_run)
    request = ot.Request()
    request.maxTime = spec.time
    request.runCount = 1
    request.displayProgress = False
    bench.benchmark(request)
    if "error" in seen or "record" not in seen:
        raise RuntimeError(f"{spec.label}: reading the run failed: {seen.get('error', 'no post-run event')}")
    log_file = workdir / "run.log"
    bench.saveResultsToFile(str(log_file))
    settings = getattr(planner, "settings", None)
    result = {
        "spec": spec.as_dict(),
        "planner_name": planner.getName(),
        "log": log_file.read_text(),
        "record": seen["record"],
        "kat": seen["kat"],
        "settings": settings() if settings is not None else None,
        "host": platform.node(),
    }
    if "plan" in seen:
        result["fly"] = _fly(spec, seen["plan"])
    return result


def _fly(spec: RunSpec, plan: Plan) -> dict[str, Any]:
    """Fly a verified KAT path ``spec.fly`` times under ``spec.disturbance``; :func:`fly_record` of the trials."""
    from ..sim.disturbances import load_disturbance
    from ..sim.execute import default_gains, fly_plan

    name, disturbance = load_disturbance(spec.disturbance)
    results = fly_plan(plan, disturbance, spec.rng_seed, spec.fly, default_gains(disturbance))
    return fly_record(results, len(plan.scene.windows), name, spec.rng_seed)


def fly_record(results: Sequence[Any], n_windows: int, disturbance: str, seed: int) -> dict[str, Any]:
    """The ``fly`` dict of a run from its trials (:class:`kat_ompl.sim.execute.TrialResult`).

    Keys: ``disturbance`` (name), ``seed`` (of the trials), ``trials``, ``passed`` (both, or all,
    windows passed: no contact), ``rate``, ``low`` and ``high`` (95% Wilson interval), per window
    ``window<i>_passed`` of ``window<i>_attempted``, and the medians and worst of the per-trial largest
    tracking errors ``position_error_median``/``_worst`` [m], ``attitude_error_deg_median``/``_worst``.
    """
    from ..sim.summary import summarize

    s = summarize(results, n_windows)
    out: dict[str, Any] = {"disturbance": disturbance, "seed": seed, "trials": s["trials"]}
    out.update({k: s["all"][k] for k in ("passed", "rate", "low", "high")})
    for w, rate in enumerate(s["windows"], start=1):
        out[f"window{w}_passed"] = rate["passed"]
        out[f"window{w}_attempted"] = rate["attempted"]
    for key in ("position_error", "attitude_error_deg"):
        out[f"{key}_median"] = s[key]["median"]
        out[f"{key}_worst"] = s[key]["worst"]
    return out


def _last_error_line(stderr: str) -> str:
    """The last line of a run process's stderr that is not nanobind's exit-time leak report."""
    lines = [ln.strip() for ln in stderr.splitlines()]
    useful = [ln for ln in lines if ln and not ln.startswith(("nanobind:", "- ", "See https://nanobind"))]
    return useful[-1] if useful else "no message"


_LIVE: set[subprocess.Popen] = set()
"""Run processes started by :func:`run_isolated` and not finished yet."""
_LIVE_LOCK = threading.Lock()
_STOPPED = threading.Event()


def allow_runs() -> None:
    """Let :func:`run_isolated` start run processes again after :func:`stop_runs`."""
    _STOPPED.clear()


def stop_runs() -> None:
    """Kill every run process this process has running and start no more (until :func:`allow_runs`).

    ``kat bench`` calls it when it is interrupted, so no run keeps working for a
    result nobody will read; the killed runs give failure dicts.
    """
    with _LIVE_LOCK:
        _STOPPED.set()
        for proc in _LIVE:
            proc.kill()


def run_isolated(spec: RunSpec, workroot: Path | None = None) -> dict[str, Any]:
    """Run ``spec`` in a fresh Python process; return its result, with ``console`` added, or a failure.

    The run process dies with its parent: on Linux it asks the kernel for
    SIGKILL when the thread that started it ends (``prctl(PR_SET_PDEATHSIG)``),
    and it exits at once if its parent is already gone.

    Parameters
    ----------
    spec : RunSpec
    workroot : Path, optional
        Where the run's private working folder is made (default: the system's temporary folder);
        it is removed afterwards.
    """
    if workroot is not None:
        workroot.mkdir(parents=True, exist_ok=True)
    workdir = Path(tempfile.mkdtemp(prefix="kat-bench-", dir=workroot)).resolve()
    try:
        out = workdir / "result.json"
        cmd = [sys.executable, "-m", "kat_ompl.bench.runner", json.dumps(spec.as_dict()), str(out), str(os.getpid())]
        timeout = spec.timeout
        with _LIVE_LOCK:
            if _STOPPED.is_set():
                return failure(spec, "not started: the sweep was interrupted")
            proc = subprocess.Popen(
                cmd, cwd=workdir, stdout=subprocess.PIPE, stderr=subprocess.PIPE, stdin=subprocess.DEVNULL, text=True
            )
            _LIVE.add(proc)
        try:
            _, stderr = proc.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.communicate()
            return failure(spec, f"no result after {timeout:.0f} s")
        finally:
            with _LIVE_LOCK:
                _LIVE.discard(proc)
        if proc.returncode != 0 or not out.exists():
            why = "killed: the sweep was interrupted" if _STOPPED.is_set() else _last_error_line(stderr)
            return failure(spec, f"the run process exited with status {proc.returncode}: {why}")
        result = json.loads(out.read_text())
        result["console"] = "".join(p.read_text(errors="replace") for p in sorted(workdir.glob("*.console")))
        return result
    finally:
        shutil.rmtree(workdir, ignore_errors=True)


def run_shard(specs: Sequence[RunSpec], workroot: Path | None = None) -> list[dict[str, Any]]:
    """Run several specs one after another, each with :func:`run_isolated` (a Dask task's body)."""
    return [run_isolated(spec, workroot) for spec in specs]


PR_SET_PDEATHSIG = 1
"""``prctl`` option: the signal the kernel sends when the parent thread ends (linux/prctl.h)."""


def die_with_parent(parent: int) -> None:
    """Have the kernel kill this process when its parent ends; exit now if ``parent`` is gone already.

    On Linux through ``prctl(PR_SET_PDEATHSIG, SIGKILL)`` (``ctypes``); elsewhere
    only the check of the parent's pid is done.
    """
    if sys.platform.startswith("linux"):
        libc = ctypes.CDLL(None, use_errno=True)
        if libc.prctl(PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0) != 0:
            raise OSError(ctypes.get_errno(), "prctl(PR_SET_PDEATHSIG) failed")
    if os.getppid() != parent:  # the parent died before prctl took effect
        os._exit(1)


def _main(argv: list[str]) -> int:
    """``python -m kat_ompl.bench.runner SPEC_JSON RESULT_FILE [PARENT_PID]``: one run, its result as JSON.

    With ``PARENT_PID`` (as :func:`run_isolated` passes it) the process dies with
    its parent (:func:`die_with_parent`). The scene was checked by the sweep, mesh
    confinement included, so the run loads it as it is.
    """
    if len(argv) > 2:
        die_with_parent(int(argv[2]))
    spec = RunSpec.from_dict(json.loads(argv[0]))
    target = Path(argv[1])
    try:
        with terminate_as_exception():
            result = run_one(spec, target.parent)
            write_atomic(target, json.dumps(result))
    except KATError as exc:
        print(f"kat bench: error: {' '.join(str(exc).split())}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
    except Terminated:
        return 143
    return 0


if __name__ == "__main__":
    sys.exit(_main(sys.argv[1:]))
