"""The controllers the co-simulation master drives: our NMPC-APF and the published one.

Both follow a setup-then-step lifecycle: construct one from what it needs (the
prediction model's parameters, its own :class:`ControllerSettings`, the path,
the obstacles and the current; this builds the optimal control problem, the
solver, the reference and the APF once), then call :meth:`update` every
controller period with the measured state; it returns a
:class:`ControlDecision` (the 8 thruster forces to apply, the reference used,
the solver status and time).  :func:`make_controller` takes those parts from a
scenario.
"""

from __future__ import annotations

import functools
import logging
import math
import time
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from odin_cosim.control.apf import RepulsiveField, paper_apf_force, rotation_body_to_inertial
from odin_cosim.control.decision import ControlDecision
from odin_cosim.control.fast_solver import MAX_MAGNITUDE
from odin_cosim.control.lqr import terminal_weight
from odin_cosim.control.native import (MAX_SLOTS, UPDATE_ACCEPTED, UPDATE_BAD_INPUT, UPDATE_DRIVER_ERROR, Actuation,
                                       SolveInputs, UpdateStep, controller_library)
from odin_cosim.control.ocp import FAR_AWAY, MAX_OBSTACLES, OCPSettings, build_paper_ocp, build_tracking_ocp
from odin_cosim.control.ocp_settings import obstacle_slots_for
from odin_cosim.control.problem_memo import tracking_problem
from odin_cosim.control.reference import PaperProgress, ReferencePath, TimeShiftedReference, _clip
from odin_cosim.control.solver_base import SolveOutput
from odin_cosim.control.solvers import IpoptSolver, make_solver
from odin_cosim.errors import SolverError
from odin_cosim.model.allocation import Allocator, bounded_allocation, known_fault_bounds
from odin_cosim.model.dynamics import N_STATES
from odin_cosim.model.linearization import hover_point
from odin_cosim.model.parameters import VehicleParameters
from odin_cosim.scenario.controller_settings import ControllerSettings

__all__ = [
    "ControlDecision",
    "ControllerSettings",
    "NMPCController",
    "PaperController",
    "make_controller",
    "runs_own_update",
    "matlab_cost_weights",
    "PAPER_RATE_WEIGHT",
    "STATUS_OK",
    "STATUS_RESCUED",
    "STATUS_SHIFTED",
    "STATUS_HOLD",
    "SUCCESS_STATUSES", "prepare_solvers", "TrackingDesign", "tracking_design"]

LOG = logging.getLogger(__name__)

STATUS_OK = "ok"
"""The configured solver solved the update."""
STATUS_RESCUED = "ok_ipopt"
"""The fast solver failed and IPOPT, warm-started on the same problem, solved it."""
STATUS_SHIFTED = "fallback_shifted"
"""No solve: the next move of the last good plan is applied."""
STATUS_HOLD = "fallback_hold"
"""No solve and no plan left: LQR station keeping at the pose where the plan ran out."""
SUCCESS_STATUSES = (STATUS_OK, STATUS_RESCUED)
"""Statuses of an update whose control came from a successful solve."""

_SLOT_ORDER_MARGIN = 1e-9
"""Distance (m) kept from a gap between two ranked clearances, against rounding, in the obstacle slots' skip."""

_SOLVER_ERRORS = (SolverError, RuntimeError, ValueError, ArithmeticError, OSError)
"""What a solver call may raise that the controller turns into a failed solve (recorded, never raised)."""


@lru_cache(maxsize=32)
def _tracking_problem(settings: OCPSettings, terminal_key: bytes):
    # Building the OCP takes a few tens of ms; verification runs hundreds of
    # scenarios with the same settings (obstacles, reference and current are
    # parameters of the problem; the number of obstacle slots, 1-8, is a
    # setting), so they share it.  The problem is immutable:
    # it holds no iterate, and every controller makes its own solver for it.
    # A process that meets a shape built before on this machine gets its facts from the solver cache and
    # builds the CasADi expressions only if something asks for them (odin_cosim.control.problem_memo).
    return tracking_problem(settings, terminal_key, functools.partial(build_tracking_ocp, settings))


@lru_cache(maxsize=16)
def _shared_ipopt(settings: OCPSettings, terminal_key: bytes) -> IpoptSolver:
    # Constructing IPOPT takes about a second.  IpoptSolver keeps no iterate
    # between calls (every solve starts from the guess and multipliers passed
    # in), so one instance serves every controller of these settings.
    return IpoptSolver(_tracking_problem(settings, terminal_key))


def _solver_for(name: str, settings: OCPSettings, terminal_key: bytes):
    if name == "ipopt":
        return _shared_ipopt(settings, terminal_key)
    return make_solver(name, _tracking_problem(settings, terminal_key))


@lru_cache(maxsize=8)
def _paper_solver(sample_time: float, horizon: int, control_horizon: int, output_weights: tuple, tau_limit,
                  rate_weight: float):
    # Building the paper OCP and its IPOPT instance takes 0.3-0.9 s; a campaign runs
    # hundreds of scenarios with the same settings in one worker process. The
    # IPOPT instance keeps no state between solves (the warm start is the controller's).
    problem = build_paper_ocp(sample_time=sample_time, horizon=horizon, control_horizon=control_horizon,
                              output_weights=list(output_weights), rate_weight=rate_weight, tau_limit=tau_limit)
    return problem, IpoptSolver(problem)


def _obstacle_arrays(obstacles) -> tuple[np.ndarray, np.ndarray]:
    if not obstacles:
        return np.zeros((0, 3)), np.zeros(0)
    centers = np.array([o.center for o in obstacles], dtype=float)
    radii = np.array([o.radius for o in obstacles], dtype=float)
    return centers, radii


def _finite_position(x: np.ndarray) -> np.ndarray:
    """``np.nan_to_num(x[0:3])``: the position with a non-finite entry as 0 (or +-1.8e308), a fresh array."""
    position = x[0:3]
    if math.isfinite(position[0]) and math.isfinite(position[1]) and math.isfinite(position[2]):
        return position.copy()
    return np.nan_to_num(position)


