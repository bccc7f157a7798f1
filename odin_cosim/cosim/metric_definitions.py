"""The one definition of every metric of a run: its ``metrics.json`` key, unit, format and meaning.

Every reader of metrics takes what it needs from here: the metrics themselves
(:mod:`odin_cosim.cosim.metrics`), the printed summary of ``odin-cosim run``,
the run report's table and key figures, the campaign store's columns and the
bench's per-run keys.  A metric is a :class:`Metric`; :data:`METRICS` maps the
public key to it, and the ordered views (:data:`CONTRACT_KEYS`,
:data:`SUMMARY_KEYS`, :data:`KPI_KEYS`, :data:`BENCH_KEYS`) say which metrics
each reader shows, in its order.

The public keys (``metrics.json``, ``campaign.db`` columns) are the stable
contract of ``docs/file-formats.md``.  In code, each meaning has one name:
the measured clearance is :data:`MIN_CLEARANCE` (key ``min_clearance_m``), the
clearance the requirements ask for is :data:`REQUIRED_CLEARANCE` (key
``min_clearance_required_m``, the value of ``requirements.min_clearance_m``).
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = [
    "Metric",
    "METRICS",
    "CONTRACT_KEYS",
    "SUMMARY_KEYS",
    "KPI_KEYS",
    "BENCH_KEYS",
    "STORED_KEYS",
    "describe",
    "derived_unit_and_label",
    "summary_rows",
    "MIN_CLEARANCE",
    "REQUIRED_CLEARANCE",
    "COLLISIONS",
    "SAFETY_VIOLATIONS",
    "GOAL_REACHED",
    "FINAL_ERROR",
]

_SUFFIX_UNITS = (
    ("_ms", "ms"),
    ("_nm", "N m"),
    ("_mps", "m/s"),
    ("_deg", "deg"),
    ("_rad", "rad"),
    ("_hz", "Hz"),
    ("_pct", "%"),
    ("_kg", "kg"),
    ("_m", "m"),
    ("_s", "s"),
    ("_n", "N"),
)
"""Key suffixes and the units they stand for (a key without a defined unit gets it from its suffix)."""


def derived_unit_and_label(key: str) -> tuple[str, str]:
    """The unit and label a key implies: ``"setup_s"`` -> ``("s", "Setup")``.

    Parameters
    ----------
    key : str
        A metric key.

    Returns
    -------
    unit, label : str
        The unit of the key's suffix ("" without one) and the rest of the key as words.
    """
    key = str(key)
    unit, stem = "", key
    for suffix, suffix_unit in _SUFFIX_UNITS:
        if key.lower().endswith(suffix) and len(key) > len(suffix):
            unit, stem = suffix_unit, key[: -len(suffix)]
            break
    return unit, stem.replace("_", " ").strip().capitalize() or key


@dataclass(frozen=True)
class Metric:
    """One metric of a run."""

    key: str
    """The public key: in ``metrics.json`` and, where stored, the ``campaign.db`` column."""
    description: str
    """What it measures, in one line."""
    kind: type = float
    """Python type of a value (``float``, ``int``, ``bool``, ``str`` or ``dict``); None is allowed for floats (unknown)."""
    label: str | None = None
    """Name in the run report; None: derived from the key (:func:`derived_unit_and_label`)."""
    unit: str | None = None
    """Unit in the run report ("" dimensionless); None: derived from the key's suffix."""
    fmt: str = ""
    """Format spec in the run report ("d" counts, "bool" yes/no, "" four significant digits)."""
    contract: bool = False
    """Whether the key is part of the stable ``metrics.json`` contract."""
    summary_label: str | None = None
    """Name in the summary ``odin-cosim run`` prints; None: not in the summary."""
    summary_unit: str = ""
    """Unit in that summary."""
    kpi_label: str | None = None
    """Short name among the run report's key figures; None: not a key figure."""
    column: str | None = None
    """SQL type of its ``campaign.db`` column, None when the store does not keep it."""
    source: str = "run"
    """Who computes it: "run" (:func:`~odin_cosim.cosim.metrics.compute_metrics`), "master" (the loop's
    timing), or "bench" (a statistic only the bench computes, never in ``metrics.json``)."""

    def __post_init__(self) -> None:
        unit, label = derived_unit_and_label(self.key)
        if self.unit is None:
            object.__setattr__(self, "unit", unit)
        if self.label is None:
            object.__setattr__(self, "label", label)
        if self.source not in ("run", "master", "bench"):
            raise ValueError(f"{self.key}: source={self.source!r} must be 'run', 'master' or 'bench'")

    @property
    def empty(self):
        """The value of a run that recorded no step: 0 for counts, False for flags, None otherwise."""
        return {int: 0, bool: False}.get(self.kind)


