"""``python -m kat_ompl``: the ``kat`` command line."""

from .cli import run

run()
