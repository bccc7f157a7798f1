"""The co-simulation master: the controller drives the plant FMU, multi-rate.

The plant is stepped with the communication step ``h`` (default 0.01 s); the
controller runs every ``sample_time`` (an integer multiple of ``h``).  Every
communication step is recorded into preallocated arrays (no per-step
allocation or name look-up in the loop); the table is assembled at the end.

The plant starts at the scenario's ``[start]`` state (set before the FMU's
initialization).  A fault ends the run at the step where it happened, never
the output: an error of any FMU call (instantiation included), an exception
of the controller, a non-finite thrust command (never passed to the plant), a
non-finite or absurd state (see :class:`DivergenceLimits`) or a persistent
solver failure.  The state is checked at every control update (the ODIN
FMU itself refuses a non-finite state at every step).  The run's trajectory up to the fault, its metrics and its
events are kept in the :class:`~odin_cosim.cosim.results.RunResult`; its
``error`` says what happened, when and why, and :meth:`RunResult.failures`
lists every reason the run counts as failed (the CLI exits with code 1).

The recorded ``thrust_1..8`` and ``tau_*`` are what the plant applied: the
FMU saturates each command at its ``thrust_max`` (``fmin(fmax(u, -max), max)``
in the generated model code), so the master records ``clip(u, -max, max)``;
the controller's commands are kept in ``thrust_cmd_1..8``.

:func:`run_scenario` sets the run up (the controller, then the plant:
:func:`_open_plant`), hands it to the loop (:func:`_closed_loop`, which writes
into a :class:`_Recorder` and reports faults and solver failures to an
:class:`_EventLog`) and assembles the result (:func:`_run_result`).  Where the run is the common one (our
NMPC's update in one C call over the ODIN FMU, no sensors, drift or hooks), the loop's periods are made in
C (:class:`~odin_cosim.cosim.period_loop.PeriodLoop`) until one needs Python, the same numbers either way.
"""

from __future__ import annotations

import gc
import math
import time
from dataclasses import dataclass

import numpy as np
import pandas as pd

from odin_cosim.scenario.limits import DIVERGENCE, DivergenceLimits
from odin_cosim.model.geometry import VehicleShape
from odin_cosim.cosim.metrics import RESOLVED_STATUSES, compute_metrics, obstacle_distances
from odin_cosim.cosim.properties import fault_sentence
from odin_cosim.cosim.stl import faulted_stl_metrics
from odin_cosim.cosim.results import (
    REFERENCE_COLUMNS,
    STATE_COLUMNS,
    TAU_COLUMNS,
    THRUST_CMD_COLUMNS,
    ESTIMATE_COLUMNS,
    THRUST_COLUMNS,
    TRAJECTORY_COLUMNS,
    RunResult,
)
from odin_cosim.errors import ControllerError, FMUError
from odin_cosim.fmu.plant import Plant
from odin_cosim.cosim.period_loop import (PERIODS_CHECK, PERIODS_DONE, PERIODS_PENDING, PERIODS_PLANT,
                                          PERIODS_THRUST, PeriodLoop)
from odin_cosim.fmu.user_plant import open_plant
from odin_cosim.model.allocation import allocation_matrix
from odin_cosim.world import build_world
from odin_cosim.world.loop_hooks import WorldHooks

__all__ = ["DivergenceLimits", "DIVERGENCE", "run_scenario", "steps_of"]




def steps_of(scenario) -> tuple[int, int]:
    """(communication steps in the run, communication steps per controller period)."""
    h = scenario.communication_step
    return int(round(scenario.duration / h)), int(round(scenario.controller.sample_time / h))


