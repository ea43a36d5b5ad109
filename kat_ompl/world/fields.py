"""Validation of scene fields: each error is one line naming the file, the field and the value."""

from __future__ import annotations

import difflib
import math
import numbers
from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np

from ..errors import SceneError

_set = object.__setattr__  # assignment inside the frozen dataclasses' __post_init__


# ---------------------------------------------------------------------------
# Field validation
# ---------------------------------------------------------------------------


def _fmt(values: Iterable[float]) -> str:
    return "(" + ", ".join(f"{v:g}" for v in values) + ")"


class _FieldError(SceneError):
    """A problem with one field; :meth:`Scene.from_dict` adds the file name in front."""

    def __init__(self, field: str, problem: str) -> None:
        super().__init__(f"{field}: {problem}")
        self.field = field
        self.problem = problem

    def within(self, prefix: str) -> _FieldError:
        """The same problem, with ``prefix.`` in front of the field name."""
        return _FieldError(f"{prefix}.{self.field}", self.problem)


def _show(value: Any) -> str:
    """Short text for a value in a message."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return f"{value:g}"
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _one_line(text: object) -> str:
    return " ".join(str(text).split())


def _number(field: str, value: Any, *, positive: bool = False) -> float:
    """A finite float (``> 0`` when ``positive``); booleans and strings are rejected."""
    kind = type(value)
    if (kind is float or kind is int) and _finite(value) and (not positive or value > 0):
        return float(value)  # the common case, without the slower checks below
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise _FieldError(field, f"expected a number, got {_show(value)}")
    x = float(value) if _finite(value) else math.inf
    if not math.isfinite(x):
        raise _FieldError(field, f"must be a finite number, got {_show(value)}")
    if positive and x <= 0.0:
        raise _FieldError(field, f"must be > 0, got {_show(value)}")
    return x


def _finite(value: Any) -> bool:
    """Whether a real number is finite as a float (an integer beyond the float range is not)."""
    try:
        return math.isfinite(value)
    except OverflowError:
        return False


def _vector(field: str, value: Any, n: int, *, positive: bool = False) -> np.ndarray:
    """A read-only (n,) float array of finite numbers."""
    if not isinstance(value, (list, tuple, np.ndarray)) or len(value) != n:
        raise _FieldError(field, f"expected a list of {n} numbers, got {_show(value)}")
    out = np.array([_number(f"{field}[{i}]", v, positive=positive) for i, v in enumerate(value)])
    out.flags.writeable = False
    return out


def _text(field: str, value: Any) -> str:
    if not isinstance(value, str) or not value.strip():
        raise _FieldError(field, f"expected a non-empty string, got {_show(value)}")
    return value


def _unit_quaternion(field: str, value: Any) -> np.ndarray:
    q = np.array(_vector(field, value, 4))
    norm = float(np.linalg.norm(q))
    if norm < 1e-9:
        raise _FieldError(field, f"must not be zero, got {_fmt(q)}")
    q /= norm
    q.flags.writeable = False
    return q


def _table(field: str, value: Any, required: Iterable[str], optional: Iterable[str]) -> dict[str, Any]:
    """Check that ``value`` is a table with all ``required`` keys and no others."""
    if not isinstance(value, Mapping):
        raise _FieldError(field or "scene", f"expected a table, got {_show(value)}")
    required, optional = tuple(required), tuple(optional)
    known = required + optional
    prefix = f"{field}." if field else ""
    for key in value:
        if key not in known:
            close = difflib.get_close_matches(str(key), known, n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise _FieldError(f"{prefix}{key}", f"unknown field{hint}; known fields: {', '.join(known)}")
    for key in required:
        if key not in value:
            raise _FieldError(f"{prefix}{key}", "missing required field")
    return dict(value)


# ---------------------------------------------------------------------------
# Rotations and small geometry helpers
# ---------------------------------------------------------------------------
