"""What the controller FMU is made of, from a scenario: its variables, its generated C header, its resources.

:func:`controller_design` derives, from a scenario, everything the C
controller (``fmus/odin_nmpc/controller.c``) needs: the tracking OCP and its
dimensions (:func:`odin_cosim.control.controller.tracking_design`, the
function :class:`~odin_cosim.control.controller.NMPCController` uses), the
fast solver's vectors (:func:`odin_cosim.control.fast_solver.driver_vectors`
with :class:`~odin_cosim.control.fast_solver.FastSolver`'s defaults), the
layouts of the OCP's variables and parameters, the tables (hover thrust, LQR
gain, allocation matrix and pseudo-inverse, the prediction model) and the
settings; :func:`design_header` writes them as ``odin_nmpc_design.h``.
:data:`VARIABLES` is the FMU's interface, the one list that the header and
both ``modelDescription.xml`` versions are written from.  Private to
:mod:`odin_cosim.exchange.controller_export`.
"""

from __future__ import annotations

import inspect
import math
from dataclasses import dataclass

import numpy as np

from odin_cosim.control.apf import MIN_CLEARANCE
from odin_cosim.control.controller import tracking_design
from odin_cosim.control.estimator import observer_gain_matrix
from odin_cosim.control.fast_solver import DEFAULT_OPTIONS, MAX_MAGNITUDE, driver_vectors
from odin_cosim.control.ocp import FAR_AWAY
from odin_cosim.control.reference import DETOUR_MARGIN, ReferencePath
from odin_cosim.errors import FMUError
from odin_cosim.fmu import _codegen
from odin_cosim.model.allocation import Allocator
from odin_cosim.model.dynamics import CURRENT_NAMES, STATE_NAMES, THRUSTER_NAMES
from odin_cosim.model.linearization import hover_point

__all__ = ["MODEL_IDENTIFIER", "CVariable", "VARIABLES", "ControllerDesign", "controller_design", "design_header",
           "c_double", "obstacles_csv", "path_csv"]

MODEL_IDENTIFIER = "ODIN_NMPC"
"""Model identifier of the controller FMU: its binary is ``binaries/<platform>/ODIN_NMPC.so``."""


@dataclass(frozen=True)
class CVariable:
    """One scalar variable of the controller FMU, in value-reference order."""

    name: str
    vr: int
    kind: str
    """time | state | current | thrust | status | failure | solve_time | compiled | tunable | bound (cosimulation.h's
    kinds)."""
    causality: str
    variability: str
    initial: str | None
    type: str
    """``"Real"`` or ``"Integer"`` (FMI 2.0 names; FMI 3.0: Float64, Int32)."""
    unit: str | None
    description: str
    start: float | int | None = None


_COMPILED = (
    ("position_weight", "1/m2", "Stage weight of each position error (compiled into the OCP)"),
    ("angle_weight", "1/rad2", "Stage weight of each Euler angle error (compiled into the OCP)"),
    ("input_weight", "1/N2", "Weight of each thruster force's deviation from hover (compiled into the OCP)"),
    ("d_safe", "m", "Required hull clearance to every obstacle surface (compiled into the OCP)"),
    ("sample_time", "s", "Controller period: a new command at every multiple (compiled into the OCP)"),
    ("thrust_limit", "N", "Bound on each thruster force (compiled into the OCP)"),
)
_TUNABLE = (
    ("speed", "m/s", "Speed of the reference along its detoured path (takes effect when initialization ends)"),
    ("k_rep", "J", "APF gain"),
    ("apf_influence", "m", "APF influence distance, a hull clearance"),
    ("sensor_range", "m", "APF sensor range, vehicle centre to obstacle centre"),
)
_STATUS_DESCRIPTION = ("Where the command came from: -1 no update yet (hover thrust), 0 SQP converged, 1 SQP "
                       "iteration limit, 2 robust retry after a failed QP, 3 fallback shifted plan, 4 fallback LQR "
                       "hold, 5 fallback hover thrust (non-finite state)")