def _state_bounds(scenario, x0: np.ndarray, limits: DivergenceLimits) -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper bounds of a sane state (12 each; the angles are free)."""
    box = np.vstack([np.asarray(scenario.path.waypoints, dtype=float), x0[0:3]])
    lo, hi = np.full(12, -np.inf), np.full(12, np.inf)
    lo[0:3] = box.min(axis=0) - limits.position_beyond_path_m
    hi[0:3] = box.max(axis=0) + limits.position_beyond_path_m
    lo[6:9], hi[6:9] = -limits.speed_mps, limits.speed_mps
    lo[9:12], hi[9:12] = -limits.angular_rate_rad_s, limits.angular_rate_rad_s
    return lo, hi


def _why_diverged(x: np.ndarray, lo: np.ndarray, hi: np.ndarray, limits: DivergenceLimits) -> str:
    """Why the state ``x``, outside ``[lo, hi]`` or non-finite, is absurd."""
    text = lambda v: np.array2string(np.asarray(v), precision=4)  # noqa: E731
    if not np.all(np.isfinite(x)):
        return f"the state became non-finite: {text(x)}"
    p = x[0:3]
    if np.any(p < lo[0:3]) or np.any(p > hi[0:3]):
        return f"position {text(p)} m is more than {limits.position_beyond_path_m:g} m beyond the path's bounding box"
    if np.abs(x[6:9]).max() > limits.speed_mps:
        return f"body speed {text(x[6:9])} m/s exceeds {limits.speed_mps:g} m/s"
    return f"angular rate {text(x[9:12])} rad/s exceeds {limits.angular_rate_rad_s:g} rad/s"


class _EventLog:
    """The run's events and its fault (at most one: a fault ends the run)."""

    def __init__(self, h: float) -> None:
        self.h = h
        self.events: list[dict] = []
        self.error: dict | None = None
        """``{"kind", "step", "time", "message"}`` of the fault; None while the run is sound."""

    def fault(self, kind: str, step: int, message: str) -> None:
        """Record the fault that ends the run at communication step ``step``."""
        t = step * self.h
        self.error = {"kind": kind, "step": int(step), "time": t, "message": message}
        self.events.append({"time": t, "kind": kind, "message": message})

    def solver_failure(self, t: float, decision) -> None:
        """Record a control update whose solve failed (its fallback was applied)."""
        self.events.append(
            {
                "time": t,
                "kind": "solver_failure",
                "message": f"solver returned {decision.solver_status}; applied {decision.status}",
            }
        )


class _Recorder:
    """Preallocated rows of every communication step, and the controller statuses as small integer codes."""

    def __init__(self, n_steps: int, first_status: str) -> None:
        n = n_steps + 1
        self.states = np.zeros((n, 12))
        self.commands = np.zeros((n, 8))
        self.estimates = np.zeros((n, 12))
        """What the controller got at the latest update (the true state without [navigation])."""
        self.nav_error = np.zeros(n)
        """Distance (m) of the position the controller got from the true one, at the latest update."""
        self.refs = np.zeros((n, 6))
        self.solve_ms = np.full(n, np.nan)
        self.prep_ms: list[float] = []
        """The real-time iteration's preparation time of every control update (ms; 0 without one)."""
        self.status_index = np.zeros(n, dtype=np.int16)
        self.status_names = [first_status]
        self.statuses: list[str] = []
        """The status of every control update, in order."""
        self.recorded = -1
        """The last row with a state."""

    def status_code(self, status: str) -> int:
        """Note the status of a control update; its code for the rows."""
        self.statuses.append(status)
        if status not in self.status_names:
            self.status_names.append(status)
        return self.status_names.index(status)

    def append(self, x: np.ndarray, u: np.ndarray, ref: np.ndarray, code: int, x_c: np.ndarray | None,
               nav_error: float) -> None:
        """Record one more row (the last measured state, after the final step; ``x_c`` None: the true state)."""
        row = self.recorded + 1
        self.states[row], self.commands[row], self.refs[row], self.status_index[row] = x, u, ref, code
        self.estimates[row] = x if x_c is None else x_c
        self.nav_error[row] = nav_error
        self.recorded = row

    def trajectory(self, scenario, h: float, thrust_max: float, plant_params) -> pd.DataFrame:
        """The recorded rows as the trajectory table."""
        rows = slice(0, self.recorded + 1)
        status = np.array(self.status_names, dtype=object)[self.status_index[rows]]
        return _trajectory(scenario, self.states[rows], self.refs[rows], self.commands[rows], self.solve_ms[rows],
                           status, h, thrust_max, plant_params, self.estimates[rows], self.nav_error[rows])


class _Progress:
    """A progress bar over the communication steps."""

    def __init__(self, n_steps: int, name: str) -> None:
        from tqdm import tqdm

        self.bar = tqdm(total=n_steps, desc=name, unit="step", leave=False, mininterval=0.5)
        self.last = 0

    def at(self, k: int) -> None:
        """The run has reached step ``k``."""
        self.bar.update(k - self.last)
        self.last = k

    def close(self, recorded: int) -> None:
        """The run ended with ``recorded`` the last row."""
        self.bar.update(max(0, recorded - self.last))
        self.bar.close()


