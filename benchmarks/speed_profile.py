"""Speed along flights written by ``kat plan --out``: one panel, one line per trajectory CSV.

    python benchmarks/speed_profile.py OLD.csv:label NEW.csv:label [...] --out docs/img/connection_speed.png

Used for the figure of the connection at speed in ``docs/algorithm.md`` (the same scene and seed
planned by two versions of the package).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("flights", nargs="+", help="CSV[:label]")
    ap.add_argument("--title", default="speed along the flight")
    ap.add_argument("--out", type=Path, required=True)
    a = ap.parse_args()
    fig, ax = plt.subplots(figsize=(8, 3.2))
    for item in a.flights:
        path, _, label = item.partition(":")
        d = np.genfromtxt(path, delimiter=",", names=True)
        speed = np.sqrt(d["vx"] ** 2 + d["vy"] ** 2 + d["vz"] ** 2)
        ax.plot(d["t"], speed, label=f"{label or Path(path).stem} ({d['t'][-1]:.2f} s)")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("speed [m/s]")
    ax.set_title(a.title)
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(a.out, dpi=110)
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
