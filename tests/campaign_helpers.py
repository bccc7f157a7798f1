"""The field space of the tests' tiny campaigns: short runs on one plant preset (few solver variants)."""

from __future__ import annotations

__all__ = ["TINY_FIELDS"]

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