_FAILURE_DESCRIPTION = ("Why the update's solve was not used: 0 none, 1 QP failure, 2 non-finite iterate, 3 bad "
                        "input (non-finite or beyond 1e8), 4 non-finite control, 5 out of memory")


def _variables() -> tuple[CVariable, ...]:
    out = [CVariable("time", 0, "time", "independent", "continuous", None, "Real", "s", "Simulation time")]

    def add(*args, **kwargs):
        out.append(CVariable(args[0], len(out), *args[1:], **kwargs))

    for name, unit, text in zip(STATE_NAMES, _codegen.STATE_UNITS, _codegen._STATE_DESCRIPTIONS):
        add(name, "state", "input", "continuous", None, "Real", unit, f"Measured state: {text}")
    for name in CURRENT_NAMES:
        add(name, "current", "input", "continuous", None, "Real", "m/s",
            f"Current estimate, inertial {name[-1]} (the prediction assumes it constant)")
    for name in THRUSTER_NAMES:
        add(name, "thrust", "output", "discrete", "exact", "Real", "N", f"Commanded force of thruster {name[-1]}")
    add("solver_status", "status", "output", "discrete", "exact", "Integer", None, _STATUS_DESCRIPTION)
    add("failure_reason", "failure", "output", "discrete", "exact", "Integer", None, _FAILURE_DESCRIPTION)
    add("solve_time", "solve_time", "output", "discrete", "exact", "Real", "s",
        "Wall time of the last control update (the first update's warm-up solve not included; with solver rti "
        "the preparation of the next update not included)")
    for name, unit, text in _COMPILED:
        add(name, "compiled", "parameter", "fixed", "exact", "Real", unit, text)
    for name, unit, text in _TUNABLE:
        add(name, "tunable", "parameter", "fixed", "exact", "Real", unit, text)
    for side, text in (("min", "Lower"), ("max", "Upper")):
        for name in THRUSTER_NAMES:
            add(f"thrust_{side}_{name[-1]}", "bound", "input", "discrete", None, "Real", "N",
                f"{text} bound of thruster {name[-1]}'s force from now on (a known fault: dead 0 and 0, stuck its "
                f"force twice, weak +-gain times thrust_limit; within +-thrust_limit, the start)")
    return tuple(out)


VARIABLES: tuple[CVariable, ...] = _variables()
"""The controller FMU's variables in value-reference order (start values are the scenario's: see
:meth:`ControllerDesign.variables`)."""


def _first_vr(kind: str) -> int:
    return next(v.vr for v in VARIABLES if v.kind == kind)