@dataclass(frozen=True)
class _LoopPlan:
    """What the closed loop needs to know of the run, fixed before it starts."""

    n_steps: int
    """Communication steps of the run."""
    ratio: int
    """Communication steps per controller period."""
    h: float
    """Communication step (s)."""
    lo: np.ndarray
    """Lower bounds of a sane state (12)."""
    hi: np.ndarray
    """Upper bounds of a sane state (12)."""
    divergence: DivergenceLimits
    """When the run counts as diverged."""
    stop_at_goal: bool
    """End once the reference has ended and the vehicle is within ``goal_tolerance`` of ``goal``."""
    goal: np.ndarray
    """The last waypoint (m)."""
    goal_tolerance: float
    """Goal tolerance (m)."""
    reference_end: float | None
    """Time (s) the reference reaches the goal."""


PERIODS_PER_CALL = 200
"""Controller periods the period loop in C makes per call at most (about 0.1 s): Ctrl-C and the progress bar
are seen between two calls."""


def _closed_loop(plan: _LoopPlan, controller, plant, x, rec: _Recorder, log: _EventLog, bar, world=None,
                 hooks=None) -> float:
    """Step the plant and run the controller every ``plan.ratio`` steps until the end or a fault.

    Every communication step is recorded into ``rec``; a fault is recorded in
    ``log`` and ends the loop.  Returns the wall time spent in the controller (s).
    ``world`` (:class:`~odin_cosim.world.World`, None: none) says what the controller
    gets of the state and what current the plant meets, every period; ``hooks``
    (:class:`~odin_cosim.world.loop_hooks.WorldHooks`, None without ``[perception]``,
    ``[[faults]]`` and ``delay_s``) scans before each update and takes the command to the plant.
    Where :class:`~odin_cosim.cosim.period_loop.PeriodLoop` applies, it makes the periods in which nothing but
    the update, the observer and the plant's steps happen; the Python loop goes on from where it stops.
    """
    n_steps, ratio, h, lo, hi, divergence = plan.n_steps, plan.ratio, plan.h, plan.lo, plan.hi, plan.divergence
    stop_at_goal, goal, tolerance, reference_end = plan.stop_at_goal, plan.goal, plan.goal_tolerance, plan.reference_end
    states, commands, refs, solve_ms, status_index = rec.states, rec.commands, rec.refs, rec.solve_ms, rec.status_index
    estimates, nav_error = rec.estimates, rec.nav_error
    x_c = x
    error_c = 0.0
    fault = log.fault
    controller_s = 0.0
    recorded = rec.recorded
    u = np.zeros(8)
    ref = np.zeros(6)
    code = 0
    failed_in_row = 0
    pending = True  # a measured state not yet recorded
    after = np.zeros((ratio, 12))  # the states after each step of a controller period
    stepping = False  # inside plant.advance
    periods = PeriodLoop.of(plan, controller, plant, world, hooks, rec, after)
    k = 0
    try:
        while k < n_steps:  # one controller period per pass: its update at step k, then its plant steps
            made_in_c = PERIODS_CHECK  # how far the period loop in C went into this period (CHECK: nowhere)
            if periods is not None and periods.ready():
                made_in_c = periods.run(k, x, PERIODS_PER_CALL)
                controller_s += periods.controller_s
                if periods.accepted:  # the last accepted update's command, and the state it was made from
                    u, ref, code, failed_in_row = periods.thrust(), periods.reference(), periods.ok_code, 0
                    x_c, error_c = estimates[periods.last_update_step].copy(), 0.0
                if periods.periods:
                    k, x = periods.k, periods.state()
                    recorded, pending = k - 1, True
                if bar is not None:
                    bar.at(k)
                if made_in_c == PERIODS_DONE:
                    continue
            t = k * h
            if made_in_c == PERIODS_CHECK:
                if hooks is not None and hooks.sonar is not None:  # the detours, and so the end, follow what is seen
                    reference_end = controller.reference.end_time
                if stop_at_goal and t >= reference_end and np.linalg.norm(x[0:3] - goal) <= tolerance:
                    break
                if not ((x >= lo) & (x <= hi)).all():  # also False for NaN
                    fault("divergence", k, f"the run diverged: {_why_diverged(x, lo, hi, divergence)}")
                    break
            if made_in_c <= PERIODS_PENDING:  # the update, or its end after the C's call
                tick = time.perf_counter()
                try:
                    if made_in_c == PERIODS_PENDING:  # the C observed and called: the controller goes on from there
                        x_c = x
                        decision = controller.finish_update(t, x, periods.update_code, tick - periods.update_ms * 1e-3)
                    else:
                        x_c = x if world is None else world.observe(t, x)
                        if hooks is not None:  # the sonar scans the true state; the controller is told what changed
                            hooks.before_update(t, x, controller)
                        decision = controller.update(t, x_c)
                except ControllerError as exc:  # a user's controller: its message says what, when and where
                    controller_s += time.perf_counter() - tick
                    fault("controller_error", k, str(exc))
                    break
                except Exception as exc:  # noqa: BLE001 - a controller exception ends the run, recorded
                    controller_s += time.perf_counter() - tick
                    fault("controller_error", k, f"controller raised {type(exc).__name__}: {exc}")
                    break
                controller_s += time.perf_counter() - tick
                u_new = np.asarray(decision.thrust, dtype=float)
                if u_new.shape != (8,) or not np.isfinite(u_new).all():
                    fault(
                        "controller_error",
                        k,
                        f"controller returned a non-finite thrust {np.array2string(u_new, precision=4)} "
                        f"(status {decision.status}, solver {decision.solver_status}); not applied",
                    )
                    break
                u = u_new
                ref = decision.reference
                solve_ms[k] = decision.solve_ms
                rec.prep_ms.append(float(getattr(decision, "prep_ms", 0.0)))
                code = rec.status_code(decision.status)
                if decision.status not in RESOLVED_STATUSES:  # an IPOPT rescue is a solve, not a failure
                    failed_in_row += 1
                    log.solver_failure(t, decision)
                else:
                    failed_in_row = 0
                if bar is not None:
                    bar.at(k)
            else:  # PERIODS_THRUST, PERIODS_PLANT: the C made this period's update and accepted it
                x_c = x
            m = min(ratio, n_steps - k)
            if made_in_c != PERIODS_PLANT:  # the thrust, the rows and the steps (the C set the thrust: its status)
                try:
                    if made_in_c == PERIODS_THRUST:
                        plant.check_thrust_status(periods.status)
                    elif hooks is None:  # with the world's hooks the thrust is set through its delay and faults
                        plant.set_thrust(u)
                    if world is not None:
                        world.commanded(u)
                        current = world.current()
                        if current is not None:
                            plant.set_current(current)
                except FMUError as exc:
                    fault("fmu_error", k, str(exc))
                    break
                if failed_in_row >= divergence.consecutive_failed_updates:
                    fault(
                        "divergence",
                        k,
                        f"persistent solver failure: {failed_in_row} control updates in a row failed "
                        f"(limit {divergence.consecutive_failed_updates})",
                    )
                    break
                # the period's rows: the state before each step, the command and reference held over the period
                states[k] = x
                commands[k : k + m] = u
                refs[k : k + m] = ref
                estimates[k : k + m] = x_c
                if world is not None:
                    error_c = math.dist(x_c[0:3].tolist(), x[0:3].tolist())  # the same floats, without iterating arrays
                    nav_error[k : k + m] = error_c
                status_index[k : k + m] = code
                if hooks is not None:
                    hooks.hold(k, m)
            recorded = k
            pending = False
            stepping = True
            if made_in_c == PERIODS_PLANT:  # the C made the rows and stopped at a plant call that was not OK
                made, error = plant.advance_from(h, after[:m], periods.made, periods.status, periods.failed_call)
            elif hooks is None:
                made, error = plant.advance(h, after[:m])
            else:
                made, error = hooks.advance(plant, k, m, u, h, after)
            stepping = False
            if made:
                states[k + 1 : k + min(made, m - 1) + 1] = after[: min(made, m - 1)]
                if world is not None:  # a sensor faster than the controller reads between the updates
                    world.plant_steps(t, h, after[:made])
            if error is not None:  # the ODIN FMU reports a non-finite state here
                recorded = k + made
                fault("fmu_error", recorded, str(error))
                break
            recorded = k + m - 1
            x = after[m - 1].copy()
            pending = True
            k += m
    except KeyboardInterrupt as exc:  # Ctrl-C ends the run like a fault: what ran is kept and written
        made = getattr(exc, "steps_made", None) if stepping else None
        if made is not None:  # during the period's plant steps: the states of the steps made are kept
            if made:
                states[k + 1 : k + made + 1] = after[:made]
            recorded = k + made
        fault("interrupted", recorded if made is not None else k, "interrupted by the user (Ctrl-C)")
    rec.recorded = recorded
    if pending:
        # the last measured state: after the final step, where stop_at_goal or a fault ended the run
        rec.append(x, u, ref, code, None if world is None else x_c, error_c)
    return controller_s


