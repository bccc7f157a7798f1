"""Properties a closed-loop run must satisfy, each with a quantitative margin.

Every property is evaluated on every communication step of a
:class:`~odin_cosim.cosim.results.RunResult` against the run's
:class:`~odin_cosim.scenario.requirements.Requirements` (what the user needs),
never against a controller setting: the controller's ``d_safe`` is a design
parameter, recorded beside the requirement in the verdict's details but never
its pass mark.  Each returns a :class:`Verdict` whose ``margin`` says how far
the run is from failing (>= 0: held; the more negative, the worse), or None
when the property does not apply (safety in a field without obstacles).  The
search (:mod:`odin_cosim.verify.search`) drives hypothesis toward small
margins.  See ``docs/verification.md``.

The STL formulas of ``requirements.stl`` are properties too, one per formula,
named ``stl.NAME`` (:data:`STL_PREFIX`): the margin is the formula's
robustness at t = 0 (:mod:`odin_cosim.cosim.stl`, ``docs/stl.md``).
:func:`property_names` lists the properties of a set of requirements and
:func:`check_property` judges any of them by name.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from odin_cosim.errors import InputError
from odin_cosim.scenario.requirements import Requirements
from odin_cosim.cosim.columns import TAU_COLUMNS, THRUST_COLUMNS
from odin_cosim.model.allocation import allocation_matrix

__all__ = [
    "Verdict",
    "run_fault",
    "fault_sentence",
    "requirements_of",
    "check_safety",
    "check_tracking",
    "check_actuators",
    "check_solver_health",
    "PROPERTIES",
    "STL_PREFIX",
    "FALSIFIED_BY_FAULT",
    "check_stl",
    "property_names",
    "check_property",
    "evaluate_all",
]

NO_OBSTACLES = "no obstacles"
"""Note of a safety verdict on a field without obstacles: nothing to measure."""

FALSIFIED_BY_FAULT = "falsified by fault"
"""The outcome of every property on a run that a fault ended (:attr:`Verdict.fault`)."""


def run_fault(result) -> str | None:
    """The fault that ended a run, as one sentence (``"controller error at t = 3.00 s: ..."``); None when none did.

    Every fault kind the master records counts (an FMU error, a controller
    error, a divergence, an interrupt): the run did not finish.
    """
    return fault_sentence(getattr(result, "error", None))


def fault_sentence(error: dict | None) -> str | None:
    """A run's recorded fault ``{"kind", "step", "time", "message"}`` as one sentence; None for None."""
    if not error:
        return None
    kind = str(error.get("kind", "error")).replace("_", " ")
    return f"{kind} at t = {float(error.get('time', 0.0)):.2f} s: {error.get('message')}"


def _judged(verdict: Verdict, fault: str | None) -> Verdict:
    """``verdict`` as the verdict of a run that ``fault`` ended (unchanged without a fault)."""
    if fault is None:
        return verdict
    own_failure = not verdict.held and verdict.margin is not None
    margin = verdict.margin if own_failure else -math.inf
    return dataclasses.replace(verdict, held=False, margin=margin, fault=fault,
                               details={**verdict.details, "fault": fault})


