"""Disturbance models for closed-loop execution: named, loadable from TOML, drawn per trial from a seed.

A model (:class:`Disturbance`) gives the size of each departure from the
planning model; a trial draws concrete values (:class:`TrialDisturbance`) from
``numpy.random.SeedSequence([seed, trial])``, so the same seed gives the same
trials on any number of workers.

Named models (:data:`NAMED`):

=====================  =========  ========  =========
field                  nominal    indoor    outdoor
=====================  =========  ========  =========
mass_error             0          0.03      0.03
inertia_error          0          0.10      0.10
motor_time_constant    0 s        0.02 s    0.02 s
position_noise         0 m        0.005 m   0.005 m
attitude_noise_deg     0 deg      0.5 deg   0.5 deg
aerodynamics           false      true      true
wind_speed             0 m/s      0 m/s     3 m/s
gust_std               0 m/s      0.5 m/s   1.5 m/s
gust_time_constant     1 s        1 s       0.5 s
=====================  =========  ========  =========

A TOML file sets any of the fields, optionally starting from a named model::

    base = "indoor"        # optional, default "nominal"
    gust_std = 1.0         # m/s
    motor_time_constant = 0.0
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import tomllib
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import OptionsError, SimulationError
from ..options import Options, option

__all__ = ["Disturbance", "Gust", "TrialDisturbance", "draw", "load_disturbance", "trial_generators"]


@dataclasses.dataclass(frozen=True)
class Disturbance(Options):
    """Sizes of the departures of a trial from the plan's ideal world (SI units).

    Relative errors are drawn uniformly in ``[-e, e]`` per trial (each inertia
    axis independently); noises are zero-mean Gaussian standard deviations per
    axis, drawn afresh at every control step; the gust is a first-order
    Gauss-Markov process per world axis (the low-frequency part of a Dryden
    spectrum) with the given standard deviation and correlation time, added to
    a mean horizontal wind of ``wind_speed`` in a direction drawn per trial.
    Wind acts on the vehicle only through aerodynamic drag, so it needs
    ``aerodynamics = true``.
    """

    owner = "disturbance"
    mass_error: float = option(0.0, "relative error of the mass, uniform in [-e, e]", 0.0, 0.5)
    inertia_error: float = option(0.0, "relative error of each principal inertia, uniform in [-e, e]", 0.0, 0.5)
    motor_time_constant: float = option(0.0, "rotor speed first-order lag [s] (0: ideal motors)", 0.0, 0.5)
    position_noise: float = option(0.0, "state-estimate position noise, std per axis [m]", 0.0, 1.0)
    attitude_noise_deg: float = option(0.0, "state-estimate attitude noise, std per axis [deg]", 0.0, 30.0)
    velocity_noise: float = option(0.0, "state-estimate velocity noise, std per axis [m/s]", 0.0, 5.0)
    rate_noise_deg: float = option(0.0, "state-estimate body-rate noise, std per axis [deg/s]", 0.0, 360.0)
    aerodynamics: bool = option(False, "RotorPy's drag and translational lift (Hummingbird coefficients)")
    wind_speed: float = option(0.0, "mean horizontal wind [m/s], direction drawn per trial", 0.0, 30.0)
    gust_std: float = option(0.0, "gust standard deviation per axis [m/s]", 0.0, 20.0)
    gust_time_constant: float = option(1.0, "gust correlation time [s]", 0.0, 100.0, low_open=True)

    def __post_init__(self) -> None:
        super().__post_init__()
        if 0.0 < self.motor_time_constant < 0.002:
            raise OptionsError(
                f"disturbance.motor_time_constant: got {self.motor_time_constant!r}, must be 0 or >= 0.002 s "
                "(the simulation step is 1 ms)"
            )
        if (self.wind_speed > 0 or self.gust_std > 0) and not self.aerodynamics:
            raise OptionsError("disturbance.aerodynamics: wind_speed or gust_std is set but wind needs aerodynamics")


_INDOOR = Disturbance(
    mass_error=0.03,
    inertia_error=0.10,
    motor_time_constant=0.02,
    position_noise=0.005,
    attitude_noise_deg=0.5,
    aerodynamics=True,
    gust_std=0.5,
)

NAMED: dict[str, Disturbance] = {
    "nominal": Disturbance(),
    "indoor": _INDOOR,
    "outdoor": dataclasses.replace(_INDOOR, wind_speed=3.0, gust_std=1.5, gust_time_constant=0.5),
}
"""The named models of the module docstring."""


def load_disturbance(spec: str | Path) -> tuple[str, Disturbance]:
    """A named model or a TOML file, with its name (the file's stem for a file).

    Raises
    ------
    SimulationError
        One line naming the file and the field: an unknown name, an unreadable
        file, invalid TOML, an unknown field or a value out of range.
    """
    text = str(spec)
    if text in NAMED:
        return text, NAMED[text]
    path = Path(text)
    if not path.is_file():
        raise SimulationError(f"--disturbance {text}: neither a named model ({', '.join(NAMED)}) nor a file")
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError) as exc:
        raise SimulationError(f"{path}: cannot read: {exc}") from None
    except tomllib.TOMLDecodeError as exc:
        raise SimulationError(f"{path}: not valid TOML: {exc}") from None
    base = data.pop("base", "nominal")
    if base not in NAMED:
        raise SimulationError(f"{path}: base: got {base!r}, allowed: {', '.join(NAMED)}")
    known = [f.name for f in dataclasses.fields(Disturbance)]
    for key in data:
        if key not in known:
            hint = difflib.get_close_matches(key, known, n=1)
            extra = f" (did you mean {hint[0]}?)" if hint else f"; known fields: base, {', '.join(known)}"
            raise SimulationError(f"{path}: unknown field {key!r}{extra}")
    try:
        model = dataclasses.replace(NAMED[base], **_plain(path, data))
    except OptionsError as exc:
        raise SimulationError(f"{path}: {exc}") from None
    return path.stem, model


def _plain(path: Path, data: dict[str, Any]) -> dict[str, Any]:
    """TOML integers as floats where a float is expected; tables and arrays refused."""
    out: dict[str, Any] = {}
    for key, value in data.items():
        if isinstance(value, (dict, list)):
            raise SimulationError(f"{path}: disturbance.{key}: expected a single value, got {value!r}")
        default = NAMED["nominal"].get(key)
        if isinstance(default, float) and type(value) is int:
            try:
                value = float(value)
            except OverflowError:
                pass  # left an integer beyond the float range: the option's range check refuses it
        out[key] = value
    return out


@dataclasses.dataclass(frozen=True)
class TrialDisturbance:
    """The disturbance one trial flies with (drawn by :func:`draw`).

    Attributes
    ----------
    mass : float
        Simulated mass [kg].
    inertia : (3,) float
        Simulated principal inertia [kg m^2].
    wind_mean : (3,) float
        Mean wind in the world frame [m/s].
    """

    mass: float
    inertia: tuple[float, float, float]
    wind_mean: tuple[float, float, float]

    def as_dict(self) -> dict[str, Any]:
        """Plain values for the trial records."""
        return {"mass": self.mass, "inertia": list(self.inertia), "wind_mean": list(self.wind_mean)}


def trial_generators(seed: int, trial: int) -> tuple[np.random.Generator, np.random.Generator, np.random.Generator]:
    """Independent generators for a trial's parameters, estimate noise and gusts, from ``(seed, trial)``."""
    a, b, c = np.random.SeedSequence([seed, trial]).spawn(3)
    return np.random.default_rng(a), np.random.default_rng(b), np.random.default_rng(c)


def draw(
    model: Disturbance, nominal_mass: float, nominal_inertia: tuple[float, float, float], rng: np.random.Generator
) -> TrialDisturbance:
    """One trial's vehicle and mean wind (always the same number of draws, so fields do not shift each other)."""
    u = rng.uniform(-1.0, 1.0, size=4)
    heading = rng.uniform(0.0, 2.0 * math.pi)
    mass = nominal_mass * (1.0 + model.mass_error * u[0])
    inertia = tuple(float(j * (1.0 + model.inertia_error * e)) for j, e in zip(nominal_inertia, u[1:], strict=True))
    wind = (model.wind_speed * math.cos(heading), model.wind_speed * math.sin(heading), 0.0)
    return TrialDisturbance(float(mass), inertia, wind)  # type: ignore[arg-type]


class Gust:
    """First-order Gauss-Markov gust per world axis, exact discretization.

    ``g[k+1] = a g[k] + std sqrt(1 - a^2) n[k]``, ``a = exp(-h / tau)``,
    ``n[k]`` standard normal; ``g[0]`` is drawn from the stationary law.

    Parameters
    ----------
    std : float
        Stationary standard deviation per axis [m/s].
    time_constant : float
        Correlation time ``tau`` [s].
    rng : numpy.random.Generator
    """

    def __init__(self, std: float, time_constant: float, rng: np.random.Generator) -> None:
        self.std = std
        self.time_constant = time_constant
        self.rng = rng
        self.value = std * rng.standard_normal(3)

    def step(self, h: float) -> np.ndarray:
        """Advance by ``h`` seconds; return the gust (3,) [m/s]."""
        a = math.exp(-h / self.time_constant)
        self.value = a * self.value + self.std * math.sqrt(1.0 - a * a) * self.rng.standard_normal(3)
        return self.value
