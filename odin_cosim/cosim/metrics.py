"""Metrics of a closed-loop run (the ``metrics.json`` keys of ``docs/file-formats.md``).

What each key means, its unit and who shows it: :mod:`odin_cosim.cosim.metric_definitions`.
"""

from __future__ import annotations

import ctypes
import functools
import logging
from pathlib import Path

import numpy as np

from odin_cosim.caches import helper_cache_root
from odin_cosim.compiler import cached_library, optional_function
from odin_cosim.control.codegen_cache import prebuilt_helpers_dir
from odin_cosim.cosim.columns import RESOLVED_STATUSES
from odin_cosim.cosim.metric_definitions import CONTRACT_KEYS, METRICS
from odin_cosim.model.geometry import VehicleShape, pod_clearance

__all__ = ["columns_of", "obstacle_distances", "distances_library_path", "compute_metrics", "time_to_goal", "net_weight", "summary_notes",
           "RESOLVED_STATUSES", "tracking_errors", "free_tracking_rmse"]


def obstacle_distances(states: np.ndarray, obstacles, shape: VehicleShape | None = None):
    """The clearances of the whole vehicle and of its hull, and the centre distance, at each step.

    Parameters
    ----------
    states : (n, 6) or (n, 12) array
        Position x, y, z and attitude phi, theta, psi first (the plant's states).
    obstacles : sequence of objects with ``center`` and ``radius``
    shape : VehicleShape, optional
        The vehicle: hull sphere and thruster pods (default: the paper's, :mod:`odin_cosim.model.geometry`).

    Returns
    -------
    clearance, hull_clearance, centre_distance : (n,) arrays
        Hull or pod to the nearest obstacle surface, hull sphere alone, centre
        to the nearest obstacle centre (each NaN where there is no obstacle).
    """
    states = np.asarray(states, dtype=float)
    positions, attitudes = states[:, 0:3], states[:, 3:6]
    if not obstacles:
        nan = np.full(len(positions), np.nan)
        return nan, nan.copy(), nan.copy()
    centers = np.array([o.center for o in obstacles], dtype=float)
    radii = np.array([o.radius for o in obstacles], dtype=float)
    shape = VehicleShape.of() if shape is None else shape
    function = _distances_in_c()
    if function is not None and states.ndim == 2 and states.shape[1] >= 6:
        rows = np.ascontiguousarray(states)
        pods = np.ascontiguousarray(shape.pod_centres, dtype=float).reshape(-1, 3)
        out = np.empty((3, len(rows)))
        function(rows.ctypes.data, len(rows), rows.shape[1], centers.ctypes.data, radii.ctypes.data, len(radii),
                 pods.ctypes.data, len(pods), float(shape.hull_radius), float(shape.pod_radius),
                 out[0].ctypes.data, out[1].ctypes.data, out[2].ctypes.data)
        return out[0], out[1], out[2]
    dist = np.linalg.norm(positions[:, None, :] - centers[None, :, :], axis=2)  # once, for the hull and the centre
    hull = (dist - radii[None, :] - shape.hull_radius).min(axis=1)
    return np.minimum(hull, pod_clearance(positions, attitudes, obstacles, shape)), hull, dist.min(axis=1)


_CLEARANCE_SOURCE = Path(__file__).with_name("clearance.c")
_CLEARANCE_FLAGS = ("-O2", "-fPIC", "-shared", "-std=c99", "-ffp-contract=off")
_LOG = logging.getLogger(__name__)


def distances_library_path() -> Path:
    """``clearance.c`` compiled once into ``OTHERS/clearance`` (or copied from
    :func:`~odin_cosim.control.codegen_cache.prebuilt_helpers_dir`); raises CompilerError as the compiler does."""
    return cached_library(_CLEARANCE_SOURCE, helper_cache_root() / "clearance", "odin_clearance", _CLEARANCE_FLAGS,
                          what="building the clearance metrics", prebuilt=prebuilt_helpers_dir())


@functools.lru_cache(maxsize=None)
def _distances_in_c():
    """``odin_obstacle_distances`` of ``clearance.c`` (:func:`distances_library_path`): a run's distances in one
    pass, about 1 ms for a 46 s run against 15 ms in numpy; None (numpy, one warning) where it cannot be."""
    return optional_function(
        distances_library_path, "odin_obstacle_distances",
        [ctypes.c_void_p, ctypes.c_long, ctypes.c_int, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_int,
         ctypes.c_void_p, ctypes.c_int, ctypes.c_double, ctypes.c_double, ctypes.c_void_p, ctypes.c_void_p,
         ctypes.c_void_p],
        None, what="the clearance metrics in C", instead="numpy computes them", log=_LOG)


