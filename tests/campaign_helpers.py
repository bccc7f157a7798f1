"""The field space of the tests' tiny campaigns: short runs on one plant preset (few solver variants)."""

from __future__ import annotations

__all__ = ["TINY_FIELDS", "HOLD", "HOLDING", "write_holding"]

TINY_FIELDS = """[fields]
vehicles = ["hydro"]
min_obstacles = 2
max_obstacles = 3
box_m = 3.0
start_box_m = 0.0
endpoint_clearance_m = 0.3
passage_m = 0.5
speeds = [0.3, 0.4]
duration_s = 3.0
"""
"""A ``[fields]`` table: 2-3 obstacles in a 3 m box, starts at the first waypoint, 3 s runs (to put in a campaign file)."""

HOLD = "ODIN_TEST_HOLD"
"""The variable naming the file that a held run writes; without it nothing is held."""

HOLDING = f"""
import os
import time
from pathlib import Path

import numpy as np

_MADE = []


class Idle:
    def update(self, t, state):
        return np.zeros(8)


def factory(scenario):
    _MADE.append(scenario.name)
    hold = os.environ.get({HOLD!r})
    if hold and len(_MADE) >= 2:
        Path(hold).write_text(scenario.name)
        deadline = time.monotonic() + 300.0
        while time.monotonic() < deadline:
            time.sleep(0.05)
    return Idle()
"""
"""A user controller module (``holding:factory``, thrusts zero) whose process makes its first controller at
once and holds from the start of its second until it is interrupted, having written the file ``$ODIN_TEST_HOLD``
names: a campaign on one worker cannot end before a test's interrupt lands, however slow the machine."""


def write_holding(folder) -> None:
    """Write :data:`HOLDING` as ``holding.py`` into ``folder`` (next to the campaign file that names it)."""
    from pathlib import Path

    (Path(folder) / "holding.py").write_text(HOLDING, encoding="utf-8")