def _set_up_controller(scenario, make_controller, log: _EventLog):
    """(controller, reference end time, path points to draw); a set-up fault is recorded, the controller None."""
    try:
        controller = make_controller(scenario)
        return controller, float(controller.reference.end_time), controller.reference.points(800)
    except ControllerError as exc:  # a user's controller: the message names it
        log.fault("controller_error", 0, f"controller set-up failed: {exc}")
        return None, None, np.asarray(scenario.path.waypoints, dtype=float)
    except Exception as exc:  # noqa: BLE001 - any controller fault is recorded, never lost
        log.fault("controller_error", 0, f"controller set-up failed: {type(exc).__name__}: {exc}")
        return None, None, np.asarray(scenario.path.waypoints, dtype=float)


def _open_plant(scenario, given_plant, fmu_path, fmi_version, x0: np.ndarray, plant_params):
    """The plant of the run at the start state ``x0``: the scenario's own FMU, ``given_plant`` reset, or the ODIN FMU.

    Raises
    ------
    FMUError
        From the FMU's instantiation or initialization.
    """
    if scenario.plant is not None:
        return open_plant(scenario.plant, scenario.vehicle_parameters, initial_state=x0)  # the user's own FMU
    if given_plant is None:
        return Plant(fmu_path, plant_params, initial_state=x0, fmi_version=fmi_version)
    given_plant.reset(x0, params=plant_params)
    return given_plant


