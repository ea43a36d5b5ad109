"""Shared type aliases (as trimesh's ``typed``): what the public functions accept for vectors."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, TypeAlias

import numpy as np
from numpy.typing import NDArray

__all__ = ["Vector"]

Vector: TypeAlias = Sequence[float] | NDArray[np.floating[Any]]
"""A vector of floats: a list, a tuple or a 1-D numpy array (positions [m], quaternions, states)."""
