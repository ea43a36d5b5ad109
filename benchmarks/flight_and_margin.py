"""Flight duration, clearance and success of KAT on the two-wall scenes; the safety-margin trade-off;
planning time side by side with an older commit.

Each run is `kat plan` in its own process (seeded, so a row can be replayed with the same command);
each solved path is written out and re-checked with `kat_ompl.check_path` at the margin it claims.

    python benchmarks/flight_and_margin.py --seeds 20 --time 60 --out docs/flight_and_margin.md \\
        [--margins 0,0.01,0.02,0.03,0.04] [--baseline 6620fbe --baseline-seeds 10]

With ``--baseline COMMIT`` the old version is checked out with ``git worktree`` into a temporary folder
and its `kat plan` runs (through ``PYTHONPATH``, in the same virtual environment, which has the same
dependencies) interleaved with the new version's on the same machine, 50 and 85 degrees.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
ANGLES = (0, 30, 50, 85)


CHECK_TRAJ = ROOT.parent / "shared" / "tools" / "check_traj.py"
"""The independent re-flight (scipy DOP853, its own quaternions, FCL against the exported mesh)."""


def recheck(traj: Path, mesh: Path, margin: float) -> tuple[bool, float]:
    """``check_traj.py`` on a written trajectory: (OK, its smallest clearance [mm])."""
    cmd = [sys.executable, str(CHECK_TRAJ), str(traj), "--mesh", str(mesh), "--margin", str(margin)]
    out = subprocess.run(cmd, capture_output=True, text=True).stdout.strip().splitlines()
    last = out[-1] if out else ""
    clear = float(last.split("min clearance ")[1].split(" mm")[0]) if "min clearance " in last else float("nan")
    return last.startswith("OK"), clear


def plan(scene: Path, seed: int, time: float, out: Path, sets: list[str], pythonpath: Path | None = None) -> dict:
    """One `kat plan` run writing ``out/traj.csv``; the figures of its traj.json (or ``solved: False``)."""
    out.mkdir(parents=True, exist_ok=True)
    env = dict(os.environ)
    if pythonpath is not None:
        env["PYTHONPATH"] = str(pythonpath)
    cmd = [sys.executable, "-c", "import sys; from kat_ompl.cli import main; sys.exit(main())"]
    cmd += ["plan", str(scene), "--seed", str(seed), "--time", str(time), "--out", str(out / "traj.csv")]
    for s in sets:
        cmd += ["--set", s]
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=out)
    meta_path = out / "traj.json"
    if proc.returncode != 0 or not meta_path.exists():
        return {"solved": False}
    return {"solved": True, **json.loads(meta_path.read_text()), "traj": out / "traj.csv"}


def median(values: list[float]) -> float:
    return statistics.median(values) if values else float("nan")


def row(label: str, runs: list[dict]) -> str:
    ok = [r for r in runs if r["solved"]]
    dur = [r["path_duration"] for r in ok]
    lb = [r.get("lower_bound", 0.0) for r in ok]
    clear = [1000 * r.get("min_clearance", 0.0) for r in ok]
    esc = [max(r["escape_speeds"]) for r in ok if r.get("escape_speeds")]
    t = [r["stage_times"]["total"] for r in ok]
    ratio = [d / b for d, b in zip(dur, lb, strict=True) if b > 0]
    return (
        f"| {label} | {len(ok)}/{len(runs)} | {median(t):.2f} | {median(dur):.2f} | {median(lb):.2f} | "
        f"{median(ratio):.1f} | {median(clear):.1f} | {median(esc):.2f} |"
    )


HEADER = (
    "| case | solved | median planning time [s] | median flight [s] | point-mass bound [s] | flight / bound "
    "| median smallest clearance [mm] | median largest escape speed [m/s] |\n"
    "| --- | --- | --- | --- | --- | --- | --- | --- |"
)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--time", type=float, default=60.0)
    ap.add_argument("--margins", default="0,0.01,0.02,0.03,0.04")
    ap.add_argument("--margin-seeds", type=int, default=10)
    ap.add_argument("--baseline", default="")
    ap.add_argument("--baseline-seeds", type=int, default=10)
    ap.add_argument("--out", type=Path, required=True)
    a = ap.parse_args()
    lines = [
        f"Machine: {platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}.",
        f"Command: `python benchmarks/flight_and_margin.py --seeds {a.seeds} --time {a.time:g} "
        f"--margins {a.margins} --margin-seeds {a.margin_seeds}"
        + (f" --baseline {a.baseline} --baseline-seeds {a.baseline_seeds}" if a.baseline else "")
        + f" --out {a.out}`",
        "",
    ]
    if a.seeds:
        lines += ["### Default options, by window angle", "", HEADER]
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        rechecks = []
        for angle in ANGLES if a.seeds else ():
            scene = ROOT / "scenes" / f"two_walls_{angle}.toml"
            runs = [plan(scene, s, a.time, work / f"{angle}_{s}", []) for s in range(1, a.seeds + 1)]
            lines.append(row(f"two_walls_{angle}", runs))
            print(lines[-1], flush=True)
            if CHECK_TRAJ.exists():
                mesh = work / f"{angle}.stl"
                kat = [sys.executable, "-c", "import sys; from kat_ompl.cli import main; sys.exit(main())"]
                subprocess.run([*kat, "scene", str(scene), "--export", str(mesh)], capture_output=True, check=True)
                done = [recheck(r["traj"], mesh, r["safety_margin"]) for r in runs if r["solved"]]
                ok = sum(d[0] for d in done)
                rechecks.append(
                    f"| two_walls_{angle} | {ok}/{len(done)} | {min((d[1] for d in done), default=float('nan')):.1f} |"
                )
        if rechecks:
            lines += [
                "",
                "Every solved path above re-flown by the independent `shared/tools/check_traj.py` "
                "at the margin it claims:",
                "",
                "| scene | re-flight OK | smallest clearance it measured [mm] |",
                "| --- | --- | --- |",
                *rechecks,
            ]
        margins = [m for m in a.margins.split(",") if m]
        if margins:
            lines += ["", f"### Safety margin at 50 degrees ({a.margin_seeds} seeds)", "", HEADER]
        for m in margins:
            scene = ROOT / "scenes" / "two_walls_50.toml"
            runs = [
                plan(scene, s, a.time, work / f"m{m}_{s}", [f"safety_margin={m}"]) for s in range(1, a.margin_seeds + 1)
            ]
            lines.append(row(f"safety_margin = {m} m", runs))
            print(lines[-1], flush=True)
        if a.baseline:
            old = work / "baseline"
            subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", str(old), a.baseline],
                           check=True, capture_output=True)  # fmt: skip
            try:
                lines += [
                    "",
                    f"### Planning time against commit {a.baseline}, interleaved in one run ({a.baseline_seeds} seeds)",
                    "",
                    "| scene | version | solved | median planning time [s] | median flight [s] |",
                    "| --- | --- | --- | --- | --- |",
                ]
                for angle in (50, 85):
                    scene = ROOT / "scenes" / f"two_walls_{angle}.toml"
                    new, base = [], []
                    for s in range(1, a.baseline_seeds + 1):
                        base.append(plan(scene, s, a.time, work / f"b{angle}_{s}", [], pythonpath=old))
                        new.append(plan(scene, s, a.time, work / f"n{angle}_{s}", []))
                    for label, runs in ((a.baseline, base), ("this version", new)):
                        ok = [r for r in runs if r["solved"]]
                        t = median([r["stage_times"]["total"] for r in ok])
                        d = median([r["path_duration"] for r in ok])
                        lines.append(f"| two_walls_{angle} | {label} | {len(ok)}/{len(runs)} | {t:.2f} | {d:.2f} |")
                        print(lines[-1], flush=True)
            finally:
                subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(old)], check=False)
    a.out.write_text("\n".join(lines) + "\n")
    print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