@dataclass(frozen=True)
class Verdict:
    """The outcome of one property on one run.

    Attributes
    ----------
    name : str
        Property name.
    held : bool
        Whether the property held on every communication step.
    margin : float or None
        Distance from failing (>= 0 when held), in the property's unit; None
        when the property does not apply to the run (see ``note``).
    unit : str
        Unit of ``margin``.
    details : dict
        The quantities the verdict was computed from.
    note : str or None
        Why there is no margin (e.g. ``"no obstacles"``).
    fault : str or None
        The fault that ended the run (:func:`run_fault`), when one did: the
        property is then falsified by fault (``held`` False), whatever the
        steps before the fault measured, since a run that did not finish is
        no evidence that a property held.  ``margin`` is -inf unless the
        steps before the fault falsified the property on their own (then it
        is their margin); ``details["fault"]`` repeats the fault.
    """

    name: str
    held: bool
    margin: float | None
    unit: str
    details: dict = field(default_factory=dict)
    note: str | None = None
    fault: str | None = None

    @property
    def by_fault(self) -> bool:
        """True when the fault alone falsifies the property (the steps before it did not: margin -inf)."""
        return self.fault is not None and self.margin == -math.inf

    @property
    def outcome(self) -> str:
        """``"held"``, ``"falsified"`` or ``"falsified by fault"`` (the word the console and verification.json use).

        A property the steps before a fault falsified on their own is ``"falsified"`` (its ``fault`` still says
        how the run ended).
        """
        if self.by_fault:
            return FALSIFIED_BY_FAULT
        return "held" if self.held else "falsified"

    def missed(self) -> str:
        """The sentence of a property that does not hold, naming the requirement it misses."""
        if self.by_fault:
            return f"{self.name}: {FALSIFIED_BY_FAULT}: {self.fault}"
        d = self.details
        if self.name == "safety":
            return (f"safety: min clearance {d.get('min_clearance_m'):.3f} m < requirements.min_clearance_m = "
                    f"{d.get('required_clearance_m'):g} m ({d.get('violating_steps')} steps below)")
        if self.name == "tracking":
            parts = []
            if d.get("rmse_free_m", 0.0) > d.get("required_rmse_m", math.inf) or not math.isfinite(d.get("rmse_free_m", 0.0)):
                parts.append(f"RMS error {d.get('rmse_free_m'):.3f} m > requirements.tracking_rmse_m = {d.get('required_rmse_m'):g} m")
            if not d.get("final_error_m", 0.0) <= d.get("goal_tolerance_m", math.inf):
                parts.append(f"final error {d.get('final_error_m'):.3f} m > requirements.goal_tolerance_m = {d.get('goal_tolerance_m'):g} m")
            return "tracking: " + ("; ".join(parts) or f"margin {self.margin:.4g} m")
        if self.name == "actuators":
            return (f"actuators: max thrust {d.get('max_thrust_n'):.4g} N beyond the limit {d.get('thrust_limit_n'):g} N "
                    f"(+ requirements.thrust_tolerance_n), or tau mismatch {d.get('tau_mismatch'):.3g} > requirements.tau_tolerance")
        if self.name == "solver_health":
            if d.get("nan_or_fmu_error"):
                return "solver_health: NaN in the trajectory or an FMU error"
            return (f"solver_health: {d.get('failed_solves')} of {d.get('control_updates')} solves failed, more than "
                    f"requirements.max_failed_solve_fraction = {d.get('allowed_fraction'):g}")
        if self.name.startswith(STL_PREFIX):
            robustness, decided = d.get("robustness"), d.get("decided_at_s")
            at = f" (decided at t = {decided:.2f} s)" if decided is not None else ""
            why = f"; {self.note}" if self.note else ""
            return (f"{self.name}: robustness {robustness:.4g}{at} < 0 for requirements.{self.name} = "
                    f"{d.get('formula')!r}{why}")
        return f"{self.name}: margin {self.margin} {self.unit}"


def requirements_of(scenario, requirements: Requirements | None = None) -> Requirements:
    """The requirements a run of ``scenario`` is judged against.

    An explicit ``requirements`` wins; otherwise the scenario's own
    ``[requirements]`` table (``scenario.requirements``); otherwise the
    defaults, with the scenario's top-level ``goal_tolerance`` (its alias of
    ``goal_tolerance_m``) where the scenario has one.
    """
    if requirements is not None:
        if not isinstance(requirements, Requirements):
            raise TypeError(f"requirements={requirements!r} must be a Requirements")
        return requirements
    own = getattr(scenario, "requirements", None)
    if isinstance(own, Requirements):
        return own
    tolerance = getattr(scenario, "goal_tolerance", None)
    if tolerance is not None:
        return Requirements(goal_tolerance_m=float(tolerance))
    return Requirements()


