"""docs/parameters.md is generated from the option classes and must be current."""

from __future__ import annotations

import importlib.util

from .conftest import ROOT


def test_parameters_doc_is_current() -> None:
    spec = importlib.util.spec_from_file_location("make_parameters", ROOT / "docs" / "make_parameters.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    assert (ROOT / "docs" / "parameters.md").read_text() == module.render(), "run python docs/make_parameters.py"


def test_every_kat_option_is_in_exactly_one_group() -> None:
    from kat_ompl.planners.kat import KATOptions

    names = [n for n, *_ in KATOptions.describe()]
    grouped = [n for group in KATOptions.groups.values() for n in group]
    assert sorted(grouped) == sorted(names)