_DEFINITIONS = (
    Metric("min_clearance_m", "smallest clearance of the whole vehicle (hull sphere and thruster pods) to the "
           "nearest obstacle surface over the run (m); None without obstacles",
           label="Minimum vehicle clearance (hull and pods)", unit="m", fmt=".3f", contract=True,
           summary_label="min vehicle clearance", summary_unit="m", kpi_label="Min clearance", column="REAL"),
    Metric("min_hull_clearance_m", "smallest clearance of the hull sphere alone (R = 0.2 m) to the nearest "
           "obstacle surface (m); None without obstacles",
           label="Minimum hull clearance (sphere only)", unit="m", fmt=".3f",
           summary_label="min hull clearance", summary_unit="m", column="REAL"),
    Metric("collisions", "communication steps with a clearance < 0", kind=int,
           label="Collision steps (clearance < 0)", unit="steps", fmt="d", contract=True,
           summary_label="steps in collision", kpi_label="Collisions", column="INTEGER"),
    Metric("safety_violations", "communication steps with a clearance below the required clearance", kind=int,
           label="Safety violations (clearance < required minimum)", unit="steps", fmt="d", contract=True,
           summary_label="steps below required", kpi_label="Safety violations", column="INTEGER"),
    Metric("tracking_rmse_m", "root mean square distance of the position from the reference over the steps with "
           "no obstacle within requirements.influence_m of the vehicle: the value the tracking requirement "
           "(requirements.tracking_rmse_m) judges (m); 0 when no step is free of obstacles",
           label="Tracking RMSE away from obstacles", unit="m", fmt=".3f", contract=True,
           summary_label="tracking RMSE (judged)", summary_unit="m", kpi_label="Tracking RMSE", column="REAL"),
    Metric("tracking_rmse_all_m", "root mean square distance of the position from the reference over every step, "
           "those near obstacles included (m); not judged by any requirement",
           label="Tracking RMSE over every step (not judged)", unit="m", fmt=".3f",
           summary_label="tracking RMSE all steps", summary_unit="m"),
    Metric("final_error_m", "distance of the last position from the goal (the path's last waypoint) (m)",
           label="Final position error", unit="m", fmt=".3f", contract=True,
           summary_label="final error", summary_unit="m", kpi_label="Final error", column="REAL"),
    Metric("goal_reached", "whether the final error is within the required goal tolerance", kind=bool,
           label="Goal reached", unit="", fmt="bool", contract=True,
           summary_label="goal reached", kpi_label="Goal reached", column="INTEGER"),
    Metric("time_to_goal_s", "first arrival within the goal tolerance (s); None if the run never arrived",
           label="Time to goal", unit="s", fmt=".2f", contract=True,
           summary_label="time to goal", summary_unit="s", column="REAL"),
    Metric("max_thrust_n", "largest thruster force the plant applied (N)",
           label="Maximum thruster force applied", unit="N", fmt=".2f", contract=True,
           summary_label="max thrust applied", summary_unit="N"),
    Metric("solver_failures", "control updates whose solve failed (IPOPT rescues are not failures)", kind=int,
           label="Solver failures", unit="", fmt="d", contract=True,
           summary_label="solver failures", column="INTEGER"),
    Metric("solve_ms_median", "median wall time of a controller solve (ms)",
           label="Solve time, median", unit="ms", fmt=".2f", contract=True,
           summary_label="solve time median", summary_unit="ms", column="REAL"),
    Metric("solve_ms_p95", "95th percentile of the solve times (ms)",
           label="Solve time, 95th percentile", unit="ms", fmt=".2f", contract=True, kpi_label="Solve time p95"),
    Metric("solve_ms_max", "longest solve (ms)",
           label="Solve time, maximum", unit="ms", fmt=".2f", contract=True,
           summary_label="solve time max", summary_unit="ms", column="REAL"),
    Metric("wall_s", "wall time of the closed loop: the plant's steps and the controller's updates, without "
           "opening the plant or setting up the controller (s)",
           label="Wall-clock time", unit="s", fmt=".2f", contract=True,
           summary_label="wall time", summary_unit="s"),
    Metric("real_time_factor", "simulated time over wall time",
           label="Real-time factor", unit="\u00d7", fmt=".2f", contract=True,
           summary_label="real-time factor", summary_unit="x"),
    Metric("min_clearance_required_m", "the clearance the requirements ask for (requirements.min_clearance_m) (m)",
           label="Required vehicle clearance (requirement)", unit="m", fmt=".3f"),
    Metric("d_safe_m", "the controller's planning margin d_safe (m), a design parameter; None outside NMPC mode",
           label="d_safe (controller design margin)", unit="m", fmt=".3f"),
    Metric("goal_tolerance_m", "the required goal tolerance (requirements.goal_tolerance_m) (m)"),
    Metric("thrust_limit_n", "the thruster force limit the controller had to respect (N)",
           label="Thruster force limit", unit="N", fmt=".2f"),
    Metric("plant_thrust_max_n", "the largest thruster force the plant can apply (N)"),
    Metric("net_weight_n", "W - B of the plant (N): positive sinks, negative rises",
           label="Net weight W \u2212 B of the plant", unit="N", fmt=".3g"),
    Metric("tracking_cost", "integral of the controller's weighted stage cost of the tracking error"),
    Metric("min_centre_distance_m", "smallest distance of the vehicle centre to an obstacle centre (m)",
           label="Minimum centre distance", unit="m", fmt=".3f",
           summary_label="min centre distance", summary_unit="m"),
    Metric("simulated_s", "simulated time from the first to the last recorded step (s)", column="REAL"),
    Metric("max_thrust_cmd_n", "largest thruster force the controller commanded (N)",
           label="Maximum thruster force commanded", unit="N", fmt=".2f"),
    Metric("saturated_steps", "steps with a command beyond the plant's thrust_max", kind=int,
           label="Steps with a command beyond the plant's thrust_max", unit="steps", fmt="d"),
    Metric("control_updates", "controller updates of the run", kind=int, column="INTEGER"),
    Metric("sample_time_s", "the controller's sample time: the period of its updates (s)"),
    Metric("overrun_updates", "control updates whose computation took longer than the controller's sample time "
           "(it could not run in real time at that rate)", kind=int,
           label="Control updates slower than the sample time", unit="", fmt="d"),
    Metric("failed_solve_fraction", "share of the control updates whose solve failed"),
    Metric("rescued_solves", "updates the fast solver failed and IPOPT solved", kind=int),
    Metric("max_failed_solve_fraction", "the share of failed solves the requirements allow"),
    Metric("failed_solve_fraction_exceeded", "whether more solves failed than the requirements allow", kind=bool),
    Metric("controller_mode", "the controller's mode (nmpc, paper; python or fmu for a user's controller)", kind=str),
    Metric("solver", "the solver of the run (fast or ipopt; None for a user's controller)", kind=str),
    Metric("controller", "which controller of the user's ran (python or fmu only): its identity record "
           "(kind, name, file, SHA-256; the module, or the FMU's GUID / instantiation token), "
           "odin_cosim.cosim.identity", kind=dict, label="Controller"),
    Metric("first_detection_s", "per obstacle index: the time (s) the sonar first detected it ([perception]; "
           "0 without it, null never seen)", kind=dict, label="First detection", source="master"),
    Metric("obstacles_seen", "obstacles the controller came to know during the run (all without [perception])",
           kind=int, fmt="d", unit="", column="INTEGER", source="master"),
    Metric("perceived_obstacles", "the obstacles as the controller knew them at the end ([perception]): index, "
           "center, radius (the mean of the detections), detections, known_since_s", kind=list,
           label="Perceived obstacles", source="master"),
    Metric("faults", "the thruster faults of the run: each [[faults]] entry, applied_from_s and known_at_s "
           "(null: not within the run)", kind=list, label="Thruster faults", source="master"),
    Metric("faults_applied", "thruster faults that acted within the run", kind=int, fmt="d", unit="",
           column="INTEGER", source="master"),
    Metric("events", "the fault and delay events within the run, in time order: t_s, kind (command_delay, "
           "thruster_fault, fault_known), thruster (null for the delay), detail", kind=list, label="World events",
           source="master"),
    Metric("setup_s", "wall time of the set-up: controller, reference path and plant (s)", source="master"),
    Metric("warm_up_s", "the controller's first solve, made before t = 0 during the set-up (s)", source="master"),
    Metric("loop_s", "wall time of the closed loop (s)", source="master"),
    Metric("controller_s", "wall time of the controller's updates in the loop (s)", source="master"),
    Metric("prep_ms_median", "median preparation time of the real-time iteration (solver = \"rti\"), done after an "
           "update's feedback and not in solve_ms (ms; null without it)", source="master"),
    Metric("prep_ms_max", "longest preparation of the real-time iteration (ms; null without it)", source="master"),
    Metric("blasfeo", "the BLASFEO kernels the fast solver's HPIPM ran on: haswell (AVX2, FMA), generic (CasADi's) "
           "or named ($ODIN_COSIM_BLASFEO); they round differently (odin_cosim.control.blasfeo); null without the "
           "fast solver", kind=str, source="master"),
    Metric("nav_error_rms_m", "root mean square distance of the position the controller got from the true one, "
           "at its updates (m); 0 without [navigation]", label="Navigation error (RMS)", unit="m", fmt=".3f",
           summary_label="navigation error rms", summary_unit="m", column="REAL"),
    Metric("nav_error_max_m", "largest distance of the position the controller got from the true one (m); 0 "
           "without [navigation]", label="Navigation error (max)", unit="m", fmt=".3f",
           summary_label="navigation error max", summary_unit="m", column="REAL"),
    Metric("master_overhead_us_per_step", "loop time beside the controller, per communication step (us)",
           source="master"),
    Metric("solve_ms_p99", "99th percentile of the per-update solve times over the bench's repetitions (ms)",
           source="bench"),
)  # fmt: skip