def _hull_minimum(frame) -> float | None:
    """Smallest hull-sphere clearance of a trajectory (None for a table without the column)."""
    if "hull_clearance_m" not in frame:
        return None
    return float(np.min(frame["hull_clearance_m"].to_numpy()))


def columns_of(frame, names) -> np.ndarray:
    """The columns ``names`` of ``frame`` as one (n, len(names)) float array.

    Column by column: selecting a list of columns makes pandas build an index
    and copy a sub-frame, several times slower on a run's table.
    """
    return np.column_stack([frame[name].to_numpy(dtype=float) for name in names])


def _stat(values: np.ndarray, fn) -> float | None:
    return float(fn(values)) if values.size else None


def time_to_goal(time: np.ndarray, goal_dist: np.ndarray, tolerance: float, reference_end_s: float | None):
    """The first arrival within ``tolerance`` of the goal, or None.

    An arrival counts once the vehicle has been outside the goal's
    neighbourhood before (so a closed path, whose start is near its goal,
    does not arrive at t = 0) or once the reference has reached its end.

    Parameters
    ----------
    time, goal_dist : (n,) arrays
        Sample times (s) and distances to the goal (m).
    tolerance : float
        Goal tolerance (m).
    reference_end_s : float or None
        When the reference reaches the end of the path (s); None: unknown.
    """
    within = goal_dist <= tolerance
    if not within.any():
        return None
    outside = np.flatnonzero(~within)
    index = np.arange(len(within))
    eligible = index > outside[0] if outside.size else np.zeros(len(within), dtype=bool)
    if reference_end_s is not None:
        eligible |= time >= reference_end_s - 1e-9
    arrivals = np.flatnonzero(within & eligible)
    return float(time[arrivals[0]]) if arrivals.size else None


def tracking_errors(frame) -> np.ndarray:
    """The distance of the position from the reference at every communication step (m)."""
    return np.linalg.norm(columns_of(frame, ["x", "y", "z"]) - columns_of(frame, ["ref_x", "ref_y", "ref_z"]), axis=1)


def free_tracking_rmse(frame, influence_m: float) -> tuple[float, int]:
    """The RMS tracking error the tracking requirement judges, and the number of steps it is taken over.

    The steps with an obstacle within ``influence_m`` of the vehicle
    (``clearance_m <= influence_m``) are excused; a step without obstacles
    (clearance NaN or +inf) counts.  0.0 when no step is free.  One function
    for ``metrics.json``'s ``tracking_rmse_m`` and the tracking property
    (:func:`odin_cosim.cosim.properties.check_tracking`), so that what is
    judged is what is shown.
    """
    err = tracking_errors(frame)
    free = ~(frame["clearance_m"].to_numpy() <= influence_m)  # NaN (no obstacles) counts as free
    rmse = float(np.sqrt(np.mean(err[free] ** 2))) if free.any() else 0.0
    return rmse, int(free.sum())


def _empty_metrics(wall_s: float) -> dict:
    """The contract keys of a run that recorded no step (a fault before the first)."""
    out = {key: METRICS[key].empty for key in CONTRACT_KEYS}
    out["tracking_rmse_all_m"] = None
    out["wall_s"] = float(wall_s)
    return out


def _navigation_metrics(frame, n: int) -> dict:
    """``nav_error_rms_m`` and ``nav_error_max_m``: the estimated vs the true position (0 without navigation)."""
    if n == 0 or "nav_error_m" not in frame:
        return {"nav_error_rms_m": 0.0, "nav_error_max_m": 0.0}
    error = frame["nav_error_m"].to_numpy(dtype=float)
    return {"nav_error_rms_m": float(np.sqrt(np.mean(error * error))), "nav_error_max_m": float(np.max(error))}


