"""Success rates with Wilson intervals, tracking-error statistics, and the ``kat fly`` output files."""

from __future__ import annotations

import csv
import io
import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..files import write_atomic
from .execute import TrialResult

__all__ = ["CSV_FIELDS", "Z95", "rate_text", "summarize", "trials_csv", "wilson_interval", "write_outputs"]


Z95 = 1.959963984540054
"""Two-sided 95% standard normal quantile."""


def wilson_interval(successes: int, n: int, z: float = Z95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion.

    Parameters
    ----------
    successes, n : int
        Successes out of ``n`` trials (``0 <= successes <= n``).
    z : float
        Normal quantile (default: 95% two-sided).

    Returns
    -------
    (low, high) : float
        ``(0, 1)`` when ``n == 0``.
    """
    if n == 0:
        return 0.0, 1.0
    p = successes / n
    z2 = z * z
    denom = 1.0 + z2 / n
    centre = (p + z2 / (2 * n)) / denom
    half = z * math.sqrt(p * (1.0 - p) / n + z2 / (4 * n * n)) / denom
    return max(0.0, centre - half), min(1.0, centre + half)


def summarize(results: Sequence[TrialResult], n_windows: int) -> dict[str, Any]:
    """Success overall and per window, and tracking-error statistics.

    A window is attempted by a trial that passed every window before it and
    passed when the trial went past its passage without touching it, so the
    per-window rate is conditional on reaching the window; ``all`` is the
    fraction of trials with no contact at all.

    Returns
    -------
    dict
        ``trials``, ``all`` and each ``windows[i]`` as ``{passed, attempted,
        rate, low, high}`` (plus ``median_clearance`` [m] per window),
        ``position_error`` [m] and ``attitude_error_deg`` as ``{median, worst}``
        of the per-trial largest errors.
    """
    n = len(results)
    passed = sum(r.passed for r in results)
    windows = []
    for w in range(n_windows):
        attempted = [r for r in results if all(r.windows_passed[:w])]
        ok = sum(r.windows_passed[w] for r in attempted)
        clear = [r.window_clearance[w] for r in attempted if math.isfinite(r.window_clearance[w])]
        windows.append(_rate(ok, len(attempted)) | {"median_clearance": float(np.median(clear)) if clear else None})
    pos = [r.max_position_error for r in results]
    att = [r.max_attitude_error_deg for r in results]
    return {
        "trials": n,
        "all": _rate(passed, n),
        "windows": windows,
        "position_error": {"median": float(np.median(pos)), "worst": float(max(pos))} if n else None,
        "attitude_error_deg": {"median": float(np.median(att)), "worst": float(max(att))} if n else None,
    }


def _rate(k: int, n: int) -> dict[str, Any]:
    low, high = wilson_interval(k, n)
    return {"passed": k, "attempted": n, "rate": k / n if n else None, "low": low, "high": high}


def rate_text(rate: dict[str, Any]) -> str:
    """``8/10 = 80% [49%, 94%]``."""
    if not rate["attempted"]:
        return "0/0"
    return (
        f"{rate['passed']}/{rate['attempted']} = {100 * rate['rate']:.0f}% "
        f"[{100 * rate['low']:.0f}%, {100 * rate['high']:.0f}%]"
    )


CSV_FIELDS = [
    "trial",
    "passed",
    "failed_at",
    "contact_time",
    "min_clearance",
    "min_clearance_at",
    "max_position_error",
    "max_attitude_error_deg",
    "max_time_shift",
    "end_error",
    "duration",
    "mass",
    "inertia",
    "wind_mean",
]


def trials_csv(results: Sequence[TrialResult], n_windows: int) -> str:
    """One row per trial; per window ``window<i>_passed`` and ``window<i>_clearance`` [m] (empty if never near)."""
    buf = io.StringIO()
    extra = [f"window{w + 1}_{k}" for w in range(n_windows) for k in ("passed", "clearance")]
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(CSV_FIELDS + extra)
    for r in results:
        rec = r.record()
        d = rec.pop("disturbance")
        row: list[Any] = [rec[k] for k in CSV_FIELDS[:9]]
        row += [d["mass"], " ".join(f"{v:.6g}" for v in d["inertia"]), " ".join(f"{v:.6g}" for v in d["wind_mean"])]
        for w in range(n_windows):
            c = r.window_clearance[w]
            row += [r.windows_passed[w], repr(c) if math.isfinite(c) else ""]
        writer.writerow(["" if v is None else v for v in row])
    return buf.getvalue()


def write_outputs(out: Path, results: Sequence[TrialResult], n_windows: int, header: dict[str, Any]) -> list[Path]:
    """Write ``trials.csv``, ``fly.json`` (header, summary, every trial) and ``paths.npz`` into ``out``.

    ``paths.npz`` holds the executed positions of each trial as ``trial<i>``
    ((k, 3) float [m], about every 20 ms).
    """
    out.mkdir(parents=True, exist_ok=True)
    summary = summarize(results, n_windows)
    doc = dict(header, summary=summary, trials=[r.record() for r in results])
    paths = [out / "trials.csv", out / "fly.json", out / "paths.npz"]
    write_atomic(paths[0], trials_csv(results, n_windows))
    write_atomic(paths[1], json.dumps(doc, indent=2, allow_nan=False) + "\n")
    buf = io.BytesIO()
    arrays: dict[str, Any] = {f"trial{r.trial}": r.path for r in results}
    np.savez_compressed(buf, **arrays)
    write_atomic(paths[2], buf.getvalue())
    return paths
