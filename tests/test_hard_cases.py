"""Hard cases: the fast solver is as robust as IPOPT where IPOPT succeeds (issue 11 item 1).

Every case runs closed loop twice, with ``solver = "fast"`` and with
``solver = "ipopt"``: both must reach the goal, the fast solver's updates must
all succeed (a rescue by IPOPT counts as success but is recorded as
``ok_ipopt``), and the closed-loop tracking costs must agree within 5 %.

The cases are the ones the fast solver used to lose: a head current
close to what the thrusters can overcome (it used to fail 112 of 150 updates
and tumble), a cross current pushing the vehicle onto an obstacle, thrusters
saturated for long stretches, a start 3.9 m off the path, and a passage
between two obstacles that leaves the hull with d_safe about 2 cm on each side.
The heavier ones are ``slow`` (IPOPT takes ~0.1 s per update).
"""

from __future__ import annotations

import pytest

from odin_cosim.cosim.master import run_scenario
from odin_cosim.scenario.definition import scenario_from_dict

COST_TOLERANCE = 0.05
"""Largest relative difference of the closed-loop tracking costs, fast vs IPOPT."""

CASES = {
    "head_current": {
        "duration": 12.0,
        "vehicle": "hydro",
        "path": {"waypoints": [[0, 0, 0], [6, 0, 0]], "speed": 1.0},
        "current": {"velocity": [-1.5, 0.0, 0.0]},
        "controller": {"thrust_limit": 30.0},
    },
    "far_start": {
        # the vehicle starts at the origin ([start]), 3.9 m from the path's first waypoint
        "duration": 14.0,
        "vehicle": "hydro",
        "path": {"waypoints": [[3, 2, -1.5], [7, 2, -1.5]], "speed": 0.4},
        "start": {"position": [0.0, 0.0, 0.0]},
    },
    "cross_current": {
        "duration": 16.0,
        "vehicle": "hydro",
        "path": {"waypoints": [[0, 0, 0], [6, 0, 0]], "speed": 0.6},
        "current": {"velocity": [0.0, 1.0, 0.0]},
        "obstacles": [{"center": [3.0, -0.8, 0.0], "radius": 0.4}],
    },
    "saturated": {
        # 6 N per thruster: saturated for most of the first 8 s
        "duration": 14.0,
        "vehicle": "hydro",
        "path": {"waypoints": [[0, 0, 0], [5, 2, 1]], "speed": 0.8},
        "current": {"velocity": [-0.3, 0.0, 0.0]},
        "controller": {"thrust_limit": 6.0},
    },
    "tight_passage": {
        "duration": 30.0,
        "vehicle": "hydro",
        "path": {"waypoints": [[0, 0, 0], [8, 0, 0]], "speed": 0.4},
        "obstacles": [{"center": [4.0, 0.85, 0.0], "radius": 0.4}, {"center": [4.0, -0.85, 0.0], "radius": 0.4}],
    },
}
pytestmark = pytest.mark.slow  # every case is two closed loops of 10-30 s


def _scenario(name: str, solver: str):
    data = {"name": name, **CASES[name]}
    data["controller"] = {**data.get("controller", {}), "solver": solver}
    return scenario_from_dict(data, source=f"<hard case {name}>")


_RESULTS: dict = {}


def _run(name: str, solver: str):
    if (name, solver) not in _RESULTS:
        _RESULTS[(name, solver)] = run_scenario(_scenario(name, solver))
    return _RESULTS[(name, solver)]


@pytest.mark.parametrize("name", list(CASES))
def test_fast_is_as_robust_as_ipopt(name, fmu_path):
    fast, ipopt = _run(name, "fast").metrics, _run(name, "ipopt").metrics
    for label, m in (("ipopt", ipopt), ("fast", fast)):
        assert m["time_to_goal_s"] is not None, f"{label} never reached the goal ({m['final_error_m']:.2f} m off)"
        assert m["final_error_m"] <= 0.3, f"{label} ended {m['final_error_m']:.2f} m from the goal"
    assert ipopt["solver_failures"] == 0
    assert fast["solver_failures"] == 0, f"{fast['solver_failures']} of {fast['control_updates']} fast updates failed"
    rel = abs(fast["tracking_cost"] - ipopt["tracking_cost"]) / ipopt["tracking_cost"]
    assert rel <= COST_TOLERANCE, f"tracking cost fast {fast['tracking_cost']:.4g} vs ipopt {ipopt['tracking_cost']:.4g}"


def test_far_start_starts_off_the_path(fmu_path):
    """The case is what it claims: the first sample is far from the path's start."""
    traj = _run("far_start", "fast").trajectory
    first = traj.iloc[0]
    gap = ((first["x"] - 3.0) ** 2 + (first["y"] - 2.0) ** 2 + (first["z"] + 1.5) ** 2) ** 0.5
    assert gap > 3.0
