"""Resident memory of one process across many ``control_setup`` calls.

Builds the kinodynamic problem of a scene (``kat_ompl.control_setup``: state and
control spaces, projection, propagator, validity checker, start and goal) again
and again in one process, asks each for its propagator
(``kat_ompl.dynamics.propagator.propagator_of``) as KAT and ``check_path`` do,
drops it, and prints the resident set size (RSS, from ``/proc/self/statm``,
Linux) after every ``STEP`` setups as a Markdown table. The growth from the
first row to the last is what ``docs/benchmarks.md`` reports (target: under
20 MB over 1,000 setups). Writes nothing.

Run: ``python benchmarks/reliability_memory.py [SCENE] [SETUPS]`` (default
``scenes/two_walls_50.toml`` and 1000).
"""

from __future__ import annotations

import gc
import os
import sys
import time
from pathlib import Path

from kat_ompl import control_setup, load_scene
from kat_ompl.dynamics.propagator import propagator_of

STEP = 100
ROOT = Path(__file__).resolve().parent.parent


def rss_mb() -> float:
    """Resident set size of this process [MB]."""
    pages = int(Path("/proc/self/statm").read_text().split()[1])
    return pages * os.sysconf("SC_PAGE_SIZE") / 1e6


def main(argv: list[str]) -> int:
    """Run the measurement and print the table; 0 when the growth is under 20 MB, else 1."""
    scene = load_scene(argv[0] if argv else ROOT / "scenes" / "two_walls_50.toml")
    setups = int(argv[1]) if len(argv) > 1 else 1000
    control_setup(scene)  # the first setup loads OMPL's and the package's code: measure from after it
    gc.collect()
    base = rss_mb()
    t0 = time.perf_counter()
    print(f"scene {scene.name}, {setups} setups in one process (pid {os.getpid()})\n")
    print("| setups | RSS [MB] | growth [MB] | elapsed [s] |")
    print("| ---: | ---: | ---: | ---: |")
    print(f"| 0 | {base:.1f} | 0.0 | 0.0 |")
    for i in range(1, setups + 1):
        ss = control_setup(scene)
        if propagator_of(ss.getSpaceInformation()) is None:
            raise RuntimeError("propagator_of lost the propagator of a fresh setup")
        del ss
        if i % STEP == 0 or i == setups:
            gc.collect()
            now = rss_mb()
            print(f"| {i} | {now:.1f} | {now - base:.1f} | {time.perf_counter() - t0:.1f} |")
    growth = rss_mb() - base
    print(f"\ngrowth over {setups} setups: {growth:.1f} MB ({growth / setups * 1e3:.1f} kB per setup)")
    return 0 if growth < 20.0 else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
