"""Validated, named planner options.

The OMPL 2.0 Python bindings give Python planners no ``declareParam`` /
``params()`` (see ``docs/usage.md``), so each planner keeps its settings in a
frozen dataclass derived from :class:`Options`. Every field is declared with
:func:`option`, which records its allowed range and a one-line description.
Values are validated when the object is built; a bad value raises
:class:`~kat_ompl.errors.OptionsError` naming the option, the value and the
allowed range. :meth:`Options.replace` accepts strings, as OMPL's
``setParam`` does, so benchmark configurations and the command line can set
options by name.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import Any, ClassVar, TypeVar

from .errors import OptionsError

__all__ = ["ConfigurablePlanner", "LARGEST", "Options", "T", "option"]


T = TypeVar("T", bound="Options")

_TRUE = ("true", "yes", "on", "1")
_FALSE = ("false", "no", "off", "0")
LARGEST = 1e6
"""Largest magnitude a number option takes when its declaration gives no bound on that side:
anything larger (``speed_step=1e308``) is a typo, not a setting."""


def option(
    default: Any,
    doc: str,
    low: float | None = None,
    high: float | None = None,
    *,
    low_open: bool = False,
    choices: tuple[str, ...] | None = None,
) -> Any:
    """Declare one option field.

    Parameters
    ----------
    default : bool, int, float or str
        Default value; its type is the option's type.
    doc : str
        One-line description (units in brackets), shown by ``kat plan --help``
        and in ``docs/parameters.md``.
    low, high : float, optional
        Inclusive bounds for numbers (``low`` exclusive when ``low_open``).
    choices : tuple of str, optional
        Allowed values for a string option.
    """
    meta = {"doc": doc, "low": low, "high": high, "low_open": low_open, "choices": choices}
    return dataclasses.field(default=default, metadata=meta)


_BOOL_TEXT = "true or false (also " + ", ".join(f"{t}/{f}" for t, f in zip(_TRUE[1:], _FALSE[1:], strict=True)) + ")"


def _range_text(meta: Mapping[str, Any]) -> str:
    if meta["choices"]:
        return "one of " + ", ".join(meta["choices"])
    low, high = meta["low"], meta["high"]
    left = "(" if meta["low_open"] else "["
    lo = "-inf" if low is None else f"{low:g}"
    hi = "inf" if high is None else f"{high:g}"
    return f"{left}{lo}, {hi}]"


@dataclasses.dataclass(frozen=True)
class Options:
    """Base of all option sets: validation, set/get by name, listing."""

    owner: ClassVar[str] = "options"

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            self._check(f, getattr(self, f.name))

    def _check(self, f: dataclasses.Field, value: Any) -> None:
        meta = f.metadata
        name = f"{self.owner}.{f.name}"
        kind = type(f.default)
        if kind is bool:
            if not isinstance(value, bool):
                raise OptionsError(f"{name}: expected true or false, got {value!r}; allowed: {_BOOL_TEXT}")
            return
        if kind is str:
            if not isinstance(value, str) or (meta["choices"] and value not in meta["choices"]):
                raise OptionsError(f"{name}: got {value!r}, allowed: {_range_text(meta)}")
            return
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise OptionsError(f"{name}: expected a number, got {value!r}")
        if kind is int and not isinstance(value, int):
            raise OptionsError(f"{name}: expected a whole number, got {value!r}")
        try:
            ok = math.isfinite(value)
        except OverflowError:  # an integer beyond the float range
            ok = False
        low, high = meta["low"], meta["high"]
        if ok and low is not None:
            ok = value > low if meta["low_open"] else value >= low
        if ok and high is not None:
            ok = value <= high
        if not ok:
            raise OptionsError(f"{name}: got {value!r}, allowed range {_range_text(meta)}")
        if (high is None and value > LARGEST) or (low is None and value < -LARGEST):
            raise OptionsError(
                f"{name}: got {value!r}, allowed range {_range_text(meta)} with at most {LARGEST:g} in magnitude"
            )

    @classmethod
    def _field(cls, name: str) -> dataclasses.Field:
        for f in dataclasses.fields(cls):
            if f.name == name:
                return f
        known = ", ".join(f.name for f in dataclasses.fields(cls))
        raise OptionsError(f"{cls.owner}: unknown option {name!r}; known options: {known}")

    @classmethod
    def parse(cls, name: str, text: Any) -> Any:
        """Convert ``text`` (a string as OMPL's ``setParam`` takes, or a value) to the option's type."""
        f = cls._field(name)
        if not isinstance(text, str):
            return text
        kind = type(f.default)
        s = text.strip()
        try:
            if kind is bool:
                if s.lower() in _TRUE:
                    return True
                if s.lower() in _FALSE:
                    return False
                raise ValueError
            if kind is int:
                return int(s)
            if kind is float:
                return float(s)
        except ValueError:
            allowed = _BOOL_TEXT if kind is bool else _range_text(f.metadata)
            what = "true or false" if kind is bool else ("a whole number" if kind is int else "a number")
            raise OptionsError(f"{cls.owner}.{name}: cannot read {text!r} as {what}; allowed: {allowed}") from None
        return s

    def replace(self: T, **changes: Any) -> T:
        """Return a copy with some options changed; strings are parsed, everything is validated."""
        parsed = {k: self.parse(k, v) for k, v in changes.items()}
        return dataclasses.replace(self, **parsed)

    def get(self, name: str) -> Any:
        """Value of one option by name."""
        return getattr(self, self._field(name).name)

    def as_dict(self) -> dict[str, Any]:
        """All options as a plain ``{name: value}`` dict (for logs and benchmark records)."""
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}

    @classmethod
    def describe(cls) -> list[tuple[str, Any, str, str]]:
        """``(name, default, allowed range, description)`` for every option."""
        return [(f.name, f.default, _range_text(f.metadata), f.metadata["doc"]) for f in dataclasses.fields(cls)]


class ConfigurablePlanner:
    """OMPL-style ``setParam``/``getParam`` over a planner's ``self.options``.

    nanobind classes accept a single base class, so a planner derived from
    ``ompl.base.Planner`` assigns these methods in its class body
    (``setParam = ConfigurablePlanner.setParam``) instead of inheriting them.
    """

    options: Options

    def clear(self) -> None:  # supplied by ompl.base.Planner in the planners that borrow these methods
        raise NotImplementedError

    def setParam(self, name: str, value: Any) -> None:  # noqa: N802 (OMPL's name)
        """Set one option by name; ``value`` may be a string, as in OMPL."""
        self.options = self.options.replace(**{name: value})
        self.clear()

    def getParam(self, name: str) -> str:  # noqa: N802 (OMPL's name)
        """Value of one option as a string, as OMPL's ``getParam`` returns."""
        value = self.options.get(name)
        return str(value).lower() if isinstance(value, bool) else str(value)

    def settings(self) -> dict[str, Any]:
        """All options, for benchmark records (the bindings record none for Python planners)."""
        return self.options.as_dict()
