"""``python -m kat_ompl``: the ``kat`` command line."""

import sys

from .cli import main

sys.exit(main())