@dataclass(frozen=True)
class ControllerDesign:
    """Everything the controller FMU compiles in, from one scenario."""

    scenario: object
    """The scenario (odin_cosim.scenario.definition.Scenario)."""
    tracking: object
    """:class:`odin_cosim.control.controller.TrackingDesign` of the scenario."""
    setup: np.ndarray
    """The driver's setup vector (``odin_sqp_create``)."""
    retry_setup: np.ndarray | None
    """The retry instance's setup vector, or None."""
    run: np.ndarray
    """The driver's run vector (entries 0 and 8 replaced per solve)."""
    max_iter: int
    """SQP iterations of a warm-started solve."""
    cold_max_iter: int
    """SQP iterations of a cold solve (no multipliers: the warm-up, after a hold, the retry)."""
    u_hover: np.ndarray
    """The hover thrust (8, N): the OCP's input reference, the first guess, the output before the first update."""
    lqr_gain: np.ndarray
    """The station-keeping fallback's gain (8 x 12)."""
    allocation: np.ndarray
    """The allocation matrix E (6 x 8)."""
    allocation_pinv: np.ndarray
    """Its pseudo-inverse (8 x 6), numpy's."""
    model: np.ndarray
    """The prediction model's parameter vector."""
    samples_per_segment: int
    """Sub-intervals per spline piece of the reference's tables (ReferencePath's default)."""
    offset_free: bool = False
    """Offset-free control: the FMU runs the disturbance observer on the states it is given (as the master runs
    :class:`~odin_cosim.control.estimator.DisturbanceObserver` for the Python controller) and predicts with it."""
    observer_gain: np.ndarray | None = None
    """The observer's ``gain M / T`` (6 x 6, :func:`~odin_cosim.control.estimator.observer_gain_matrix`); None
    without offset-free control."""

    def compiled_values(self) -> dict[str, float]:
        """The exported values of the parameters compiled into the OCP, by name."""
        st = self.tracking.settings
        return {"position_weight": st.position_weight, "angle_weight": st.angle_weight,
                "input_weight": st.input_weight, "d_safe": st.d_safe, "sample_time": st.sample_time,
                "thrust_limit": self.tracking.limit}

    def tunable_values(self) -> dict[str, float]:
        """The exported values of the parameters that take effect at run time, by name."""
        cfg = self.scenario.controller
        return {"speed": float(self.scenario.path.speed), "k_rep": float(cfg.resolved_k_rep()),
                "apf_influence": float(cfg.resolved_apf_influence()), "sensor_range": float(cfg.sensor_range)}

    def start_values(self) -> dict[str, float | int]:
        """Every variable's start value (None for ``time``)."""
        sc = self.scenario
        values: dict = dict(zip(STATE_NAMES, map(float, sc.start_state)))
        values |= dict(zip(CURRENT_NAMES, map(float, sc.current)))
        values |= dict(zip(THRUSTER_NAMES, map(float, self.u_hover)))
        values |= {"solver_status": -1, "failure_reason": 0, "solve_time": 0.0}
        limit = float(self.tracking.limit)
        values |= {f"thrust_{side}_{name[-1]}": sign * limit for side, sign in (("min", -1.0), ("max", 1.0))
                   for name in THRUSTER_NAMES}
        return values | self.compiled_values() | self.tunable_values()

    def variables(self) -> list[CVariable]:
        """:data:`VARIABLES` with this scenario's start values."""
        starts = self.start_values()
        return [CVariable(**{**v.__dict__, "start": starts.get(v.name)}) for v in VARIABLES]


def controller_design(scenario, obstacle_slots: int | None = None) -> ControllerDesign:
    """The design of the controller FMU of ``scenario`` (an ``nmpc`` scenario with the fast solver)."""
    model = scenario.model_parameters_resolved()
    cfg = scenario.controller
    tracking = tracking_design(model, cfg, len(scenario.obstacles), obstacle_slots=obstacle_slots)
    vectors = driver_vectors(tracking.problem, **DEFAULT_OPTIONS)
    retry = None if vectors.retry_options is None else driver_vectors(tracking.problem, **vectors.retry_options)
    if retry is not None and not np.array_equal(retry.run, vectors.run):
        raise FMUError("the fast solver's retry runs with other run settings than its first attempt; "
                       "controller.c passes one run vector to both")
    allocator = Allocator(model, tracking.limit)
    _, u_hover = hover_point(model)
    samples = inspect.signature(ReferencePath).parameters["samples_per_segment"].default
    offset_free = "tau_d" in tracking.problem.layout["p"]
    return ControllerDesign(
        scenario=scenario, tracking=tracking, setup=vectors.setup,
        retry_setup=None if retry is None else retry.setup, run=vectors.run, max_iter=vectors.max_iter,
        cold_max_iter=vectors.cold_max_iter, u_hover=np.asarray(u_hover, dtype=float),
        lqr_gain=np.asarray(tracking.lqr_gain, dtype=float), allocation=allocator.e_matrix,
        allocation_pinv=allocator.e_pinv, model=np.asarray(model.to_vector(), dtype=float),
        samples_per_segment=int(samples), offset_free=offset_free,
        observer_gain=observer_gain_matrix(model, tracking.sample_time) if offset_free else None,
    )


# --------------------------------------------------------------------------- C text