def compute_metrics(
    frame,
    scenario,
    *,
    wall_s: float,
    statuses,
    thrust_limit: float,
    reference_end_s: float | None = None,
    plant_thrust_max: float | None = None,
) -> dict:
    """The metrics of one run from its trajectory table.

    Parameters
    ----------
    frame : pandas.DataFrame
        The trajectory (TRAJECTORY_COLUMNS); may be empty after a fault at the start.
    scenario : Scenario
        Its ``requirements`` are what the run is judged against.
    wall_s : float
        Wall time of the run (s).
    statuses : sequence of str
        Controller status of every control update.
    thrust_limit : float
        The thruster limit the controller had to respect (N).
    reference_end_s : float, optional
        When the reference reaches the end of the path (s), for ``time_to_goal_s``.
    plant_thrust_max : float, optional
        The plant's saturation (N); default the scenario's plant ``thrust_max``.

    Notes
    -----
    ``safety_violations`` counts the steps with a vehicle clearance (hull and pods) below
    ``requirements.min_clearance_m`` (the user's need), not below the
    controller's ``d_safe`` (a design parameter); both are reported
    (``min_clearance_required_m``, ``d_safe_m``).  ``max_thrust_n`` is the
    largest force the plant applied; ``max_thrust_cmd_n`` the largest
    commanded, and ``saturated_steps`` counts the steps where a command was
    beyond what the plant can apply.  With ``[requirements.stl]`` formulas,
    ``stl`` holds each one's robustness at t = 0, whether it holds and the
    time it is decided (:func:`odin_cosim.cosim.stl.stl_metrics`); without
    formulas there is no ``stl`` key.
    """
    req = scenario.requirements
    if plant_thrust_max is None:
        plant_thrust_max = scenario.plant_parameters().thrust_max
    statuses = list(statuses)
    # "ok_ipopt": the fast solver failed and IPOPT solved the update (recorded, not a failure)
    failures = sum(1 for s in statuses if s not in RESOLVED_STATUSES)
    rescued = sum(1 for s in statuses if s == "ok_ipopt")
    fraction = failures / len(statuses) if statuses else 0.0
    time = frame["time"].to_numpy()
    n = len(time)
    if n == 0:
        out = _empty_metrics(wall_s)
    else:
        pos = columns_of(frame, ["x", "y", "z"])
        ref = columns_of(frame, ["ref_x", "ref_y", "ref_z"])
        clearance = frame["clearance_m"].to_numpy()
        goal = np.asarray(scenario.path.waypoints[-1], dtype=float)
        goal_dist = np.linalg.norm(pos - goal, axis=1)
        solve_ms = frame["solve_ms"].to_numpy()
        solve_ms = solve_ms[np.isfinite(solve_ms)]
        thrust = columns_of(frame, [f"thrust_{i}" for i in range(1, 9)])
        has_obstacles = bool(scenario.obstacles)
        simulated = round(float(time[-1] - time[0]), 9) if n > 1 else 0.0
        final_error = float(goal_dist[-1])
        required_clearance = req.min_clearance_m
        out = {
            "min_clearance_m": float(np.min(clearance)) if has_obstacles else None,
            "collisions": int(np.sum(clearance < 0.0)) if has_obstacles else 0,
            "safety_violations": int(np.sum(clearance < required_clearance)) if has_obstacles else 0,
            "tracking_rmse_m": free_tracking_rmse(frame, req.influence_m)[0],
            "tracking_rmse_all_m": float(np.sqrt(np.mean(np.sum((pos - ref) ** 2, axis=1)))),
            "final_error_m": final_error,
            "goal_reached": bool(final_error <= req.goal_tolerance_m),
            "time_to_goal_s": time_to_goal(time, goal_dist, req.goal_tolerance_m, reference_end_s),
            "max_thrust_n": float(np.max(np.abs(thrust))),
            "solver_failures": failures,
            "solve_ms_median": _stat(solve_ms, np.median),
            "solve_ms_p95": _stat(solve_ms, lambda v: np.percentile(v, 95)),
            "solve_ms_max": _stat(solve_ms, np.max),
            "wall_s": float(wall_s),
            "real_time_factor": float(simulated / wall_s) if wall_s > 0 else None,
        }
    out.update(_extras(frame, scenario, n, thrust_limit, plant_thrust_max))
    out.update(_navigation_metrics(frame, n))
    out.update(
        {
            "control_updates": len(statuses),
            "failed_solve_fraction": fraction,
            "rescued_solves": rescued,
            "max_failed_solve_fraction": req.max_failed_solve_fraction,
            "failed_solve_fraction_exceeded": bool(fraction > req.max_failed_solve_fraction),
            "controller_mode": scenario.controller.mode,
            "solver": _solver_name(scenario.controller),
        }
    )
    if req.stl:  # no key without formulas: metrics.json stays as it was
        from odin_cosim.cosim.stl import evaluate_stl, stl_metrics

        out["stl"] = stl_metrics(evaluate_stl(frame, scenario, req))
    return out


def _solver_name(cfg) -> str | None:
    """The solver of our controller (paper mode: IPOPT); None for a user's controller (its own business)."""
    if cfg.mode == "nmpc":
        return cfg.solver
    return "ipopt" if cfg.mode == "paper" else None


def net_weight(params) -> float:
    """W - B of a parameter set (N): positive sinks (z down), negative rises, 0 neutrally buoyant."""
    return float(params.mass * params.gravity - params.buoyancy)