def run_scenario(
    scenario,
    *,
    fmu_path=None,
    plant=None,
    progress: bool = False,
    stop_at_goal: bool = False,
    divergence: DivergenceLimits = DIVERGENCE,
    fmi_version: int | None = None,
    keep_on_interrupt: bool = False,
) -> RunResult:
    """Run ``scenario`` closed loop and return its :class:`RunResult`.

    Parameters
    ----------
    scenario : Scenario, str, pathlib.Path or Mapping
        A validated scenario, or what :func:`~odin_cosim.scenario.load_scenario`
        takes: a built-in name (``"paper-xy"``), a ``.toml`` path or a table
        in the file's layout.
    fmu_path : path, optional
        The ODIN plant FMU; default: the project's built ODIN.fmu (built if stale).
        A scenario's ``[plant]`` table names its own FMU instead.
    plant : Plant, optional
        An open plant to reuse (a campaign worker keeps one across runs): it is
        reset to the scenario's parameters and start state and left open;
        ``fmu_path`` is ignored.
    fmi_version : {None, 2, 3}
        The FMI version of the plant FMU: without ``fmu_path``, 3 runs the
        built ``ODIN3.fmu`` instead of ``ODIN.fmu``; with it, the version the
        file must have (None: whatever it is).  Ignored with ``plant``.  Both
        give the same trajectory.
        Not used for a scenario with a ``[plant]`` table (its own FMU is opened).
    progress : bool
        Show a progress bar over simulated time.
    stop_at_goal : bool
        End the run once the path's end time has passed and the vehicle is
        within the goal tolerance.
    divergence : DivergenceLimits
        When the run counts as diverged and is ended.
    keep_on_interrupt : bool
        On Ctrl-C (KeyboardInterrupt) during the closed loop, return the run up
        to that step with ``error.kind = "interrupted"`` (``odin-cosim run``
        writes it) instead of raising KeyboardInterrupt (the default, so that a
        search or a campaign stops).

    Returns
    -------
    RunResult
        Also after a fault: ``result.error`` then says what happened (kind,
        step, time, message) and the trajectory ends at that step.
    """
    from odin_cosim.control.controller import STATUS_OK, make_controller  # casadi: imported when a run starts
    from odin_cosim.scenario.definition import Scenario

    if not isinstance(scenario, Scenario):
        from odin_cosim.cosim.loading import load_scenario

        scenario = load_scenario(scenario)  # a name, a path or a table; TypeError for anything else
    if not isinstance(divergence, DivergenceLimits):
        raise TypeError(f"divergence={divergence!r} must be a DivergenceLimits")
    h = scenario.communication_step
    n_steps, ratio = steps_of(scenario)
    plant_params = scenario.plant_parameters()
    x0 = scenario.start_state
    log = _EventLog(h)
    rec = _Recorder(n_steps, STATUS_OK)
    bar = _Progress(n_steps, scenario.name) if progress else None
    controller_s = loop_s = 0.0
    setup_start = time.perf_counter()
    given_plant, plant = plant, None
    controller = None
    hooks = WorldHooks.of(scenario, n_steps)
    try:
        controller, reference_end, path_points = _set_up_controller(scenario, make_controller, log)
        if log.error is None:
            try:
                plant = _open_plant(scenario, given_plant, fmu_path, fmi_version, x0, plant_params)
                plant.set_current(scenario.current)
                x = plant.state
            except FMUError as exc:
                log.fault("fmu_error", 0, str(exc))
        setup_s = time.perf_counter() - setup_start
        loop_start = time.perf_counter()
        if log.error is None:
            plan = _LoopPlan(n_steps, ratio, h, *_state_bounds(scenario, x0, divergence), divergence, stop_at_goal,
                             np.asarray(scenario.path.waypoints[-1], dtype=float), scenario.goal_tolerance,
                             reference_end)
            world = build_world(scenario, controller)
            # the set-up's objects (modules, CasADi, the problem, earlier runs' results) out of the cyclic GC's
            # reach during the loop: a full collection over them took 40-110 ms inside an update (issue 29's tail)
            gc.freeze()
            try:
                controller_s = _closed_loop(plan, controller, plant, x, rec, log, bar, world, hooks)
            finally:
                gc.unfreeze()
            if hooks is not None and hooks.sonar is not None:  # the reference it ended with (perceived detours)
                reference_end, path_points = float(controller.reference.end_time), controller.reference.points(800)
        loop_s = time.perf_counter() - loop_start
    finally:
        if plant is not None and plant is not given_plant:
            plant.close()
        close = getattr(controller, "close", None)  # a controller FMU frees its instance
        if callable(close):
            close()
    if bar is not None:
        bar.close(rec.recorded)
    # wall_s is the closed loop's (plant steps and controller updates): opening the plant is set-up
    timings = {"wall_s": loop_s, "setup_s": setup_s, "loop_s": loop_s, "controller_s": controller_s}
    if log.error is not None and log.error.get("kind") == "interrupted" and not keep_on_interrupt:
        raise KeyboardInterrupt
    return _run_result(scenario, rec, log, controller, reference_end, path_points, plant_params, timings, hooks)