METRICS: dict[str, Metric] = {m.key: m for m in _DEFINITIONS}
"""Every defined metric by its public key."""

CONTRACT_KEYS: tuple[str, ...] = tuple(m.key for m in _DEFINITIONS if m.contract)
"""The ``metrics.json`` keys that are a stable contract, in the file's order."""

SUMMARY_KEYS: tuple[str, ...] = (
    "min_clearance_m", "min_hull_clearance_m", "min_centre_distance_m", "safety_violations", "collisions",
    "tracking_rmse_m", "tracking_rmse_all_m", "nav_error_rms_m", "nav_error_max_m",
    "final_error_m", "goal_reached", "time_to_goal_s", "max_thrust_n", "solver_failures",
    "solve_ms_median", "solve_ms_max", "wall_s", "real_time_factor",
)  # fmt: skip
"""The metrics the summary of ``odin-cosim run`` prints, in its order."""

KPI_KEYS: tuple[str, ...] = (
    "goal_reached", "min_clearance_m", "collisions", "safety_violations", "tracking_rmse_m", "final_error_m",
    "solve_ms_p95",
)  # fmt: skip
"""The run report's key figures, in their order."""

BENCH_KEYS: tuple[str, ...] = (
    "solve_ms_median", "solve_ms_p95", "solve_ms_max", "solve_ms_p99", "tracking_cost", "tracking_rmse_m",
    "min_clearance_m", "safety_violations", "solver_failures", "master_overhead_us_per_step", "wall_s",
    "real_time_factor", "controller_s", "control_updates",
)  # fmt: skip
"""The keys the bench reports for every (scenario, solver) run, in its order."""