def c_double(value) -> str:
    """A double as C source that parses to the same bits (Python's shortest round-trip repr)."""
    v = float(value)
    if not math.isfinite(v):
        raise FMUError(f"the controller FMU cannot compile in the non-finite value {v!r}")
    text = repr(v)
    return text if ("." in text or "e" in text or "n" in text) else text + ".0"


def _bounds_array(name: str, values) -> str:
    """A table of bounds: an infinite one as ``HUGE_VAL`` (math.h), the rest as :func:`c_double`."""
    vals = np.asarray(values, dtype=float).ravel()
    body = ", ".join(("HUGE_VAL" if v > 0 else "-HUGE_VAL") if math.isinf(v) else c_double(v) for v in vals)
    return f"static const double {name}[{max(vals.size, 1)}] = {{{body or '0.0'}}};"


def _array(name: str, values) -> str:
    vals = np.asarray(values, dtype=float).ravel()
    body = ", ".join(c_double(v) for v in vals)
    return f"static const double {name}[{max(vals.size, 1)}] = {{{body or '0.0'}}};"


def _macros(pairs) -> list[str]:
    return [f"#define {name} {value}" for name, value in pairs]


def design_header(design: ControllerDesign, token: str) -> str:
    """The text of ``odin_nmpc_design.h``: the dimensions, layouts, settings and tables controller.c compiles."""
    sc, td = design.scenario, design.tracking
    cfg, st, pr = sc.controller, td.settings, td.problem
    w, p = pr.layout["w"], pr.layout["p"]
    names = ", ".join(f'"{v.name}"' for v in VARIABLES)
    compiled = design.compiled_values()
    lines = [
        "/* odin_nmpc_design.h -- generated by odin_cosim.exchange.controller_export from the scenario "
        f"{sc.name!r}: what the controller compiles in (do not edit; re-export instead) */",
        "#ifndef ODIN_NMPC_DESIGN_H", "#define ODIN_NMPC_DESIGN_H", "",
        f'#define NMPC_TOKEN "{token}"',
        "/* the tracking OCP: horizon, control horizon, sizes of w, p and g, obstacle slots, model parameters */",
        *_macros([("NMPC_N", pr.n_intervals), ("NMPC_NC", pr.n_controls), ("NMPC_NW", pr.n_w), ("NMPC_NP", pr.n_p),
                  ("NMPC_NG", pr.lbg.size), ("NMPC_SLOTS", pr.obstacle_slots), ("NMPC_N_PARAMS", design.model.size)]),
        "/* offsets of the blocks of w (X, U, S) and p (NLPProblem.layout) */",
        *_macros([(f"NMPC_W_{name}", sl.start) for name, sl in w.items()]),
        *_macros([(f"NMPC_P_{name.upper()}", sl.start) for name, sl in p.items()]),
        "/* what is on: constraints compiled in, asked for, the APF, the reference's detour, the retry, the "
        "real-time iteration */",
        *_macros([("NMPC_CONSTRAINTS", int(bool(st.obstacle_constraints))),
                  ("NMPC_OBSTACLE_CONSTRAINTS_ASKED", int(bool(cfg.obstacle_constraints))),
                  ("NMPC_APF", int(bool(cfg.apf))), ("NMPC_AVOIDS", int(bool(cfg.apf) or bool(cfg.obstacle_constraints))),
                  ("NMPC_HAS_RETRY", int(design.retry_setup is not None)),
                  ("NMPC_RTI", int(cfg.solver == "rti")), ("NMPC_OFFSET_FREE", int(design.offset_free)),
                  ("NMPC_MAX_ITER", design.max_iter), ("NMPC_COLD_MAX_ITER", design.cold_max_iter),
                  ("NMPC_SAMPLES_PER_SEGMENT", design.samples_per_segment)]),
        "/* settings (m, s, N, J) */",
        *_macros([(f"NMPC_{name.upper()}", f"({c_double(value)})") for name, value in [
            ("sample_time", compiled["sample_time"]), ("thrust_limit", compiled["thrust_limit"]),
            ("d_safe", st.d_safe), ("clearance_margin", st.clearance_margin), ("obstacle_reach", st.obstacle_reach),
            ("vehicle_radius", st.vehicle_radius), ("keep_clear_radius", td.keep_clear_radius),
            ("detour_margin", DETOUR_MARGIN), ("min_clearance", MIN_CLEARANCE), ("far_away", FAR_AWAY),
            ("max_magnitude", MAX_MAGNITUDE), *design.tunable_values().items()]]),
        "/* the driver's vectors (FastSolver's defaults) */",
        _array("nmpc_setup", design.setup),
        _array("nmpc_retry_setup", design.retry_setup if design.retry_setup is not None else design.setup),
        _array("nmpc_run", design.run),
        "/* tables: hover thrust, LQR gain (8 x 12), E (6 x 8), E^+ (8 x 6), the prediction model */",
        _array("nmpc_u_hover", design.u_hover), _array("nmpc_lqr_gain", design.lqr_gain),
        _array("nmpc_allocation", design.allocation), _array("nmpc_allocation_pinv", design.allocation_pinv),
        _array("nmpc_model", design.model),
        "/* the problem's own bounds of w (a known fault replaces the controls') */",
        _bounds_array("nmpc_lbw", pr.lbw), _bounds_array("nmpc_ubw", pr.ubw),
        "/* offset-free control: the disturbance observer's gain M / T (6 x 6; zeros without it) */",
        _array("nmpc_observer_gain", design.observer_gain if design.observer_gain is not None else np.zeros((6, 6))),
        "/* start values of the inputs: the scenario's start state and current */",
        _array("nmpc_start_state", sc.start_state), _array("nmpc_start_current", sc.current),
        "/* the FMI variables (value references 0 ..) */",
        *_macros([("NMPC_N_VARIABLES", len(VARIABLES)), ("NMPC_VR_STATES", _first_vr("state")),
                  ("NMPC_VR_CURRENT", _first_vr("current")), ("NMPC_VR_THRUSTS", _first_vr("thrust")),
                  ("NMPC_VR_STATUS", _first_vr("status")), ("NMPC_VR_FAILURE", _first_vr("failure")),
                  ("NMPC_VR_SOLVE_TIME", _first_vr("solve_time")), ("NMPC_VR_COMPILED", _first_vr("compiled")),
                  ("NMPC_VR_TUNABLES", _first_vr("tunable")), ("NMPC_VR_BOUNDS", _first_vr("bound"))]),
        f"static const char *const nmpc_variable_names[NMPC_N_VARIABLES] = {{{names}}};",
        _array("nmpc_compiled_values", [compiled[name] for name, _, _ in _COMPILED]),
        "", "#endif", "",
    ]
    return "\n".join(lines)


def _check_kinds() -> None:
    order = ["time", "state", "current", "thrust", "status", "failure", "solve_time", "compiled", "tunable", "bound"]
    kinds = [v.kind for v in VARIABLES]
    if [k for i, k in enumerate(kinds) if i == 0 or kinds[i - 1] != k] != order:
        raise FMUError(f"the controller FMU's variables must come in the blocks {order} (cosimulation.c's kind_of)")


_check_kinds()


# --------------------------------------------------------------------------- resources

def obstacles_csv(obstacles) -> str:
    """``resources/obstacles.csv``: header ``x,y,z,radius``, one obstacle per row (m)."""
    rows = ["x,y,z,radius"] + [",".join(repr(float(v)) for v in (*o.center, o.radius)) for o in obstacles]
    return "\n".join(rows) + "\n"


def path_csv(path) -> str:
    """``resources/path.csv``: header ``x,y,z``, one waypoint per row (m)."""
    rows = ["x,y,z"] + [",".join(repr(float(v)) for v in w) for w in path.waypoints]
    return "\n".join(rows) + "\n"