def _blasfeo_kernel(scenario) -> str | None:
    """The BLASFEO kernels our fast solver ran on (metrics' ``blasfeo``); None without it (IPOPT, a user's)."""
    if scenario.controller.user is not None or scenario.controller.mode != "nmpc" or scenario.controller.solver == "ipopt":
        return None
    from odin_cosim.control.fast_solver import loaded_blasfeo

    loaded = loaded_blasfeo()
    return loaded.kernel if loaded is not None else None


def _run_result(scenario, rec: _Recorder, log: _EventLog, controller, reference_end, path_points, plant_params,
                timings: dict, hooks=None) -> RunResult:
    """The :class:`RunResult` of a run: the trajectory table, the metrics (timings included) and the events."""
    thrust_max = float(plant_params.thrust_max)
    frame = rec.trajectory(scenario, log.h, thrust_max, plant_params)
    end_s = rec.recorded * log.h
    if hooks is not None:
        rows = slice(0, rec.recorded + 1)
        frame["known_obstacles"] = hooks.known[rows]
        if hooks.actuation is not None:  # what the plant got: through the delay and the faults, then saturated
            applied = pd.DataFrame(hooks.applied[rows]).ffill().fillna(0.0).to_numpy()
            applied = np.clip(applied, -thrust_max, thrust_max)
            frame[THRUST_COLUMNS] = applied
            frame[TAU_COLUMNS] = applied @ allocation_matrix(plant_params).T
        log.events.extend(e for e in hooks.events if e["time"] <= end_s + 1e-9)
        log.events.sort(key=lambda e: e["time"])
    metrics = compute_metrics(
        frame,
        scenario,
        wall_s=timings["wall_s"],
        statuses=rec.statuses,
        thrust_limit=scenario.controller_thrust_limit(),
        reference_end_s=reference_end,
        plant_thrust_max=thrust_max,
    )
    # without [perception] every obstacle is known from t = 0; the hooks' figures replace what they observed
    metrics.update(first_detection_s={str(i): 0.0 for i in range(len(scenario.obstacles))},
                   obstacles_seen=len(scenario.obstacles), perceived_obstacles=[], faults=[], faults_applied=0,
                   events=[])
    if hooks is not None:
        metrics.update(hooks.metrics(end_s))
    error = log.error
    fmu_error = error["message"] if error is not None and error["kind"] == "fmu_error" else None
    metrics["error"] = error
    metrics["fmu_error"] = fmu_error
    if error is not None and "stl" in metrics:  # a run a fault ended is no evidence that a formula held
        metrics["stl"] = faulted_stl_metrics(metrics["stl"], fault_sentence(error))
    metrics["setup_s"] = timings["setup_s"]
    # the controller's first solve, made before t = 0 (in setup_s): the first update's work, done early
    metrics["warm_up_s"] = float(getattr(controller, "warm_up_ms", 0.0)) * 1e-3
    metrics["loop_s"] = timings["loop_s"]
    metrics["controller_s"] = timings["controller_s"]
    prep = np.asarray(rec.prep_ms, dtype=float)
    prep = prep[np.isfinite(prep) & (prep > 0.0)]  # solver = "rti": the preparations apart from solve_ms
    metrics["prep_ms_median"] = float(np.median(prep)) if prep.size else None
    metrics["prep_ms_max"] = float(prep.max()) if prep.size else None
    metrics["blasfeo"] = _blasfeo_kernel(scenario)
    steps_run = max(rec.recorded, 1)
    metrics["master_overhead_us_per_step"] = (timings["loop_s"] - timings["controller_s"]) / steps_run * 1e6
    if scenario.controller.user is not None:  # which controller of the user's ran (ours: controller_mode, solver)
        from odin_cosim.cosim.identity import controller_identity

        metrics["controller"] = controller_identity(scenario)
    return RunResult(
        scenario=scenario,
        trajectory=frame,
        metrics=metrics,
        path_points=path_points,
        events=log.events,
        fmu_error=fmu_error,
        error=error,
    )


