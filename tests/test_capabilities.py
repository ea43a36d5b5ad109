"""The optional checker capabilities are probed in one place, and mean the same everywhere."""

from __future__ import annotations

from ompl import base as ob

from kat_ompl.setup import control_setup
from kat_ompl.toolkit.capabilities import DEFAULT_BODY_RADIUS, capabilities
from kat_ompl.world.scene import load_scene

from .conftest import SCENES


def test_the_package_checker_offers_everything_and_a_plain_function_nothing() -> None:
    ss = control_setup(load_scene(SCENES / "two_walls_50.toml"))
    si = ss.getSpaceInformation()
    full = capabilities(si.getStateValidityChecker())
    assert full.clearance and full.point_clearance is not None and full.impassable_windows is not None
    assert full.body_radius is not None and abs(full.body_radius - 0.3586) < 1e-3
    assert full.point_clearance(0.0, 0.0, 2.5) > 1.0  # the start, far from the walls
    assert full.impassable_windows(0.02) == []
    ss.setStateValidityChecker(lambda s: True)
    plain = capabilities(si.getStateValidityChecker())
    assert not plain.clearance and plain.point_clearance is None and plain.impassable_windows is None
    assert plain.body_radius is None and plain.radius() == DEFAULT_BODY_RADIUS


def test_a_python_checker_class_offers_what_it_defines() -> None:
    ss = control_setup(load_scene(SCENES / "one_wall_0.toml"))
    si = ss.getSpaceInformation()

    class Measured(ob.StateValidityChecker):
        body_radius = 0.2

        def isValid(self, state) -> bool:  # noqa: N802 (OMPL's name)
            return True

        def clearance(self, state) -> float:
            return 1.0

    checker = Measured(si)
    offers = capabilities(checker)
    assert offers.clearance and offers.radius() == 0.2
    assert offers.point_clearance is None and offers.impassable_windows is None