@dataclass(frozen=True)
class TrackingDesign:
    """What :class:`NMPCController` derives from its model and settings before any solve (see :func:`tracking_design`)."""

    limit: float
    """The thruster limit in effect (N)."""
    sample_time: float
    """The controller period (s)."""
    keep_clear_radius: float
    """The radius (m) around the centre kept ``d_safe`` from every obstacle."""
    terminal_weight: np.ndarray
    """The 12x12 terminal cost (discrete LQR at hover)."""
    lqr_gain: np.ndarray
    """The 8x12 LQR gain of the station-keeping fallback."""
    settings: OCPSettings
    """The tracking OCP's settings."""
    solver_key: tuple
    """``(settings, terminal weight bytes)``: the key of the shared problem and solvers."""
    problem: object
    """The tracking OCP (:class:`~odin_cosim.control.ocp.NLPProblem`, shared by every controller of these settings)."""


def tracking_design(model: VehicleParameters, settings: ControllerSettings, n_obstacles: int, *,
                    obstacle_slots: int | None = None) -> TrackingDesign:
    """The limit, radii, LQR terminal cost and gain, OCP settings and problem of our controller.

    Parameters
    ----------
    model : VehicleParameters
        The prediction model's parameters.
    settings : ControllerSettings
        The controller's settings.
    n_obstacles : int
        How many obstacles the scenario has (the constraints are compiled in only with some, in
        :func:`~odin_cosim.control.ocp_settings.obstacle_slots_for` slots).
    obstacle_slots : int, optional
        Slots to compile instead (the controller FMU's export option); with it the constraints are
        compiled in whenever the settings ask for them, obstacles or none.
    """
    limit = settings.thrust_limit_for(model)
    sample_time = float(settings.sample_time)
    keep_clear_radius = settings.keep_clear_radius_for(model)
    q_diag = [settings.position_weight] * 3 + [settings.angle_weight] * 3
    p_term, lqr_gain = terminal_weight(model, sample_time, q_diag, settings.input_weight)
    constrained = n_obstacles > 0 or obstacle_slots is not None
    ocp = OCPSettings.from_controller(
        settings,
        thrust_limit=limit,
        vehicle_radius=keep_clear_radius,
        obstacle_constraints=bool(settings.obstacle_constraints) and constrained,
        obstacle_slots=obstacle_slots_for(n_obstacles, MAX_OBSTACLES) if obstacle_slots is None else obstacle_slots,
        terminal_weight=p_term,
        offset_free=settings.resolved_offset_free(),
    )
    key = (ocp, p_term.tobytes())
    return TrackingDesign(limit, sample_time, keep_clear_radius, p_term, lqr_gain, ocp, key, _tracking_problem(*key))


