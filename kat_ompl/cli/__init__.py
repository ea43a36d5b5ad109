"""The ``kat`` command line: ``main`` dispatches to one module per subcommand; ``run`` is the program."""

from .main import main, run

__all__ = ["main", "run"]