def _extras(frame, scenario, n: int, thrust_limit: float, plant_thrust_max: float) -> dict:
    """The metrics beyond the contract of docs/file-formats.md."""
    req = scenario.requirements
    cfg = scenario.controller
    has_obstacles = bool(scenario.obstacles)
    out = {
        "min_clearance_required_m": req.min_clearance_m,
        "d_safe_m": cfg.d_safe if cfg.mode == "nmpc" else None,
        "goal_tolerance_m": req.goal_tolerance_m,
        "thrust_limit_n": float(thrust_limit),
        "plant_thrust_max_n": float(plant_thrust_max),
        "net_weight_n": net_weight(scenario.plant_parameters()),
        "sample_time_s": float(cfg.sample_time),
    }
    if n == 0:
        out.update({"tracking_cost": None, "min_centre_distance_m": None, "min_hull_clearance_m": None, "simulated_s": 0.0,
                    "max_thrust_cmd_n": None, "saturated_steps": 0, "overrun_updates": 0})  # fmt: skip
        return out
    time = frame["time"].to_numpy()
    pos = columns_of(frame, ["x", "y", "z"])
    ref = columns_of(frame, ["ref_x", "ref_y", "ref_z"])
    centre = frame["centre_distance_m"].to_numpy()
    angle_err = columns_of(frame, ["phi", "theta", "psi"]) - columns_of(frame, ["ref_phi", "ref_theta", "ref_psi"])
    dt = np.diff(time, prepend=time[0])
    stage = cfg.position_weight * np.sum((pos - ref) ** 2, axis=1) + cfg.angle_weight * np.sum(angle_err**2, axis=1)
    cmd_cols = [f"thrust_cmd_{i}" for i in range(1, 9)]
    commands = columns_of(frame, cmd_cols) if all(c in frame.columns for c in cmd_cols) else None
    out.update(
        {
            "tracking_cost": float(np.sum(stage * dt)),
            "min_centre_distance_m": float(np.min(centre)) if has_obstacles else None,
            "min_hull_clearance_m": _hull_minimum(frame) if has_obstacles else None,
            "simulated_s": round(float(time[-1] - time[0]), 9) if n > 1 else 0.0,
            "max_thrust_cmd_n": float(np.max(np.abs(commands))) if commands is not None else None,
            "saturated_steps": (
                int(np.sum(np.any(np.abs(commands) > plant_thrust_max, axis=1))) if commands is not None else 0
            ),
            "overrun_updates": _overruns(frame, cfg.sample_time),
        }
    )
    return out


def _overruns(frame, sample_time) -> int:
    """Control updates (the rows with a solve time) that took longer than ``sample_time`` seconds."""
    solve_ms = frame["solve_ms"].to_numpy()
    if sample_time is None:
        return 0
    return int(np.sum(solve_ms[np.isfinite(solve_ms)] > float(sample_time) * 1e3))


def summary_notes(metrics: dict) -> list[str]:
    """Sentences the summary and the report add to the table: what a number alone would hide."""
    notes = []
    required_clearance, d_safe = metrics.get("min_clearance_required_m"), metrics.get("d_safe_m")
    if required_clearance is not None:
        text = f"required clearance {required_clearance:g} m of the whole vehicle (hull and thruster pods)"
        notes.append(text + (f" (the controller plans with d_safe = {d_safe:g} m)" if d_safe is not None else ""))
    net = metrics.get("net_weight_n")
    if net is not None and abs(net) > 1e-9:
        way = "sinks" if net > 0 else "rises"
        notes.append(
            f"net weight W - B = {net:+.3g} N: the plant is not neutrally buoyant and {way} without thrust"
        )
    overruns = metrics.get("overrun_updates") or 0
    if overruns:
        rtf = metrics.get("real_time_factor")
        notes.append(
            f"warning: {overruns} of {metrics.get('control_updates')} control updates took longer than the controller's "
            f"sample time {1e3 * (metrics.get('sample_time_s') or 0.0):g} ms (slowest {metrics.get('solve_ms_max'):.4g} ms): it cannot run in real time at this rate"
            + (f" (real-time factor {rtf:.2f})" if isinstance(rtf, float) else "")
        )
    saturated = metrics.get("saturated_steps") or 0
    if saturated:
        notes.append(
            f"commands above the plant's thrust_max = {metrics.get('plant_thrust_max_n'):g} N in {saturated} steps "
            f"(max commanded {metrics.get('max_thrust_cmd_n'):.3g} N, applied {metrics.get('max_thrust_n'):.3g} N)"
        )
    return notes
