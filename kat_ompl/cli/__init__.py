"""The ``kat`` command line: ``main`` dispatches to one module per subcommand."""

from .main import main

__all__ = ["main"]
