"""Wall and CPU time of the test suite, quick subset and whole, in one or more checkouts in turn.

Each checkout is a folder with its own ``.venv`` (as the README's test command makes it). For each
selection (``quick``: ``-m "not slow"``; ``full``: every test) and then each checkout, it runs
``python -m pytest -q -p no:cacheprovider`` with that checkout's Python in that folder, and
measures the wall time, the CPU time of pytest and every process it waited for (``os.wait4``), and
the one-minute load average before and after (``/proc/loadavg``; the machine is shared, so say how
loaded it was). Prints a Markdown table, then pytest's last line and ``FAILED``/``ERROR`` lines of each
run. Writes nothing.

The checkouts run one after the other, quick first, so a comparison (``main`` against a branch)
sees the same machine. ``docs/benchmarks.md`` and the README quote its figures.

Run: ``python benchmarks/suite_times.py CHECKOUT [CHECKOUT ...] [--only quick|full] [--extra ARG]``
(``--extra`` adds a pytest argument, e.g. ``--extra tests/test_model.py`` for a short trial).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path

SELECTIONS = {"quick": ["-m", "not slow"], "full": []}
"""The pytest arguments of each selection."""


def load() -> float:
    """The one-minute load average."""
    return float(Path("/proc/loadavg").read_text().split()[0])


def run(checkout: Path, args: list[str]) -> tuple[float, float, float, float, int, list[str]]:
    """Run pytest in ``checkout``: wall [s], CPU [s], load before and after, exit status, and pytest's
    ``FAILED``/``ERROR`` lines and last line."""
    python = checkout / ".venv" / "bin" / "python"
    before = load()
    start = time.perf_counter()
    proc = subprocess.Popen(
        [str(python), "-m", "pytest", "-q", "-p", "no:cacheprovider", *args],
        cwd=checkout,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    assert proc.stdout is not None
    lines = proc.stdout.read().splitlines()
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - start
    said = [line for line in lines if line.startswith(("FAILED ", "ERROR "))]
    said += [next((line for line in reversed(lines) if line.strip()), "")]
    cpu = usage.ru_utime + usage.ru_stime
    return wall, cpu, before, load(), os.waitstatus_to_exitcode(status), said


def main(argv: list[str]) -> int:
    """Measure and print; 0 when every run passed, else 1."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("checkouts", nargs="+", type=Path, help="folders with their own .venv")
    parser.add_argument("--only", choices=sorted(SELECTIONS), help="one selection (default: quick, then full)")
    parser.add_argument("--extra", action="append", default=[], help="another pytest argument (repeatable)")
    args = parser.parse_args(argv)
    selections = [args.only] if args.only else list(SELECTIONS)
    print(f"{os.cpu_count()} CPUs; pytest -q -p no:cacheprovider {' '.join(args.extra)}\n")
    print("| selection | checkout | wall [s] | CPU [s] | load before | load after | exit |")
    print("| --- | --- | ---: | ---: | ---: | ---: | ---: |")
    ends, failed = [], False
    for selection in selections:
        for checkout in args.checkouts:
            wall, cpu, before, after, code, said = run(checkout.resolve(), [*SELECTIONS[selection], *args.extra])
            print(f"| {selection} | {checkout} | {wall:.0f} | {cpu:.0f} | {before:.1f} | {after:.1f} | {code} |")
            ends += [f"{selection} {checkout}: {line}" for line in said]
            failed = failed or code != 0
    print("\n" + "\n".join(ends))
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
