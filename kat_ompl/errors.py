"""One exception hierarchy for kat_ompl.

Every error a user can cause (a malformed scene, a bad option, an impossible
model parameter) is a :class:`KATError`; the command line turns it into one
line on stderr and exit status 2.
"""

__all__ = ["DynamicsError", "KATError", "OptionsError", "SceneError", "SimulationError", "TrajectoryError"]


class KATError(Exception):
    """Base class of every error raised on purpose by kat_ompl."""


class SceneError(KATError):
    """A scene file or scene description is malformed or inconsistent.

    The message names the file and the field, e.g.
    ``scenes/x.toml: obstacles[2].window.width: must be > 0, got -1``.
    """


class OptionsError(KATError, ValueError):
    """A planner or model option has an unknown name or a value out of range.

    The message names the option, the value and the allowed range.
    """


class DynamicsError(KATError):
    """A model or integration request is physically impossible."""


class SimulationError(KATError):
    """A closed-loop execution request is malformed: a bad disturbance file, a missing simulator.

    The message names the file and the field, e.g.
    ``wind.toml: disturbance.gust_std: got -1, allowed range [0, 20]``.
    """


class TrajectoryError(KATError):
    """A trajectory file (``traj.csv``, ``traj.json``, a ``kat fly`` output) is missing, malformed or cut off.

    The message names the file and the field, e.g.
    ``out/traj.csv: line 12: dt: must be > 0 on every row but the last, got 0.0``.
    """
