"""``python -m odin_cosim.cli ARGS``: the same as ``odin-cosim ARGS``."""

import sys

from odin_cosim.cli import main

__all__: list[str] = []

sys.exit(main())