def _trajectory(scenario, states, refs, commands, solve_ms, status, h, thrust_max, plant_params,
                estimates, nav_error) -> pd.DataFrame:
    """The trajectory table; thrust and tau as the plant applied them (saturated at ``thrust_max``)."""
    n = len(states)
    applied = np.clip(commands, -thrust_max, thrust_max)
    clearance, hull, centre = obstacle_distances(states, scenario.obstacles, VehicleShape.of(plant_params))
    tau = applied @ allocation_matrix(plant_params).T
    data = {"time": np.arange(n) * h}
    data.update(dict(zip(STATE_COLUMNS, states.T)))
    data.update(dict(zip(REFERENCE_COLUMNS, refs.T)))
    data.update(dict(zip(THRUST_COLUMNS, applied.T)))
    data.update(dict(zip(TAU_COLUMNS, tau.T)))
    data.update(dict(zip(THRUST_CMD_COLUMNS, commands.T)))
    data["clearance_m"] = clearance
    data["hull_clearance_m"] = hull
    data["centre_distance_m"] = centre
    data["solver_status"] = status
    data["solve_ms"] = solve_ms
    data.update(dict(zip(ESTIMATE_COLUMNS, estimates.T)))
    data["nav_error_m"] = nav_error
    data["known_obstacles"] = np.full(n, float(len(scenario.obstacles)))  # every obstacle known (no [perception])
    return pd.DataFrame(data, columns=TRAJECTORY_COLUMNS)