STORED_KEYS: tuple[str, ...] = tuple(m.key for m in _DEFINITIONS if m.column is not None)
"""The metrics the campaign store keeps as columns of its ``runs`` table."""

MIN_CLEARANCE = METRICS["min_clearance_m"]
"""The measured clearance: the smallest over the run."""
REQUIRED_CLEARANCE = METRICS["min_clearance_required_m"]
"""The clearance the requirements ask for (``requirements.min_clearance_m``)."""
COLLISIONS = METRICS["collisions"]
"""Steps in contact."""
SAFETY_VIOLATIONS = METRICS["safety_violations"]
"""Steps below the required clearance."""
FINAL_ERROR = METRICS["final_error_m"]
"""Distance from the goal at the end."""
GOAL_REACHED = METRICS["goal_reached"]
"""Whether the run ended within the goal tolerance."""


def _check_views() -> None:
    for name, keys, attribute in (("SUMMARY_KEYS", SUMMARY_KEYS, "summary_label"), ("KPI_KEYS", KPI_KEYS, "kpi_label")):
        labelled = {m.key for m in _DEFINITIONS if getattr(m, attribute) is not None}
        if set(keys) != labelled or len(keys) != len(labelled):
            raise RuntimeError(f"{name} must list each metric with a {attribute} once")
    unknown = [k for k in BENCH_KEYS if k not in METRICS]
    if unknown or len(METRICS) != len(_DEFINITIONS):
        raise RuntimeError(f"metric keys defined twice or bench keys undefined: {unknown}")


_check_views()


def describe(key: str) -> Metric:
    """The definition of ``key``, or one derived from the key alone for a key defined nowhere.

    Parameters
    ----------
    key : str
        A ``metrics.json`` key (a user's controller or an STL requirement may add keys of its own).

    Returns
    -------
    Metric
    """
    key = str(key)
    return METRICS.get(key) or Metric(key, "")


def summary_rows() -> tuple[tuple[str, str, str], ...]:
    """``(key, label, unit)`` of every row of the summary ``odin-cosim run`` prints, in order."""
    return tuple((k, METRICS[k].summary_label, METRICS[k].summary_unit) for k in SUMMARY_KEYS)