class NMPCController:
    """Our NMPC-APF controller (``[controller] mode = "nmpc"``).

    Parameters
    ----------
    model : odin_cosim.model.parameters.VehicleParameters
        The prediction model's parameters.
    settings : ControllerSettings
        The controller's settings (kept as :attr:`config`).
    path : odin_cosim.scenario.definition.PathSpec
        The waypoints and the speed of the reference.
    obstacles : sequence of Obstacle, optional
        Each with ``center`` and ``radius`` (m).
    current : array_like, optional
        The ocean current (m/s, inertial) the prediction assumes.
    start_state : array_like, optional
        The 12 states of the first update, solved in advance (see
        :meth:`_warm_up`); default the origin at rest.
    obstacle_capacity : int, optional
        How many obstacles the controller may come to know during the run
        (:meth:`observe_obstacles`); the OCP's obstacle slots are sized for
        them so that the problem's shape never changes mid-run.  Default:
        ``len(obstacles)``.
    """

    parameters_seen = None
    """A function ``(controller, t, p)`` set on the class, called with the parameter vector of every update
    that solves in full, once it is made (the peer benchmark records the updates with it); None: none."""

    def __init__(self, model: VehicleParameters, settings: ControllerSettings, path, obstacles=(),
                 current=(0.0, 0.0, 0.0), *, start_state=None, obstacle_capacity: int | None = None) -> None:
        cfg = self.config = settings
        self.params = model
        self._param_vector = self.params.to_vector()
        self.current = np.asarray(current, dtype=float)
        self.centers, self.radii = _obstacle_arrays(obstacles)
        self._path = path
        self.reference = ReferencePath.for_controller(path, obstacles, cfg, self.params)
        capacity = len(self.radii) if obstacle_capacity is None else max(int(obstacle_capacity), len(self.radii))
        design = tracking_design(model, cfg, capacity)
        self.limit = design.limit
        self.sample_time = design.sample_time
        self.keep_clear_radius = design.keep_clear_radius
        self.lqr_gain = design.lqr_gain
        self.settings = design.settings
        self._solver_key = design.solver_key
        self.problem = design.problem
        self.solver = _solver_for(cfg.solver, *self._solver_key)
        self._rescue = None if cfg.solver == "ipopt" else False  # IPOPT fallback, made at the first need
        self.allocator = Allocator(self.params, self.limit)
        _, self.u_hover = hover_point(self.params)
        self.apf = (RepulsiveField.for_obstacles(obstacles, cfg, hull_radius=self.keep_clear_radius)
                    if cfg.apf and len(self.radii) > 0 else None)
        self._w = None
        self._lam_x = None
        self._lam_g = None
        self._plan = None
        self._plan_age = 0
        self._u_prev = self.u_hover.copy()
        self._hold_state = None
        self._warm = None
        # facts of the problem the update reads every period
        lay = self.problem.layout
        self._n_p = self.problem.n_p
        self._slots = self.problem.obstacle_slots
        self._no_obstacles = (np.full((self._slots, 3), FAR_AWAY), np.zeros(self._slots))
        self._slot_order: bytes | None = None
        self._slot_arrays = self._no_obstacles
        self._slot_quiet: tuple[list, float] | None = None  # (position, radius): the slots hold within it
        self._w_states = lay["w"]["X"]
        self._x0_rows = slice(lay["w"]["X"].start, lay["w"]["X"].start + N_STATES)
        self._p_centers = lay["p"].get("centers")
        self._p_radii = lay["p"].get("radii")
        self._offset_free = bool(self.settings.offset_free)
        self._tau_d = np.zeros(6)
        self._u_ref = self.u_hover
        order = ("x0", "ref", "x_terminal", "u_ref", "u_prev", "centers", "radii", "v_c", "params")
        order += ("tau_d",) if self._offset_free else ()
        if tuple(lay["p"]) != order:
            raise ValueError(f"the tracking OCP's parameter blocks {tuple(lay['p'])} are not {order}")
        self._obstacle_rows = bool(self.settings.obstacle_constraints)
        self._u_lo = self._u_hi = None  # the thruster bounds of a known fault (observe_thrusters); None: +-limit
        self._bounds = None
        self._rti = cfg.solver == "rti"
        self._prepared: tuple[float, np.ndarray] | None = None  # (time, reference) of the QP the RTI prepared
        # the update's arithmetic before and after its solve in C (the controller FMU's planning.c and actuation.c)
        library = controller_library()
        self._actuation = self._solve_inputs = None
        if library is not None:
            self._actuation = Actuation(library, self.allocator.e_matrix, self.allocator.e_pinv, self.limit)
            self._actuation.set_apf(self.apf)
            if self.problem.obstacle_slots <= MAX_SLOTS:
                self._solve_inputs = SolveInputs(library, self.problem, self.settings, self.sample_time,
                                                 self._param_vector, self.current, self._obstacle_rows, FAR_AWAY)
                self._solve_inputs.set_obstacles(self.centers, self.radii)
        self._step = self._update_step()  # the whole update in one C call where nothing goes wrong
        self._warm_up(np.zeros(N_STATES) if start_state is None else start_state)

    def observe_obstacles(self, obstacles, t: float = 0.0) -> None:
        """Plan from now on around ``obstacles`` (what the vehicle perceives) instead of the ones it had.

        The centres and radii, the APF, the OCP's obstacle slots (their number
        fixed at construction) and the reference's detours change; the
        reference keeps its arc length at ``t`` (:class:`TimeShiftedReference`),
        so the time law stays continuous.
        """
        cfg = self.config
        self.centers, self.radii = _obstacle_arrays(obstacles)
        fresh = ReferencePath.for_controller(self._path, obstacles, cfg, self.params)
        self.reference = TimeShiftedReference.continuing(self.reference, fresh, t)
        self.apf = (RepulsiveField.for_obstacles(obstacles, cfg, hull_radius=self.keep_clear_radius)
                    if cfg.apf and len(self.radii) > 0 else None)
        if self._actuation is not None:
            self._actuation.set_apf(self.apf)
        if self._solve_inputs is not None:
            self._solve_inputs.set_obstacles(self.centers, self.radii)
        self._step = self._update_step()  # for the new reference
        self._slot_order = None
        self._slot_quiet = None
        self._prepared = None  # prepared for the obstacles known before

    def observe_thrusters(self, faults, t: float = 0.0) -> None:
        """Plan from now on with the known thruster ``faults`` (each ``thruster``, ``effect``, ``value_n``, ``gain``).

        A dead thruster is bounded to 0 N, a stuck one to its force, a weak one
        to ``gain`` times the limit, in the OCP (every solver takes the bounds of
        the controls per solve: the fast one keeps its compiled code and speed)
        and in the allocation of the APF's term.
        """
        lo, hi = known_fault_bounds(faults, self.limit)
        pr = self.problem
        lbw, ubw = pr.lbw.copy(), pr.ubw.copy()
        lbw[pr.layout["w"]["U"]] = np.tile(lo, pr.n_controls)
        ubw[pr.layout["w"]["U"]] = np.tile(hi, pr.n_controls)
        self._u_lo, self._u_hi, self._bounds = lo, hi, (lbw, ubw)
        if self._actuation is not None:
            self._actuation.set_bounds(lo, hi)
        self._prepared = None  # prepared with the bounds before

    def _allocate(self, tau: np.ndarray) -> np.ndarray:
        """Thrusts for ``tau`` within the limit, over the thrusters that work (the known faults fixed)."""
        if self._u_lo is None:
            return self.allocator.bounded(tau)
        fixed = self._u_lo == self._u_hi
        u = np.where(fixed, self._u_lo, 0.0)
        e = self.allocator.e_matrix
        u[~fixed] = bounded_allocation(e[:, ~fixed], tau - e[:, fixed] @ u[fixed], self.limit)
        return _clip(u, self._u_lo, self._u_hi)

    def _warm_up(self, start_state) -> None:
        """Solve the first update's problem from ``start_state`` now, so that the solve at t = 0 starts warm.

        The solution is the initial guess of the first update (not shifted:
        same time) and nothing else changes.  Its time is in :attr:`warm_up_ms`.
        """
        x0 = np.asarray(start_state, dtype=float)
        self.warm_up_ms = 0.0
        """Wall time of the warm-up solve (ms)."""
        if x0.shape != (N_STATES,) or not np.all(np.isfinite(x0)):
            return
        p = self._parameters(0.0, x0)[0]
        out = self._call(self.solver, p, self._initial_guess(x0))
        self.warm_up_ms = out.solve_ms
        if out.success:
            self._warm = (x0, out.w, out.lam_x, out.lam_g)

    def _parameters(self, t: float, x: np.ndarray, position: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(parameter vector, reference horizon) of the update at ``t`` from ``x``.

        ``position`` is ``x[0:3]`` with non-finite entries as 0 (:func:`_finite_position`; made here when not given).
        """
        pr = self.problem
        ref = self.reference.horizon(t, self.sample_time, pr.n_intervals + 1)
        centers, radii = self._nearest_obstacles(_finite_position(x) if position is None else position)
        # pr.pack(x0=..., ref=..., ...) of these blocks, in the layout's order (checked at construction)
        blocks = (x, ref.ravel(), self._terminal_target(ref), self._u_ref, self._u_prev,
                  centers.ravel(), radii, self.current, self._param_vector)
        p = np.concatenate(blocks + (self._tau_d,) if self._offset_free else blocks)
        if p.size != self._n_p:
            raise ValueError(f"the parameter blocks have {p.size} entries, the problem has {self._n_p} parameters")
        return p, ref

    def set_disturbance(self, tau_d) -> None:
        """The estimated generalized body force disturbance (6: N, N m) the next updates predict with.

        Offset-free control (``offset_free``): the prediction adds ``tau_d`` to
        ``E u``, and the input cost's reference becomes the thrust that holds the
        vehicle against it (``u_hover - E^+ tau_d``).  Without offset-free
        control the estimate is ignored.  A non-finite estimate is ignored.
        """
        if not self._offset_free:
            return
        tau_d = np.asarray(tau_d, dtype=float)
        if tau_d.shape != (6,) or not np.isfinite(tau_d).all():
            return
        self._tau_d = tau_d.copy()
        if self._actuation is not None:  # the C's sum, as the controller FMU's and the master's period loop's
            self._u_ref = self._actuation.offset_free_reference(self.u_hover, tau_d)
        else:
            self._u_ref = self.u_hover - self.allocator.minimum_norm(tau_d)

    def _nearest_obstacles(self, position: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(slots x 3 centres, slots radii): the nearest obstacles first, then far-away empty slots (read only)."""
        if not self.radii.size:
            return self._no_obstacles
        quiet = self._slot_quiet
        if quiet is not None and math.dist(quiet[0], position.tolist()) < quiet[1]:
            return self._slot_arrays  # no clearance can have changed enough to reorder the slots
        d = self.centers - position
        clearance = np.sqrt(np.add.reduce(d * d, axis=1)) - self.radii  # np.linalg.norm(d, axis=1), its own ops
        ranked = np.argsort(clearance, kind="stable")
        order = ranked[: self._slots]
        # a clearance moves by at most the distance moved: the order of the slots (and which obstacles fill them)
        # holds while the distance moved is below half the smallest gap between consecutive ranked clearances
        gaps = np.diff(clearance[ranked[: self._slots + 1]])
        slack = 0.5 * float(gaps.min()) - _SLOT_ORDER_MARGIN if gaps.size else math.inf
        self._slot_quiet = (position.tolist(), slack) if slack > 0 else None
        key = order.tobytes()
        if key != self._slot_order:  # the slots change only when the nearest obstacles change order
            centers = np.full((self._slots, 3), FAR_AWAY)
            radii = np.zeros(self._slots)
            centers[: len(order)] = self.centers[order]
            radii[: len(order)] = self.radii[order]
            self._slot_order, self._slot_arrays = key, (centers, radii)
        return self._slot_arrays

    def _terminal_target(self, ref: np.ndarray) -> np.ndarray:
        velocity = (ref[-1, 0:3] - ref[-2, 0:3]) / self.sample_time - self.current
        rotation = rotation_body_to_inertial(0.0, 0.0, ref[-1, 5])
        target = np.zeros(N_STATES)
        target[0:6] = ref[-1]
        target[6:9] = rotation.T @ velocity
        return target

    def _initial_guess(self, x: np.ndarray) -> np.ndarray:
        pr = self.problem
        w0 = np.zeros(pr.n_w)
        w0[pr.layout["w"]["X"]] = np.tile(x, pr.n_intervals + 1)
        w0[pr.layout["w"]["U"]] = np.tile(self.u_hover, pr.n_controls)
        return w0

    def _rows_in_reach(self, x: np.ndarray, w0: np.ndarray, p: np.ndarray, position: np.ndarray | None = None) -> int | None:
        """Obstacle slots whose clearance rows the fast solver needs at this update (None: all).

        The slots hold the nearest obstacles first; one is in reach when its
        hull clearance from ``x`` is below the required clearance plus the
        warm start's largest predicted travel plus ``obstacle_reach``.
        ``position`` is ``x[0:3]`` with non-finite entries as 0 (made here when not given).
        """
        if not (self._obstacle_rows and getattr(self.solver, "name", None) == "fast"):  # FastSolver (also "rti")
            return None
        st = self.settings
        centers = p[self._p_centers].reshape(-1, 3)
        radii = p[self._p_radii]
        pos = _finite_position(x) if position is None else position
        moves = w0[self._w_states].reshape(-1, N_STATES)[:, 0:3] - pos
        travel = np.maximum.reduce(np.sqrt(np.add.reduce(moves * moves, axis=1)))  # np.linalg.norm(axis=1).max()
        reach = st.d_safe + st.clearance_margin + travel + st.obstacle_reach
        if not math.isfinite(reach):
            return None
        d = centers - pos
        clearance = np.sqrt(np.add.reduce(d * d, axis=1)) - radii - st.vehicle_radius
        return int(np.count_nonzero((radii > 0) & (clearance <= reach)))

    def _solve(self, p: np.ndarray, w0: np.ndarray, rows: int | None = None, *,
               first: SolveOutput | None = None) -> tuple[SolveOutput, str]:
        """The configured solver (or its result ``first``, made already), then IPOPT on the same problem when it
        fails; never raises."""
        out = self._call(self.solver, p, w0, rows) if first is None else first
        if out.success or self._rescue is None:
            return out, STATUS_OK
        if self._rescue is False:
            self._rescue = _shared_ipopt(*self._solver_key)
        again = self._call(self._rescue, p, w0)
        again.solve_ms += out.solve_ms
        again.status = f"{out.status}; ipopt:{again.status}"
        return again, STATUS_RESCUED

    def _call(self, solver, p: np.ndarray, w0: np.ndarray, rows: int | None = None) -> SolveOutput:
        start = time.perf_counter()
        try:
            if self._bounds is not None:  # a known thruster fault: its bounds, from a guess within them
                w0 = np.clip(w0, *self._bounds)
                if rows is not None:
                    return solver.solve(p, w0, self._lam_x, self._lam_g, path_rows=rows, bounds=self._bounds)
                return solver.solve(p, w0, self._lam_x, self._lam_g, bounds=self._bounds)
            if rows is not None:
                return solver.solve(p, w0, self._lam_x, self._lam_g, path_rows=rows)
            return solver.solve(p, w0, self._lam_x, self._lam_g)
        except _SOLVER_ERRORS as exc:
            return self._raised(solver, w0, exc, start)

    def _raised(self, solver, w0: np.ndarray, exc: Exception, start: float) -> SolveOutput:
        """The failed solve of ``solver`` that raised ``exc`` (logged), from the guess ``w0`` at ``start``."""
        LOG.warning("solver %s raised %s: %s", getattr(solver, "name", solver), type(exc).__name__, exc)
        pr = self.problem
        return SolveOutput(
            w=w0.copy(),
            lam_x=np.zeros(pr.n_w),
            lam_g=np.zeros(pr.lbg.size),
            success=False,
            status=f"exception:{type(exc).__name__}: {exc}",
            solve_ms=(time.perf_counter() - start) * 1e3,
            iterations=0,
        )

    def _fallback(self, x: np.ndarray) -> tuple[np.ndarray, str]:
        """The move when no solve is usable: the last plan's next move, else LQR station keeping."""
        pr = self.problem
        if self._plan is not None and self._plan_age + 1 < len(self._plan):
            self._plan_age += 1
            self._w = pr.shifted(self._w)
            return self._plan[self._plan_age].copy(), STATUS_SHIFTED
        self._w = None
        self._plan = None
        self._lam_x = self._lam_g = None
        if self._hold_state is None:
            self._hold_state = np.concatenate([x[0:6], np.zeros(6)])
        return self._u_ref - self.lqr_gain @ (x - self._hold_state), STATUS_HOLD

    def _apply(self, x: np.ndarray, u_nmpc: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(thrust to apply, clipped NMPC move): saturation and the APF's term (in C where it is built)."""
        if self._actuation is not None:
            return self._actuation(x, u_nmpc)
        if self._u_lo is None:
            u = _clip(u_nmpc, -self.limit, self.limit)
        else:
            u = _clip(u_nmpc, self._u_lo, self._u_hi)
        if self.apf is None:
            return u.copy(), u
        tau_apf = np.zeros(6)
        tau_apf[0:3] = self.apf.body_force(x[0:6])
        return self._allocate(self.allocator.tau(u) + tau_apf), u

    def update(self, t: float, x: np.ndarray) -> ControlDecision:
        """Solve the OCP from state ``x`` at time ``t`` and return the thrust to apply.

        A failed solve (the solver's status, an exception it raised, or a
        non-finite control from it, the APF or the allocation) applies the
        fallback and is recorded in the decision's statuses; the thrust
        returned is always finite.
        """
        pr = self.problem
        x = np.asarray(x, dtype=float)
        prepared, self._prepared = self._prepared, None
        if prepared is not None and abs(prepared[0] - t) <= 1e-9 * max(1.0, abs(t)) and self.solver.prepared:
            return self._rti_update(t, x, prepared[1])
        if self._solve_inputs is not None:
            if self._in_one_call():
                return self._update_step_in_c(t, x)
            return self._update_in_c(t, x)
        position = _finite_position(x)
        p, ref = self._parameters(t, x, position)
        if self._warm is not None:
            # the first update: the warm-up's solution (same time, no shift) and its multipliers
            _, w_warm, self._lam_x, self._lam_g = self._warm
            self._warm = None
            w0 = w_warm.copy()
        elif self._w is None:
            w0 = self._initial_guess(x)
        else:
            w0 = pr.shifted(self._w)
        w0[self._x0_rows] = x
        if self.parameters_seen is not None:
            self.parameters_seen(t, p)
        out, status = self._solve(p, w0, self._rows_in_reach(x, w0, p, position))
        return self._decide(t, x, ref, out, status)

    def _update_step(self):
        """(:class:`~odin_cosim.control.native.UpdateStep`, the solver it calls) of the fast solver in full over a
        :class:`ReferencePath` with its horizon in C, else None."""
        entry = getattr(self.solver, "driver_entry", None)
        if self._solve_inputs is None or self._actuation is None or self._rti or entry is None \
                or getattr(self.solver, "name", None) != "fast" or type(self.reference) is not ReferencePath:
            return None
        horizon = self.reference.horizon_kernel()
        if horizon is None:
            return None
        offsets = self.sample_time * np.arange(self.problem.n_intervals + 1)  # ReferencePath.horizon's own
        step = UpdateStep(controller_library(), horizon, offsets, self._solve_inputs, self._actuation, entry(),
                          MAX_MAGNITUDE)
        return step, self.solver

    def _guess_source(self, x: np.ndarray) -> tuple[np.ndarray | None, np.ndarray | None]:
        """(the solution to shift, or None; the guess as it is, or None) of the update from ``x``: the first update
        takes the warm-up's solution (same time, no shift) and its multipliers, one after a fallback to station
        keeping the initial guess, the others the last solution shifted."""
        if self._warm is not None:
            _, w0, self._lam_x, self._lam_g = self._warm
            self._warm = None
            return None, w0
        if self._w is None:
            return None, self._initial_guess(x)
        return self._w, None

    def _update_step_in_c(self, t: float, x: np.ndarray) -> ControlDecision:
        """:meth:`update` with the fast solver in full, in one C call (``nmpc_update``) when nothing goes wrong;
        otherwise it goes on from the C's results as :meth:`_update_in_c` would (the retry, the IPOPT rescue, the
        fallback), the same numbers either way."""
        step, solver = self._step
        w_prev, w0 = self._guess_source(x)
        solver.start_solve(self._lam_g is not None)
        start = time.perf_counter()
        code = step(t, x, self._u_ref, self._u_prev, self._tau_d, w_prev, w0)
        return self.finish_update(t, x, code, start)

    def next_update_in_c(self):
        """(:class:`~odin_cosim.control.native.UpdateStep`, its :class:`FastSolver`) when the next :meth:`update`
        is the one C call from the last solution shifted (what a caller making that call itself needs), else None.

        A caller that makes the call (the master's period loop in C) does what :meth:`update` would: the guess is
        the step's ``w_prev`` (the last solution), ``u_ref``, ``u_prev`` and ``tau_d`` are :meth:`held`'s, the run's
        budget that of a warm solve; it ends with :meth:`continue_after_c` and, for an update not accepted, with
        :meth:`finish_update`.
        """
        if not self._in_one_call() or self._w is None or self._warm is not None or self._lam_g is None \
                or self._prepared is not None or self.parameters_seen is not None:
            return None
        return self._step

    def _in_one_call(self) -> bool:
        """Whether an update now is :meth:`_update_step_in_c`'s one C call: the fast solver built at construction,
        no runtime bounds (no known fault)."""
        return self._step is not None and self.solver is self._step[1] and self._bounds is None

    def update_in_one_call(self):
        """(:class:`~odin_cosim.control.native.UpdateStep`, its :class:`FastSolver`) of the update in one C call,
        None where this controller has none (see :meth:`next_update_in_c` for when an update is one)."""
        return self._step

    @property
    def offset_free(self) -> bool:
        """Whether the predictions take the disturbance estimate (:meth:`set_disturbance`)."""
        return self._offset_free

    def offset_free_reference_entry(self) -> tuple[int, int] | None:
        """(the address of ``nmpc_offset_free_reference``, of the pseudo-inverse it takes): :meth:`set_disturbance`'s
        input reference for a caller in C; None where the controller computes it in numpy."""
        return None if self._actuation is None else self._actuation.reference_entry()

    def held(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(u_ref, u_prev, tau_d, the last solution): what the controller holds between updates (read only)."""
        return self._u_ref, self._u_prev, self._tau_d, self._w

    def continue_after_c(self, u_ref, u_prev, tau_d, accepted: bool) -> None:
        """After a caller of :meth:`next_update_in_c` made updates (and their disturbance estimates) in C: the
        input reference, the last applied move and the disturbance it left (copied), and where it ``accepted``
        updates, the last one's solution and multipliers (from the solver's buffers), as :meth:`update` keeps them."""
        if accepted:
            self._w, self._lam_x, self._lam_g = self._step[1].accepted()
            self._plan, self._plan_age, self._hold_state = self.problem.controls(self._w), 0, None
        self._u_ref, self._u_prev = np.array(u_ref, dtype=float), np.array(u_prev, dtype=float)
        self._tau_d = np.array(tau_d, dtype=float)

    def finish_update(self, t: float, x: np.ndarray, code: int, start: float) -> ControlDecision:
        """The decision of the update whose one C call (:meth:`next_update_in_c`) returned ``code`` (an
        ``UPDATE_*``; the call began at :func:`time.perf_counter` ``start``): the accepted command, else the retry,
        the IPOPT rescue or the fallback, as :meth:`update` goes on."""
        step, solver = self._step
        p, w0, ref = step.p, step.w0, step.ref  # the step's arrays, unchanged until its next call
        if self.parameters_seen is not None:
            self.parameters_seen(t, p)
        if code == UPDATE_ACCEPTED:
            out = solver.outcome(p, w0, None, start)
            self._w, self._lam_x, self._lam_g = out.w, out.lam_x, out.lam_g
            self._plan, self._plan_age, self._hold_state = self.problem.controls(out.w), 0, None
            thrust, self._u_prev = step.thrust.copy(), step.u_applied.copy()
            return ControlDecision(thrust, ref[0].copy(), STATUS_OK, out.status, out.solve_ms, 0.0)
        if code == UPDATE_BAD_INPUT:
            first = solver.bad_input(p, w0)
        elif code == UPDATE_DRIVER_ERROR:  # what FastSolver.solve raises for it
            error = SolverError(f"the compiled NMPC driver returned {step.driver_code} (bad argument or out of memory)")
            first = self._raised(solver, w0, error, start)
        else:  # not solved (the retry after a failed QP is the solver's), or a first move that is not finite
            first = solver.outcome(p, w0, None, start)
        out, status = self._solve(p, w0, first=first)
        return self._decide(t, x, ref, out, status)

    def _update_in_c(self, t: float, x: np.ndarray) -> ControlDecision:
        """:meth:`update`'s full solve with its parameters, guess and rows in reach from ``planning.c``."""
        ref = self.reference.horizon(t, self.sample_time, self.problem.n_intervals + 1)
        w_prev, w0 = self._guess_source(x)
        p, w0, rows = self._solve_inputs(x, ref, self._u_ref, self._u_prev, self._tau_d, w_prev, w0)
        if self.parameters_seen is not None:
            self.parameters_seen(t, p)
        if getattr(self.solver, "name", None) != "fast":  # only FastSolver (also "rti") takes the rows in reach
            rows = None
        out, status = self._solve(p, w0, rows)
        return self._decide(t, x, ref, out, status)

    def _rti_update(self, t: float, x: np.ndarray, ref: np.ndarray) -> ControlDecision:
        """The real-time iteration's feedback at ``t``: the QP prepared for it, with the measured ``x``.

        A failed feedback is rescued by IPOPT on the whole problem from ``x``
        (as a failed solve of the fast solver is), else the fallback applies.
        """
        pr = self.problem
        out = self.solver.feedback(x) if np.isfinite(x).all() else None
        status = STATUS_OK
        if out is None or not out.success:
            w_lin = pr.shifted(self._w) if self._w is not None else self._initial_guess(x)
            w_lin[self._x0_rows] = x
            p, ref = self._parameters(t, x)
            failed = out.status if out is not None else "non_finite_state"
            spent = out.solve_ms if out is not None else 0.0
            if self._rescue is False:
                self._rescue = _shared_ipopt(*self._solver_key)
            out = self._call(self._rescue, p, w_lin)
            out.solve_ms += spent
            out.status = f"{failed}; ipopt:{out.status}"
            status = STATUS_RESCUED
        return self._decide(t, x, ref, out, status)

    def _decide(self, t: float, x: np.ndarray, ref: np.ndarray, out: SolveOutput, status: str) -> ControlDecision:
        """The update's decision from the solve ``out``: its first move when usable, else the fallback.

        A usable solve (successful, with a finite first move, APF and allocation included) becomes the
        plan the next update warm-starts from; otherwise :meth:`_fallback` applies, and a state that is
        itself not finite gets the hover thrust.
        """
        solver_status = out.status
        thrust = None
        if out.success:
            plan = self.problem.controls(out.w)
            thrust, u_applied = self._apply(x, plan[0])
            finite = (self._actuation.finite if self._actuation is not None else  # (clipping would hide an inf)
                      np.isfinite(plan[0]).all() and np.isfinite(thrust).all())
            if finite:
                self._w, self._lam_x, self._lam_g = out.w, out.lam_x, out.lam_g
                self._plan, self._plan_age, self._hold_state = plan, 0, None
            else:
                thrust = None
                solver_status = f"non_finite_control ({out.status})"
        if thrust is None:
            u_nmpc, status = self._fallback(x)
            thrust, u_applied = self._apply(x, u_nmpc)
            if not np.isfinite(thrust).all():
                # the state itself is not finite: nothing sensible to compute, hover thrust
                solver_status = f"non_finite_fallback ({solver_status})"
                thrust, u_applied = self.u_hover.copy(), self.u_hover.copy()
        self._u_prev = u_applied
        return ControlDecision(thrust, ref[0].copy(), status, solver_status, out.solve_ms, self._prepare_next(t))

    def _prepare_next(self, t: float) -> float:
        """``solver = "rti"``: linearize for the update at ``t + sample_time`` now, before its state arrives.

        The linearization point is the shifted plan, its initial state the
        plan's prediction of the next state (``X_1``); the parameters are the
        next update's (reference, the move applied now, the obstacles nearest
        to the predicted position, the latest disturbance estimate).  Nothing
        is prepared without a plan (the next update then solves in full).
        Returns the preparation's wall time (ms).
        """
        if not self._rti or self._w is None or self._plan_age != 0:
            return 0.0
        t_next = t + self.sample_time
        w_lin = self.problem.shifted(self._w)
        x_pred = w_lin[self._x0_rows].copy()
        p, ref = self._parameters(t_next, x_pred)
        rows = self._rows_in_reach(x_pred, w_lin, p)
        if self._bounds is not None:
            w_lin = np.clip(w_lin, *self._bounds)
        try:
            ok = self.solver.prepare(p, w_lin, path_rows=rows, bounds=self._bounds)
        except _SOLVER_ERRORS as exc:
            LOG.warning("the real-time iteration's preparation raised %s: %s", type(exc).__name__, exc)
            return 0.0
        if ok:
            self._prepared = (t_next, ref)
        return self.solver.prep_ms


PAPER_RATE_WEIGHT = 0.1
"""MATLAB ``nlmpc``'s default ``Weights.ManipulatedVariablesRate`` (the published code sets none)."""


def matlab_cost_weights(output_weights, rate_weight: float = PAPER_RATE_WEIGHT) -> tuple[list[float], float]:
    """The weights of MATLAB's standard MPC cost as plain quadratic-form weights.

    The MPC Toolbox's standard cost is ``sum {w_y (r - y)}^2 + sum {w_du du}^2``
    (Model Predictive Control Toolbox, "Optimization Problem", standard cost
    function, scale factors 1): every weight enters SQUARED.  The published
    ``[5 5 5 1 1 1]`` output weights and the default 0.1 rate weight are
    therefore 25 / 1 on the tracking errors and 0.01 on the tau increments in a
    cost written as ``e' Q e + r du' du``.  With the weights unsquared the
    tracking is 50x softer against the rate penalty: the vehicle lags the
    reference, reaches the end of the path fast and overshoots it by metres
    against the +-10 tau bounds, where the published one stops within about
    1 m and turns back (issue 10 item 4).

    Parameters
    ----------
    output_weights : sequence of float
        The six ``Weights.OutputVariables`` as MATLAB takes them.
    rate_weight : float, optional
        ``Weights.ManipulatedVariablesRate`` (one value for every tau component).

    Returns
    -------
    (list of float, float)
        ``Q`` diagonal and ``r`` of the quadratic form.
    """
    w = [float(v) for v in output_weights]
    if len(w) != 6 or not all(np.isfinite(w)) or min(w) < 0:
        raise ValueError(f"output_weights={list(output_weights)!r} must be 6 finite numbers >= 0")
    if not (np.isfinite(rate_weight) and rate_weight >= 0):
        raise ValueError(f"rate_weight={rate_weight!r} must be a finite number >= 0")
    return [v * v for v in w], float(rate_weight) ** 2


class PaperController:
    """The published NMPC-APF algorithm, flaws included (``mode = "paper"``).

    Tau is the decision variable (with the settings' ``tau_limit``), the
    reference is one path sample held over the horizon and advanced by sample
    counts, the APF uses the nearest obstacle centre and is subtracted from the
    body-frame forces unrotated, and tau reaches the plant through the
    minimum-norm allocation without saturation.  The cost weights are taken as
    MATLAB takes them (squared, :func:`matlab_cost_weights`).

    The parameters are those of :class:`NMPCController` (``model``,
    ``settings``, ``path``, ``obstacles``, ``current``) but ``start_state``:
    the published controller solves nothing ahead of the run.
    """

    def __init__(self, model: VehicleParameters, settings: ControllerSettings, path, obstacles=(),
                 current=(0.0, 0.0, 0.0)) -> None:
        cfg = self.config = settings
        self.params = model
        self._param_vector = self.params.to_vector()
        self.current = np.asarray(current, dtype=float)
        self.centers, self.radii = _obstacle_arrays(obstacles)
        q_diag, rate = matlab_cost_weights([cfg.position_weight] * 3 + [cfg.angle_weight] * 3)
        self.problem, self.solver = _paper_solver(
            cfg.sample_time,
            cfg.horizon,
            cfg.control_horizon,
            tuple(q_diag),
            cfg.tau_limit,
            rate,
        )
        self.reference = ReferencePath.for_controller(path, obstacles, cfg, self.params)
        self.progress = PaperProgress.from_path(self.reference)
        self.allocator = Allocator(self.params)
        self._e_pinv = self.allocator.e_pinv
        self._fixed_thrust = np.zeros(8)
        self.apf = bool(cfg.apf) and len(self.radii) > 0
        self.k_rep = cfg.resolved_k_rep()
        self.influence = cfg.resolved_apf_influence()
        self._w = None
        self._tau_prev = np.zeros(6)

    def observe_obstacles(self, obstacles, t: float = 0.0) -> None:
        """Use ``obstacles`` (what the vehicle perceives) from now on: the APF's and the progress's slow-down.

        The published reference samples the waypoints only (no detour), so its
        progress keeps its sample index.
        """
        self.centers, self.radii = _obstacle_arrays(obstacles)
        self.progress.centers, self.progress.radii = self.centers, self.radii
        self.apf = bool(self.config.apf) and len(self.radii) > 0

    def observe_thrusters(self, faults, t: float = 0.0) -> None:
        """Allocate tau over the thrusters that work, the known ``faults`` accounted for (dead 0 N, stuck its force,
        weak its gain: the minimum-norm allocation of the published controller over the weighted columns)."""
        e = self.allocator.e_matrix.copy()
        fixed = np.zeros(8)
        for fault in faults:
            i = int(fault.thruster) - 1
            if fault.effect == "stuck":
                fixed[i] = float(fault.value_n)
            gain = float(fault.gain) if fault.effect == "weak" else 0.0
            e[:, i] *= gain
        self._e_pinv, self._fixed_thrust = np.linalg.pinv(e), fixed

    def _allocate(self, tau: np.ndarray) -> np.ndarray:
        if not self._fixed_thrust.any() and self._e_pinv is self.allocator.e_pinv:
            return self.allocator.minimum_norm(tau)
        u = self._e_pinv @ (np.asarray(tau, dtype=float) - self.allocator.e_matrix @ self._fixed_thrust)
        return u + self._fixed_thrust

    def update(self, t: float, x: np.ndarray) -> ControlDecision:
        """One published control step from state ``x``.

        A non-finite control never leaves this method: a solution with a
        non-finite tau, a non-finite APF term or thrust, or a non-finite state
        counts as a failed solve; the fallback (the previous finite nominal
        tau, with the APF term where that is finite) is applied and
        ``solver_status`` says why.
        """
        x = np.asarray(x, dtype=float)
        pr = self.problem
        ref = np.asarray(self.progress.update(x[0:3]), dtype=float)
        if not np.all(np.isfinite(x)):
            return self._fallback(ref, "non_finite_control: the state is not finite, no solve", 0.0)
        p = pr.pack(x0=x, ref=ref, u_prev=self._tau_prev, v_c=self.current, params=self._param_vector)
        if self._w is None:
            w0 = np.zeros(pr.n_w)
            w0[pr.layout["w"]["X"]] = np.tile(x, pr.n_intervals + 1)
        else:
            w0 = pr.shifted(self._w)
        out = self.solver.solve(p, w0)
        if not out.success:
            return self._fallback(ref, out.status, out.solve_ms, x)
        tau = pr.controls(out.w)[0].copy()
        if not (np.all(np.isfinite(out.w)) and np.all(np.isfinite(tau))):
            return self._fallback(ref, f"non_finite_control: tau from the solver ({out.status})", out.solve_ms, x)
        self._w = out.w
        self._tau_prev = tau.copy()
        if self.apf:
            tau[0:3] -= paper_apf_force(x[0:3], self.centers, k_rep=self.k_rep, d=self.influence)
        thrust = self._allocate(tau)
        if not np.all(np.isfinite(thrust)):
            return self._fallback(ref, f"non_finite_control: thrust with the APF term ({out.status})", out.solve_ms)
        return ControlDecision(thrust, ref, STATUS_OK, out.status, out.solve_ms)

    def _fallback(self, ref: np.ndarray, reason: str, solve_ms: float, x=None) -> ControlDecision:
        """The decision of a failed solve, ``reason`` recorded.

        The previous finite nominal tau, minus the APF term at ``x`` where that
        is finite (never a non-finite thrust).
        """
        self._w = None
        thrust = self._allocate(self._tau_prev)
        if self.apf and x is not None:
            tau = self._tau_prev.copy()
            tau[0:3] -= paper_apf_force(x[0:3], self.centers, k_rep=self.k_rep, d=self.influence)
            with_apf = self._allocate(tau)
            if np.all(np.isfinite(with_apf)):
                thrust = with_apf
        return ControlDecision(thrust, ref, STATUS_SHIFTED, reason, solve_ms)


def make_controller(scenario):
    """The controller the scenario's ``[controller]`` asks for, given the parts of the scenario it needs.

    ``mode = "nmpc"`` or ``"paper"``: ours; ``python = ...`` / ``fmu = ...``: the user's
    (:class:`~odin_cosim.control.external.PythonController`, :class:`~odin_cosim.control.external.FMUController`,
    given the whole scenario).

    Parameters
    ----------
    scenario : odin_cosim.scenario.definition.Scenario
        Supplies the prediction model's parameters, the controller settings,
        the path, the obstacles, the current and (nmpc) the start state.
    """
    settings = scenario.controller
    if settings.mode in ("python", "fmu"):  # a user's controller (odin_cosim.control.external)
        from odin_cosim.control.external import FMUController, PythonController

        if settings.mode == "fmu":  # an FMU keeps its own resources: it is not told what the sonar sees
            return FMUController(scenario)
        # with [perception] the user's factory gets no obstacles: it learns them by observe_obstacles
        return PythonController(scenario.replace(obstacles=()) if scenario.perception is not None else scenario)
    perceived = scenario.perception is not None  # the obstacles become known as the sonar sees them
    parts = (scenario.model_parameters_resolved(), settings, scenario.path, () if perceived else scenario.obstacles,
             scenario.current)
    if settings.mode == "nmpc":
        return NMPCController(*parts, start_state=scenario.start_state, obstacle_capacity=len(scenario.obstacles))
    if settings.mode == "paper":
        return PaperController(*parts)
    raise ValueError(f"controller mode={settings.mode!r} is unknown; choose 'nmpc' or 'paper'")


def prepare_solvers(scenarios) -> int:
    """Compile (or find in the cache) the solvers the controllers of ``scenarios`` use; returns how many.

    The fast solver's C code is compiled once per problem shape and cached
    (:mod:`odin_cosim.control.codegen_cache`); ``odin-cosim fmu build`` calls
    this for the built-in scenarios so that their first run does not wait
    for the compiler.
    """
    from odin_cosim.control.estimator import prepare_observer

    count = 0
    for scenario in scenarios:
        make_controller(scenario)
        count += 1
    prepare_observer()  # the disturbance observer every run without [navigation] steps, compiled once too
    return count


_OWN_METHODS = {name: NMPCController.__dict__[name] for name in ("update", "_update_step_in_c", "set_disturbance")}
"""NMPCController's own update, one-call update and set_disturbance, as defined (before anyone wraps them)."""


def runs_own_update(controller) -> bool:
    """Whether ``controller``'s update, one-call update and ``set_disturbance`` are :class:`NMPCController`'s own: not
    a subclass's, nor a wrapper a benchmark put in their place to see every update (the master's period loop in C
    makes a run's periods only for such a controller)."""
    kind, own = type(controller), getattr(controller, "__dict__", {})
    return isinstance(controller, NMPCController) and all(
        getattr(kind, name) is method and name not in own for name, method in _OWN_METHODS.items())