def _controller_d_safe(scenario) -> float | None:
    controller = getattr(scenario, "controller", None)
    if getattr(controller, "user", None) is not None:  # a user's controller has no d_safe of ours
        return None
    value = getattr(controller, "d_safe", None)
    return float(value) if value is not None else None


def check_safety(result, requirements: Requirements | None = None) -> Verdict:
    """Vehicle clearance (hull and thruster pods) >= ``requirements.min_clearance_m`` at every communication step.

    The margin is the minimum clearance minus the required clearance (m).
    The controller's ``d_safe`` is reported in the details, not used.  A run
    without obstacles has nothing to measure: held, margin None, note
    ``"no obstacles"``.
    """
    required_clearance = requirements_of(result.scenario, requirements).min_clearance_m
    frame = result.trajectory
    d_safe = _controller_d_safe(result.scenario)
    clearance = frame["clearance_m"].to_numpy()
    base = {"required_clearance_m": required_clearance, "controller_d_safe_m": d_safe}
    if not result.scenario.obstacles or not np.isfinite(clearance).any():
        return Verdict("safety", True, None, "m", {"min_clearance_m": None, **base}, note=NO_OBSTACLES)
    worst = int(np.nanargmin(clearance))
    margin = float(clearance[worst] - required_clearance)
    return Verdict(
        "safety",
        margin >= 0.0,
        margin,
        "m",
        {
            "min_clearance_m": float(clearance[worst]),
            **base,
            "at_time_s": float(frame["time"].iloc[worst]),
            "violating_steps": int(np.sum(clearance < required_clearance)),
        },
    )


def check_tracking(result, requirements: Requirements | None = None) -> Verdict:
    """RMS error to the reference away from obstacles within the requirement, and the goal reached by the end.

    The margin is the smaller of ``tracking_rmse_m - rmse`` and
    ``goal_tolerance_m - final_error`` (m); steps with an obstacle within
    ``influence_m`` of the hull are excused from the RMS error.
    """
    from odin_cosim.cosim.metrics import free_tracking_rmse

    req = requirements_of(result.scenario, requirements)
    frame = result.trajectory
    pos = frame[["x", "y", "z"]].to_numpy()
    rmse, free_steps = free_tracking_rmse(frame, req.influence_m)  # metrics.json's tracking_rmse_m
    goal = np.asarray(result.scenario.path.waypoints[-1], dtype=float)
    final_error = float(np.linalg.norm(pos[-1] - goal))
    tol = req.goal_tolerance_m
    if not np.isfinite(rmse) or not np.isfinite(final_error):
        margin = -math.inf
    else:
        margin = min(req.tracking_rmse_m - rmse, tol - final_error)
    return Verdict(
        "tracking",
        margin >= 0.0,
        float(margin),
        "m",
        {
            "rmse_free_m": rmse,
            "required_rmse_m": req.tracking_rmse_m,
            "final_error_m": final_error,
            "goal_tolerance_m": tol,
            "free_steps": free_steps,
        },
    )


def check_actuators(result, requirements: Requirements | None = None) -> Verdict:
    """No thruster force beyond its limit and the recorded tau equal to E u; margin = limit - max |u| (N).

    The slack on the limit and on tau are ``thrust_tolerance_n`` and ``tau_tolerance``.
    """
    req = requirements_of(result.scenario, requirements)
    frame = result.trajectory
    thrust = frame[THRUST_COLUMNS].to_numpy()
    tau = frame[TAU_COLUMNS].to_numpy()
    limit = float(result.metrics["thrust_limit_n"])
    e_matrix = allocation_matrix(result.scenario.plant_parameters())
    tau_error = float(np.max(np.abs(thrust @ e_matrix.T - tau))) if len(tau) else 0.0
    peak = float(np.max(np.abs(thrust))) if thrust.size else 0.0
    margin = limit + req.thrust_tolerance_n - peak
    if not np.isfinite(peak):
        margin = -math.inf
    held = margin >= 0.0 and tau_error <= req.tau_tolerance
    if tau_error > req.tau_tolerance:
        margin = min(margin, -tau_error)
    return Verdict(
        "actuators",
        held,
        float(margin),
        "N",
        {"max_thrust_n": peak, "thrust_limit_n": limit, "tau_mismatch": tau_error},
    )


