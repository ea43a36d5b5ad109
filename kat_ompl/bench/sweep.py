"""A benchmark sweep: its runs, where they go (local processes or a Dask cluster), resuming, the outputs.

Layout of the output folder ``OUT``:

``sweep.json``
    What the sweep is (scene files and their SHA-256, planners, runs, time, seed, mode); a
    folder holding another sweep is never written into.
``runs/<scene>/<planner>/run_NNNN.json``
    One finished run (:func:`~kat_ompl.bench.runner.run_one`'s result and the run's console
    text), written atomically as it arrives: what ``--resume`` keeps.
``logs/<scene>.log``
    OMPL's benchmark log of the scene, merged from its runs' logs (:mod:`.logs`).
``console/<scene>/<planner>/run_NNNN.console``
    OMPL's console output of each run.
``benchmark.db``
    The Planner Arena database (:mod:`.database`).
``runs.csv``, ``summary.csv``, ``summary.md``, ``planner_settings.csv``, ``plots/*.png``
    :mod:`.report`.

Every output but ``runs/`` is rebuilt from ``runs/`` at the end of each
invocation, so a resumed sweep gives the same files as an uninterrupted one.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import re
import shutil
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor, as_completed
from pathlib import Path
from typing import Any

from ..errors import KATError
from ..files import remove_stale_temporaries, write_atomic
from ..setup import control_setup, geometric_setup
from ..world.scene import load_scene
from .database import build_database
from .defaults import DEFAULT_PLANNERS
from .logs import format_log, merge_logs, parse_log
from .report import (
    SUMMARY_COLUMNS,
    angle_sweeps,
    plot_angle_sweep,
    plot_scene,
    summarize,
    summary_markdown,
    write_csv,
)
from .results import ExperimentRuns, run_row
from .runner import RunSpec, allow_runs, failure, make_planner, run_isolated, run_shard, stop_runs

__all__ = [
    "CONNECT_TIMEOUT",
    "MAX_SEED",
    "SHARDS_PER_THREAD",
    "SceneEntry",
    "Sweep",
    "SweepOutcome",
    "connect",
    "load_finished",
    "prepare_out",
    "run_file",
    "run_sweep",
    "shards",
    "slug",
    "write_outputs",
]


MAX_SEED = 2**31 - 1
SHARDS_PER_THREAD = 2
"""A Dask sweep is cut into this many shards per worker thread of the cluster."""
CONNECT_TIMEOUT = 20
"""Seconds to wait for the Dask scheduler."""


def slug(name: str) -> str:
    """A scene or planner name as a file name."""
    return re.sub(r"[^\w.+-]", "_", name)


@dataclasses.dataclass(frozen=True)
class SceneEntry:
    """A scene of a sweep: absolute path, name, SHA-256 of the file, largest window angle [deg] or ``None``."""

    path: str
    name: str
    sha256: str
    window_angle_deg: float | None

    @classmethod
    def from_file(cls, path: str | Path, allow_outside_mesh: bool = False) -> SceneEntry:
        """Load and validate a scene file (``SceneError`` if it is missing or malformed).

        Mesh files outside the scene's folder are refused unless ``allow_outside_mesh``.
        """
        scene = load_scene(path, allow_outside_mesh=allow_outside_mesh)
        angles = [abs(w.angle_deg) for w in scene.windows]
        digest = hashlib.sha256(Path(path).read_bytes()).hexdigest()
        return cls(str(Path(path).resolve()), scene.name, digest, max(angles) if angles else None)


@dataclasses.dataclass(frozen=True)
class Sweep:
    """Every run of a benchmark: scenes x planners x runs. Build it with :meth:`create`."""

    scenes: tuple[SceneEntry, ...]
    planners: tuple[str, ...]
    runs: int
    time: float
    seed: int
    holonomic: bool
    fly: int = 0
    disturbance: str = ""
    disturbance_values: tuple[tuple[str, Any], ...] = ()

    @classmethod
    def create(
        cls,
        scenes: Sequence[str | Path],
        planners: Sequence[str] | None = None,
        runs: int = 10,
        time: float = 60.0,
        seed: int = 1,
        holonomic: bool = False,
        allow_outside_mesh: bool = False,
        fly: int = 0,
        disturbance: str = "indoor",
    ) -> Sweep:
        """Validate a sweep's arguments.

        Parameters
        ----------
        scenes : sequence of path
            Scene files, with distinct scene names.
        planners : sequence of str, optional
            Names of :data:`~kat_ompl.bench.runner.CONTROL_PLANNERS` (or of
            :data:`~kat_ompl.bench.runner.HOLONOMIC_PLANNERS` when ``holonomic``); default
            :data:`~kat_ompl.bench.defaults.DEFAULT_PLANNERS`. Each is constructed once on the first
            scene, so a planner the bindings cannot construct is refused here.
        runs : int
            Runs per scene and planner, >= 1.
        time : float
            Time limit per run [s], > 0.
        seed : int
            Run ``i`` seeds OMPL's generator with ``seed + i``; >= 1.
        holonomic : bool
            The geometric problem of ``geometric_setup`` instead of the control problem.
        allow_outside_mesh : bool
            Accept scenes whose mesh files lie outside their folder (the runs then load them as they are).
        fly : int
            Closed-loop trials of each verified KAT path (0: none; needs RotorPy).
        disturbance : str
            With ``fly``: a disturbance model of ``kat fly`` (name or TOML file).

        Raises
        ------
        KATError
            Naming the bad argument by its command-line flag.
        """
        if runs < 1:
            raise KATError(f"--runs: must be >= 1, got {runs}")
        if not time > 0 or time == float("inf"):
            raise KATError(f"--time: must be a finite number > 0, got {time}")
        if not 1 <= seed <= MAX_SEED - runs + 1:
            raise KATError(f"--seed: must be in [1, {MAX_SEED - runs + 1}] for {runs} runs, got {seed}")
        if not scenes:
            raise KATError("no scene given")
        if fly < 0:
            raise KATError(f"--fly: must be >= 0, got {fly}")
        if fly and holonomic:
            raise KATError("--fly: executes control paths; it cannot be used with --holonomic")
        values: tuple[tuple[str, Any], ...] = ()
        if fly:
            from ..sim.disturbances import NAMED, load_disturbance
            from ..sim.vehicle import import_rotorpy

            _, model = load_disturbance(disturbance)
            import_rotorpy()
            if disturbance not in NAMED:  # a file: the runs (and a cluster's workers) read it at this path
                disturbance = str(Path(disturbance).resolve())
            values = tuple(model.as_dict().items())
        else:
            disturbance = ""
        names = list(planners) if planners is not None else list(DEFAULT_PLANNERS[holonomic])
        for name in names:
            if not name or names.count(name) > 1:
                raise KATError(f"--planners: {'an empty name' if not name else repr(name) + ' given twice'}")
        entries = tuple(SceneEntry.from_file(s, allow_outside_mesh) for s in scenes)
        seen: dict[str, str] = {}
        for e in entries:
            if slug(e.name) in seen:
                raise KATError(f"scenes {seen[slug(e.name)]} and {e.path} have the same name {e.name!r}")
            seen[slug(e.name)] = e.path
        first = load_scene(entries[0].path, allow_outside_mesh=True)  # checked just above
        si = (geometric_setup(first) if holonomic else control_setup(first)).getSpaceInformation()
        for name in names:
            make_planner(name, si, holonomic)
        return cls(entries, tuple(names), runs, float(time), seed, holonomic, fly, disturbance, values)

    def specs(self) -> list[RunSpec]:
        """Every run, by scene, planner, run index: the order of the merged logs."""
        return [
            RunSpec(s.path, s.name, p, i, self.seed, self.time, self.holonomic, *self._fly_of(p))
            for s in self.scenes
            for p in self.planners
            for i in range(self.runs)
        ]

    def _fly_of(self, planner: str) -> tuple[int, str]:
        """``(fly, disturbance)`` of a planner's runs: only KAT's paths are flown."""
        return (self.fly, self.disturbance) if self.fly and planner == "kat" else (0, "")

    def identity(self) -> dict[str, Any]:
        """What ``sweep.json`` holds: equal for a sweep and its resumption."""
        return {
            "scenes": [dataclasses.asdict(s) for s in self.scenes],
            "planners": list(self.planners),
            "runs": self.runs,
            "time": self.time,
            "seed": self.seed,
            "holonomic": self.holonomic,
        } | (
            {"fly": {"trials": self.fly, "disturbance": self.disturbance, "values": dict(self.disturbance_values)}}
            if self.fly
            else {}
        )


@dataclasses.dataclass
class SweepOutcome:
    """What :func:`run_sweep` did.

    Attributes
    ----------
    total : int
        Runs in the sweep.
    reused : int
        Runs already finished in ``OUT`` (resumed).
    ran : int
        Runs finished now.
    failures : list of str
        ``"<run>: <why>"`` for every run that gave no result (left for ``--resume``).
    summary_markdown : str
        The summary table (empty if no run has finished).
    """

    total: int
    reused: int = 0
    ran: int = 0
    failures: list[str] = dataclasses.field(default_factory=list)
    summary_markdown: str = ""


def run_file(out: Path, kind: str, spec: RunSpec) -> Path:
    """The file of one run: ``kind`` ``"runs"`` (its result, ``.json``) or ``"console"`` (``.console``)."""
    suffix = ".json" if kind == "runs" else f".{kind}"
    return out / kind / slug(spec.scene_name) / slug(spec.planner) / f"run_{spec.run:04d}{suffix}"


def prepare_out(out: Path, sweep: Sweep, resume: bool) -> None:
    """Create ``out`` for ``sweep``, or check that it holds the same sweep when resuming.

    Raises
    ------
    KATError
        If ``out`` holds a different sweep or other files, or holds this sweep without ``resume``.
    """
    marker = out / "sweep.json"
    identity = sweep.identity()
    if out.exists() and not out.is_dir():
        raise KATError(f"--out {out}: exists and is not a folder")
    if marker.exists():
        try:
            old = json.loads(marker.read_text())
        except (OSError, ValueError) as exc:
            raise KATError(f"--out {out}: cannot read {marker.name}: {exc}") from None
        if old != identity:
            differ = [k for k in identity if old.get(k) != identity[k]] or ["format"]
            raise KATError(
                f"--out {out} holds a different sweep (differs in {', '.join(differ)}): "
                "choose another folder or repeat that sweep's arguments"
            )
        if not resume:
            raise KATError(
                f"--out {out} already holds this sweep: pass --resume to finish it, or choose another folder"
            )
    elif out.exists() and any(out.iterdir()):
        raise KATError(f"--out {out}: the folder is not empty and holds no kat bench sweep")
    try:
        out.mkdir(parents=True, exist_ok=True)
        write_atomic(marker, json.dumps(identity, indent=1) + "\n")
    except OSError as exc:
        raise KATError(f"--out {out}: cannot write there: {exc.strerror or exc}") from None
    shutil.rmtree(out / "tmp", ignore_errors=True)  # work folders of runs cut off by an interruption
    remove_stale_temporaries(out, recursive=True)  # files whose writer was killed (benchmark.db, runs, ...)


def load_finished(out: Path, specs: Sequence[RunSpec]) -> dict[RunSpec, dict[str, Any]]:
    """The results already in ``out/runs`` for these specs (unreadable or foreign files are ignored)."""
    done = {}
    for spec in specs:
        path = run_file(out, "runs", spec)
        try:
            result = json.loads(path.read_text())
        except (OSError, ValueError):
            continue
        if result.get("spec") == spec.as_dict() and "record" in result:
            done[spec] = result
    return done


def _hms(seconds: float) -> str:
    s = int(round(seconds))
    return f"{s // 3600}:{s // 60 % 60:02d}:{s % 60:02d}"


def _verdict(result: dict[str, Any]) -> str:
    if "error" in result:
        return f"FAILED: {result['error']}"
    record = result["record"]
    if record["verified"]:
        fly = result.get("fly")
        flown = f", flown: {fly['passed']}/{fly['trials']} trials passed ({fly['disturbance']})" if fly else ""
        return f"verified, {record['time']:.2f} s{flown}"
    if record["ompl_solved"]:
        return f"solved by OMPL but rejected: {record['verify_reason']}"
    return f"not solved ({record['ompl_status']})"


Sink = Callable[[dict[str, Any]], None]


def _run_local(pending: Sequence[RunSpec], workers: int, workroot: Path, sink: Sink) -> None:
    """Run the specs in local processes; on an interruption kill the runs in flight and start no more."""
    allow_runs()
    with ThreadPoolExecutor(max_workers=workers) as pool:
        futures = {pool.submit(run_isolated, spec, workroot): spec for spec in pending}
        try:
            for fut in as_completed(futures):
                try:
                    result = fut.result()
                except Exception as exc:  # noqa: BLE001 (the run is reported and left for --resume)
                    result = failure(futures[fut], f"{type(exc).__name__}: {exc}")
                sink(result)
        except BaseException:
            for fut in futures:
                fut.cancel()
            stop_runs()
            raise


def shards(specs: Sequence[RunSpec], count: int) -> list[list[RunSpec]]:
    """Deal ``specs`` round-robin into at most ``count`` non-empty shards (planners mix, loads even out)."""
    count = max(1, min(count, len(specs)))
    return [list(specs[i::count]) for i in range(count)]


def connect(address: str) -> Any:
    """A ``dask.distributed.Client`` of the scheduler at ``address``.

    Raises
    ------
    KATError
        If Dask is not installed or the scheduler cannot be reached.
    """
    try:
        from dask.distributed import Client
    except ImportError:
        raise KATError("--scheduler needs Dask: pip install 'dask[distributed]' (or 'kat_ompl[cluster]')") from None
    try:
        return Client(address, timeout=f"{CONNECT_TIMEOUT}s")
    except (OSError, TimeoutError, ValueError) as exc:
        raise KATError(f"--scheduler {address}: cannot connect: {exc}") from None


def _run_dask(client: Any, pending: Sequence[RunSpec], sink: Sink) -> None:
    from dask.distributed import as_completed as dask_completed

    threads = sum(client.nthreads().values()) or 1
    futures = {
        client.submit(run_shard, shard, pure=False): shard for shard in shards(pending, SHARDS_PER_THREAD * threads)
    }
    for fut in dask_completed(futures):
        try:
            results = fut.result()
        except Exception as exc:  # noqa: BLE001 (a lost worker: its runs are left for --resume)
            results = [failure(spec, f"the Dask task failed: {type(exc).__name__}: {exc}") for spec in futures[fut]]
        for result in results:
            sink(result)


def run_sweep(
    sweep: Sweep,
    out: Path,
    workers: int = 1,
    scheduler: str | None = None,
    resume: bool = False,
    progress: Callable[[str], None] = lambda line: None,
) -> SweepOutcome:
    """Run the unfinished runs of ``sweep`` into ``out``, then rebuild every output from all finished runs.

    Parameters
    ----------
    sweep : Sweep
    out : Path
        Output folder (see the module's docstring).
    workers : int
        Local run processes at a time (ignored with ``scheduler``).
    scheduler : str, optional
        Address of a Dask distributed scheduler; the runs go to its workers in shards.
    resume : bool
        Continue the sweep already in ``out``.
    progress : callable
        Receives one line per finished run: runs done / total, elapsed, estimate left, the verdict.
    """
    if workers < 1:
        raise KATError(f"--workers: must be >= 1, got {workers}")
    client = connect(scheduler) if scheduler is not None else None
    try:
        return _run_sweep(sweep, out, workers, client, resume, progress)
    finally:
        if client is not None:
            client.close()


def _run_sweep(
    sweep: Sweep, out: Path, workers: int, client: Any, resume: bool, progress: Callable[[str], None]
) -> SweepOutcome:
    prepare_out(out, sweep, resume)
    specs = sweep.specs()
    done = load_finished(out, specs)
    outcome = SweepOutcome(total=len(specs), reused=len(done))
    pending = [s for s in specs if s not in done]
    t0 = time.monotonic()

    def sink(result: dict[str, Any]) -> None:
        spec = RunSpec.from_dict(result["spec"])
        if "error" in result:
            outcome.failures.append(f"{spec.label}: {result['error']}")
        else:
            path = run_file(out, "runs", spec)
            path.parent.mkdir(parents=True, exist_ok=True)
            write_atomic(path, json.dumps(result))
            done[spec] = result
        outcome.ran += "error" not in result
        finished = outcome.ran + len(outcome.failures)
        elapsed = time.monotonic() - t0
        left = elapsed / finished * (len(pending) - finished)
        progress(
            f"kat bench: {outcome.reused + finished}/{outcome.total} runs, elapsed {_hms(elapsed)}, "
            f"about {_hms(left)} left; {spec.label}: {_verdict(result)}"
        )

    if pending:
        try:
            if client is not None:
                _run_dask(client, pending, sink)
            else:
                _run_local(pending, workers, out / "tmp", sink)
        finally:  # also when interrupted: the runs' work folders are gone with them
            shutil.rmtree(out / "tmp", ignore_errors=True)
    if done:
        outcome.summary_markdown = write_outputs(out, sweep, done)
    return outcome


def write_outputs(out: Path, sweep: Sweep, done: dict[RunSpec, dict[str, Any]]) -> str:
    """Rebuild logs, console files, database, CSVs, Markdown and plots from the finished runs.

    Returns
    -------
    str
        The summary as Markdown.
    """
    experiments, logfiles = [], []
    for scene in sweep.scenes:
        results = [done[s] for s in sweep.specs() if s.scene == scene.path and s in done]
        if not results:
            continue
        logs = [parse_log(r["log"], f"the log of {RunSpec.from_dict(r['spec']).label}") for r in results]
        logfile = out / "logs" / f"{slug(scene.name)}.log"
        logfile.parent.mkdir(exist_ok=True)
        merged = merge_logs(logs, sweep.seed, sweep.runs)
        prefix = "geometric_" if sweep.holonomic else "control_"  # how Benchmark names planners in its log
        settings = {prefix + r["planner_name"]: r["settings"] for r in results if r.get("settings")}
        for planner in merged.planners:
            planner.add_parameters(settings.get(planner.name, {}))
        write_atomic(logfile, format_log(merged))
        for r in results:
            path = run_file(out, "console", RunSpec.from_dict(r["spec"]))
            path.parent.mkdir(parents=True, exist_ok=True)
            write_atomic(path, r.get("console", ""))
        experiments.append(ExperimentRuns(scene.name, scene.window_angle_deg, results))
        logfiles.append(logfile)
    build_database(out / "benchmark.db", logfiles, experiments)
    rows = [run_row(exp, r) for exp in experiments for r in exp.results]
    write_csv(out / "runs.csv", rows)
    summary = summarize(rows)
    write_csv(out / "summary.csv", summary, SUMMARY_COLUMNS)
    markdown = summary_markdown(summary)
    write_atomic(out / "summary.md", markdown)
    settings = {}
    for exp in experiments:
        for r in exp.results:
            for name, value in (r.get("settings") or {}).items():
                settings.setdefault((exp.name, r["spec"]["planner"], name), value)
    write_csv(
        out / "planner_settings.csv",
        [{"scene": s, "planner": p, "name": n, "value": v} for (s, p, n), v in settings.items()],
        ("scene", "planner", "name", "value"),
    )
    plots = out / "plots"
    plots.mkdir(exist_ok=True)
    for exp in experiments:
        plot_scene(
            plots / f"{slug(exp.name)}.png", exp.name, [r for r in rows if r["scene"] == exp.name], sweep.planners
        )
    for stem, names in angle_sweeps([(e.name, e.window_angle_deg) for e in experiments]).items():
        plot_angle_sweep(
            plots / f"{slug(stem)}_angles.png",
            stem,
            [r for r in rows if r["scene"] in names],
            sweep.planners,
            sweep.holonomic,
        )
    return markdown
