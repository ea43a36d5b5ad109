"""OMPL problems on the quadrotor spaces from a scene: the validity checker and the ready SimpleSetups."""

from .setups import (
    DEFAULT_INTEGRATION_STEP,
    DEFAULT_PROPAGATION_STEP,
    MOTION_CHECK_STEP,
    SceneValidityChecker,
    control_setup,
    geometric_setup,
    hover_vector,
)

__all__ = [
    "DEFAULT_INTEGRATION_STEP",
    "DEFAULT_PROPAGATION_STEP",
    "MOTION_CHECK_STEP",
    "SceneValidityChecker",
    "control_setup",
    "geometric_setup",
    "hover_vector",
]