def check_solver_health(result, requirements: Requirements | None = None) -> Verdict:
    """No NaN anywhere and failed solves within ``max_failed_solve_fraction``; margin = allowed - actual fraction."""
    req = requirements_of(result.scenario, requirements)
    frame = result.trajectory
    numeric = frame.drop(columns=["solver_status", "solve_ms", "clearance_m", "hull_clearance_m", "centre_distance_m"],
                         errors="ignore")
    has_nan = bool(numeric.isna().to_numpy().any()) or result.fmu_error is not None
    updates = max(1, int(result.metrics.get("control_updates", 1)))
    failures = int(result.metrics.get("solver_failures", 0))
    fraction = failures / updates
    margin = -1.0 if has_nan else req.max_failed_solve_fraction - fraction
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
            "allowed_fraction": req.max_failed_solve_fraction,
        },
    )


PROPERTIES = {
    "safety": check_safety,
    "tracking": check_tracking,
    "actuators": check_actuators,
    "solver_health": check_solver_health,
}
"""The properties by name, in report order."""


STL_PREFIX = "stl."
"""The prefix of an STL formula's property name: formula ``reach`` of ``[requirements.stl]`` is ``stl.reach``."""


def check_stl(result, requirements: Requirements | None, formula: str) -> Verdict:
    """The verdict of STL formula ``formula`` (its name in ``requirements.stl``) on a run.

    The margin is the robustness at t = 0 (None when +inf: nothing to
    measure, held); the unit the signals' common unit.  The details give the
    formula, its robustness, the time it is decided and the signals it reads.
    """
    from odin_cosim.cosim.stl import evaluate_formula, formula_unit

    req = requirements_of(result.scenario, requirements)
    formulas = req.formulas()
    if formula not in formulas:
        raise InputError(f"formula={formula!r} is not in requirements.stl ({', '.join(formulas) or 'none'})")
    outcome = evaluate_formula(result.trajectory, result.scenario, req, formula, formulas[formula])
    details = {
        "formula": outcome.formula,
        "robustness": outcome.robustness,
        "decided_at_s": outcome.decided_at_s,
        "signals": ", ".join(outcome.signals),
        "sampling_period_s": outcome.period_s,
    }
    return Verdict(STL_PREFIX + formula, outcome.holds, outcome.margin, formula_unit(outcome.signals), details,
                   note=outcome.note)


def property_names(requirements: Requirements | None = None) -> tuple[str, ...]:
    """The properties a run is judged by: the built-in ones, then ``stl.NAME`` per formula of ``requirements``."""
    formulas = requirements.stl if requirements is not None else ()
    return tuple(PROPERTIES) + tuple(STL_PREFIX + name for name, _ in formulas)


def check_property(name: str, result, requirements: Requirements | None = None) -> Verdict:
    """The verdict of property ``name`` (a built-in one or ``stl.NAME``) on a run (falsified by fault on a faulted run)."""
    if name in PROPERTIES:
        return _judged(PROPERTIES[name](result, requirements), run_fault(result))
    if name.startswith(STL_PREFIX):
        return _judged(check_stl(result, requirements, name.removeprefix(STL_PREFIX)), run_fault(result))
    raise ValueError(f"property {name!r} is unknown; the properties are {', '.join(PROPERTIES)} and stl.NAME")


def evaluate_all(result, requirements: Requirements | None = None) -> dict[str, Verdict]:
    """Every property's verdict on one run, against ``requirements`` (default: the run's own), STL formulas last.

    On a run that a fault ended every verdict is falsified by fault (:attr:`Verdict.fault`).
    """
    req = requirements_of(result.scenario, requirements)
    fault = run_fault(result)
    out = {name: _judged(check(result, req), fault) for name, check in PROPERTIES.items()}
    for name, _ in req.stl:
        out[STL_PREFIX + name] = _judged(check_stl(result, req, name), fault)
    return out
