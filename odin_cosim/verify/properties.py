"""Properties a closed-loop run must satisfy, each with a quantitative margin.

Every property is evaluated on every communication step of a
:class:`~odin_cosim.cosim.results.RunResult` and returns a :class:`Verdict`
whose ``margin`` says how far the run is from failing (>= 0: held; the more
negative, the worse).  The search (:mod:`odin_cosim.verify.search`) drives
hypothesis toward small margins.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from odin_cosim.cosim.results import TAU_COLUMNS, THRUST_COLUMNS
from odin_cosim.model.allocation import allocation_matrix

__all__ = [
    "PropertyBounds",
    "Verdict",
    "check_safety",
    "check_tracking",
    "check_actuators",
    "check_solver_health",
    "PROPERTIES",
    "evaluate_all",
]

NO_OBSTACLE_MARGIN = 10.0
"""Safety margin reported for a run without obstacles (m): nothing to hit."""


@dataclass(frozen=True)
class PropertyBounds:
    """Bounds the properties check against (defaults in one place)."""

    tracking_rmse_m: float = 0.5
    """RMS position error allowed where no obstacle is within the influence distance (m)."""
    influence_m: float = 1.0
    """Hull clearance within which an obstacle excuses tracking error (m)."""
    max_failed_solve_fraction: float = 0.05
    """Fraction of control updates allowed to fall back (failed solves)."""
    thrust_tolerance_n: float = 1e-9
    """Numerical slack on the thruster limit (N)."""
    tau_tolerance: float = 1e-6
    """Allowed mismatch between the recorded tau and E u (N, N m)."""


@dataclass(frozen=True)
class Verdict:
    """The outcome of one property on one run.

    Attributes
    ----------
    name : str
        Property name.
    held : bool
        Whether the property held on every communication step.
    margin : float
        Distance from failing (>= 0 when held), in the property's unit.
    unit : str
        Unit of ``margin``.
    details : dict
        The quantities the verdict was computed from.
    """

    name: str
    held: bool
    margin: float
    unit: str
    details: dict = field(default_factory=dict)


def check_safety(result, bounds: PropertyBounds | None = None) -> Verdict:
    """Hull clearance >= d_safe at every communication step; margin = min clearance - d_safe."""
    frame = result.trajectory
    d_safe = result.scenario.controller.d_safe
    clearance = frame["clearance_m"].to_numpy()
    if not result.scenario.obstacles or not np.isfinite(clearance).any():
        return Verdict("safety", True, NO_OBSTACLE_MARGIN, "m", {"min_clearance_m": None, "d_safe_m": d_safe})
    worst = int(np.nanargmin(clearance))
    margin = float(clearance[worst] - d_safe)
    return Verdict(
        "safety",
        margin >= 0.0,
        margin,
        "m",
        {
            "min_clearance_m": float(clearance[worst]),
            "d_safe_m": d_safe,
            "at_time_s": float(frame["time"].iloc[worst]),
            "violating_steps": int(np.sum(clearance < d_safe)),
        },
    )


def check_tracking(result, bounds: PropertyBounds | None = None) -> Verdict:
    """RMS error to the reference away from obstacles within bound, and the goal reached by the end.

    The margin is the smaller of ``bound - rmse`` and ``goal_tolerance - final_error`` (m).
    """
    bounds = bounds or PropertyBounds()
    frame = result.trajectory
    pos = frame[["x", "y", "z"]].to_numpy()
    ref = frame[["ref_x", "ref_y", "ref_z"]].to_numpy()
    clearance = frame["clearance_m"].to_numpy()
    free = ~(clearance <= bounds.influence_m)  # NaN (no obstacles) counts as free
    err = np.linalg.norm(pos - ref, axis=1)
    rmse = float(np.sqrt(np.mean(err[free] ** 2))) if free.any() else 0.0
    goal = np.asarray(result.scenario.path.waypoints[-1], dtype=float)
    final_error = float(np.linalg.norm(pos[-1] - goal))
    tol = result.scenario.goal_tolerance
    if not np.isfinite(rmse) or not np.isfinite(final_error):
        margin = -math.inf
    else:
        margin = min(bounds.tracking_rmse_m - rmse, tol - final_error)
    return Verdict(
        "tracking",
        margin >= 0.0,
        float(margin),
        "m",
        {
            "rmse_free_m": rmse,
            "rmse_bound_m": bounds.tracking_rmse_m,
            "final_error_m": final_error,
            "goal_tolerance_m": tol,
            "free_steps": int(free.sum()),
        },
    )


def check_actuators(result, bounds: PropertyBounds | None = None) -> Verdict:
    """No thruster force beyond its limit and the recorded tau equal to E u; margin = limit - max |u| (N)."""
    bounds = bounds or PropertyBounds()
    frame = result.trajectory
    thrust = frame[THRUST_COLUMNS].to_numpy()
    tau = frame[TAU_COLUMNS].to_numpy()
    limit = float(result.metrics["thrust_limit_n"])
    e_matrix = allocation_matrix(result.scenario.plant_parameters())
    tau_error = float(np.max(np.abs(thrust @ e_matrix.T - tau))) if len(tau) else 0.0
    peak = float(np.max(np.abs(thrust))) if thrust.size else 0.0
    margin = limit + bounds.thrust_tolerance_n - peak
    if not np.isfinite(peak):
        margin = -math.inf
    held = margin >= 0.0 and tau_error <= bounds.tau_tolerance
    if tau_error > bounds.tau_tolerance:
        margin = min(margin, -tau_error)
    return Verdict(
        "actuators",
        held,
        float(margin),
        "N",
        {"max_thrust_n": peak, "thrust_limit_n": limit, "tau_mismatch": tau_error},
    )


def check_solver_health(result, bounds: PropertyBounds | None = None) -> Verdict:
    """No NaN anywhere and failed solves below a bound; margin = allowed - actual failure fraction."""
    bounds = bounds or PropertyBounds()
    frame = result.trajectory
    numeric = frame.drop(columns=["solver_status", "solve_ms", "clearance_m", "centre_distance_m"])
    has_nan = bool(numeric.isna().to_numpy().any()) or result.fmu_error is not None
    updates = max(1, int(result.metrics.get("control_updates", 1)))
    failures = int(result.metrics.get("solver_failures", 0))
    fraction = failures / updates
    margin = -1.0 if has_nan else bounds.max_failed_solve_fraction - fraction
    return Verdict(
        "solver_health",
        margin >= 0.0,
        float(margin),
        "fraction",
        {
            "nan_or_fmu_error": has_nan,
            "failed_solves": failures,
            "control_updates": updates,
            "fmu_error": result.fmu_error,
        },
    )


PROPERTIES = {
    "safety": check_safety,
    "tracking": check_tracking,
    "actuators": check_actuators,
    "solver_health": check_solver_health,
}
"""The properties by name, in report order."""


def evaluate_all(result, bounds: PropertyBounds | None = None) -> dict[str, Verdict]:
    """Every property's verdict on one run."""
    return {name: check(result, bounds) for name, check in PROPERTIES.items()}
