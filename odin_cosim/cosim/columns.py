"""The columns of ``trajectory.csv`` and the controller statuses its ``solver_status`` column holds.

Defined here, beneath everything that reads a run's trajectory (the metrics, the
properties, the STL signals, the result and its files), so that none of those
imports another for a column name.
"""

from __future__ import annotations

from odin_cosim.model.dynamics import STATE_NAMES, THRUSTER_NAMES

__all__ = [
    "STATE_COLUMNS",
    "REFERENCE_COLUMNS",
    "THRUST_COLUMNS",
    "TAU_COLUMNS",
    "THRUST_CMD_COLUMNS",
    "ESTIMATE_COLUMNS",
    "TRAJECTORY_COLUMNS",
    "RESOLVED_STATUSES",
]

STATE_COLUMNS = list(STATE_NAMES)
"""The 12 plant states: x y z phi theta psi (inertial pose) u v w p q r (body velocity)."""
REFERENCE_COLUMNS = ["ref_x", "ref_y", "ref_z", "ref_phi", "ref_theta", "ref_psi"]
"""Reference pose handed to the controller at that step."""
THRUST_COLUMNS = list(THRUSTER_NAMES)
"""The 8 thruster forces the plant applied (N): the commands saturated at the plant's ``thrust_max``."""
TAU_COLUMNS = ["tau_x", "tau_y", "tau_z", "tau_roll", "tau_pitch", "tau_yaw"]
"""Generalized body forces E u of the applied thrusts (N, N m)."""
THRUST_CMD_COLUMNS = [f"thrust_cmd_{i}" for i in range(1, len(THRUSTER_NAMES) + 1)]
"""The 8 thruster forces the controller commanded (N), before the plant's saturation."""
ESTIMATE_COLUMNS = [f"est_{name}" for name in STATE_NAMES]
"""The 12 states the controller got at its latest update (held over the period): the estimate with
``[navigation]``, the true state without."""
TRAJECTORY_COLUMNS = (
    ["time"]
    + STATE_COLUMNS
    + REFERENCE_COLUMNS
    + THRUST_COLUMNS
    + TAU_COLUMNS
    + THRUST_CMD_COLUMNS
    + ["clearance_m", "hull_clearance_m", "centre_distance_m", "solver_status", "solve_ms"]
    + ESTIMATE_COLUMNS
    + ["nav_error_m", "known_obstacles"]
)
"""Columns of ``trajectory.csv``, in order.

``clearance_m`` is the whole vehicle's clearance (the hull sphere or any of its
eight thruster pods, attitude applied, to the nearest obstacle surface;
:mod:`odin_cosim.model.geometry`), ``hull_clearance_m`` the hull sphere's alone,
``centre_distance_m`` the
vehicle centre to the nearest obstacle centre (the published "distance"),
``solver_status`` the controller's status at its latest solve ("ok",
"fallback_shifted", "fallback_hold", ...), ``solve_ms`` that solve's wall time,
NaN between control updates.  ``est_x`` ... ``est_r`` are the 12 states the
controller got at its latest update (held over the period; the true state
without ``[navigation]``), ``nav_error_m`` that update's distance between the
estimated and the true position (0 without ``[navigation]``), ``known_obstacles``
how many obstacles the controller knew (``[perception]``; all of them without it).
"""

RESOLVED_STATUSES = ("ok", "ok_ipopt")
"""Update statuses that are not failures: solved, or rescued by IPOPT after the fast solver failed.

The same tuple as :data:`odin_cosim.control.controller.SUCCESS_STATUSES` (a test keeps them equal);
repeated here so that metrics need not import the controller (and CasADi).
"""
