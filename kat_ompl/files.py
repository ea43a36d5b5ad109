"""Writing output files so that none is ever left half-written.

Every file the package writes (trajectories, pictures, pages, meshes, benchmark
results and databases) goes to a temporary path beside its target first and
replaces the target only once it is complete; on any failure the temporary
file is removed.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator
from pathlib import Path


@contextlib.contextmanager
def replacing(path: Path) -> Iterator[Path]:
    """A temporary path beside ``path`` (same suffix); on success it replaces ``path``.

    The temporary file does not exist when the block starts; the block creates
    it (``savefig``, ``sqlite3.connect``, ``write_text``, ...).
    """
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp{path.suffix}")
    tmp.unlink(missing_ok=True)
    try:
        yield tmp
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def write_atomic(path: Path, data: str | bytes) -> None:
    """Write text or bytes to ``path`` through :func:`replacing`."""
    with replacing(path) as tmp:
        if isinstance(data, bytes):
            tmp.write_bytes(data)
        else:
            tmp.write_text(data)
