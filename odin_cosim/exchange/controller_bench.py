"""The exported controller FMU against the Python controller, update by update (tests and ``controller bench``).

:func:`record_python_updates` runs a scenario closed loop in the Python master
with our controller (the fast solver) and keeps every control update: its
time, the state the controller was given and its decision.
:func:`replay_in_fmu` feeds an exported ``ODIN_NMPC.fmu`` (through fmpy) the
same states at the same times, one ``doStep`` of ``sample_time`` per update,
and reads its command, statuses and ``solve_time``, timing each ``doStep``
too.  :func:`compare_updates` lines them up (the largest thrust difference,
the statuses, the updates where Python's IPOPT rescued a failed fast solve,
which the FMU answers with its fallback) and :func:`bench_controller` adds
the timings.  Nothing here prints or writes files.
"""

from __future__ import annotations

import shutil
import tempfile
import time
from dataclasses import dataclass, field

import numpy as np

from odin_cosim.model.dynamics import STATE_NAMES, THRUSTER_NAMES

__all__ = ["PythonUpdate", "FMUUpdate", "UpdateComparison", "record_python_updates", "replay_in_fmu",
           "compare_updates", "bench_controller", "fmu_status_of", "STATUS_NAMES"]

STATUS_NAMES = {-1: "no update", 0: "converged", 1: "iteration limit", 2: "robust retry", 3: "fallback shifted",
                4: "fallback hold", 5: "fallback hover"}
"""The controller FMU's ``solver_status`` codes."""


@dataclass(frozen=True)
class PythonUpdate:
    """One update of the Python controller in a closed loop."""

    t: float
    """The update's time (s)."""
    x: np.ndarray
    """The 12 states the controller was given."""
    thrust: np.ndarray
    """Its command (8, N)."""
    status: str
    """``ControlDecision.status``."""
    solver_status: str
    """``ControlDecision.solver_status``."""
    solve_ms: float
    """``ControlDecision.solve_ms``: the fast solver's wall time (ms)."""
    wall_s: float
    """Wall time of the whole ``update`` call (s)."""
    prep_ms: float = 0.0
    """``ControlDecision.prep_ms``: the real-time iteration's preparation of the next update (ms; 0 with ``fast``)."""


@dataclass(frozen=True)
class FMUUpdate:
    """The FMU's answer to one update."""

    thrust: np.ndarray
    """The FMU's command (8, N)."""
    status: int
    """Its ``solver_status``."""
    failure: int
    """Its ``failure_reason``."""
    solve_time: float
    """The FMU's ``solve_time`` output (s)."""
    step_s: float
    """Wall time of the ``doStep`` call, measured from Python (s)."""


def fmu_status_of(update: PythonUpdate) -> int | None:
    """The ``solver_status`` the FMU gives for a Python decision (None: an IPOPT rescue, which the FMU has not)."""
    if update.status == "ok":
        if update.solver_status.startswith("retried_"):
            return 2
        return 0 if update.solver_status == "converged" else 1
    if update.status == "ok_ipopt":
        return None
    if update.solver_status.startswith("non_finite_fallback"):
        return 5
    return 3 if update.status == "fallback_shifted" else 4


def record_python_updates(scenario, *, fmu_path=None) -> tuple[list[PythonUpdate], object]:
    """(every control update, the run's result) of ``scenario`` run closed loop by the Python master.

    The controller runs with the scenario's solver (``fast`` or ``rti``, as the FMU exported from it).

    With offset-free control (the default of ``nmpc``) the master's disturbance observer feeds the Python
    controller, and the FMU runs the same observer on the states it is given (``docs/controller-fmu.md``).
    """
    from odin_cosim.control.controller import NMPCController
    from odin_cosim.cosim.master import run_scenario

    updates: list[PythonUpdate] = []
    original = NMPCController.update

    def recording(self, t, x):
        tick = time.perf_counter()
        decision = original(self, t, x)
        wall = time.perf_counter() - tick
        updates.append(PythonUpdate(float(t), np.array(x, dtype=float), np.array(decision.thrust, dtype=float),
                                    decision.status, decision.solver_status, float(decision.solve_ms), wall,
                                    float(decision.prep_ms)))
        return decision

    NMPCController.update = recording
    try:
        result = run_scenario(scenario, fmu_path=fmu_path)
    finally:
        NMPCController.update = original
    return updates, result


def _open(fmu_path, unzip_dir):
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave
    from fmpy.fmi3 import FMU3Slave

    md = read_model_description(str(fmu_path))
    extract(str(fmu_path), unzipdir=unzip_dir)
    common = dict(unzipDirectory=unzip_dir, modelIdentifier=md.coSimulation.modelIdentifier, instanceName="nmpc")
    if md.fmiVersion.startswith("3"):
        slave = FMU3Slave(guid=md.guid, **common)
        slave.instantiate(loggingOn=False)
        slave.enterInitializationMode(startTime=0.0)
        slave.exitInitializationMode()
        get_int = slave.getInt32
    else:
        slave = FMU2Slave(guid=md.guid, **common)
        slave.instantiate(loggingOn=False)
        slave.setupExperiment(startTime=0.0)
        slave.enterInitializationMode()
        slave.exitInitializationMode()
        get_int = slave.getInteger
    vr = {v.name: v.valueReference for v in md.modelVariables}
    return slave, vr, get_int, md


def replay_in_fmu(fmu_path, updates, *, current=(0.0, 0.0, 0.0)) -> list[FMUUpdate]:
    """The FMU's command at each of ``updates`` (same times, same states), through fmpy."""
    unzip_dir = tempfile.mkdtemp(prefix="odin-nmpc-replay-")
    slave = None
    try:
        slave, vr, get_int, md = _open(fmu_path, unzip_dir)
        set_real = slave.setFloat64 if md.fmiVersion.startswith("3") else slave.setReal
        get_real = slave.getFloat64 if md.fmiVersion.startswith("3") else slave.getReal
        sample_time = float(md.defaultExperiment.stepSize)
        state_vr = [vr[n] for n in STATE_NAMES]
        thrust_vr = [vr[n] for n in THRUSTER_NAMES]
        out = []
        set_real([vr["current_x"], vr["current_y"], vr["current_z"]], [float(c) for c in current])
        time_now = 0.0
        for u in updates:
            if abs(u.t - time_now) > 1e-9 * (1 + abs(u.t)):  # a gap (the master stopped updating): step over it
                slave.doStep(currentCommunicationPoint=time_now, communicationStepSize=u.t - time_now)
            set_real(state_vr, [float(v) for v in u.x])
            tick = time.perf_counter()
            slave.doStep(currentCommunicationPoint=u.t, communicationStepSize=sample_time)
            step_s = time.perf_counter() - tick
            time_now = u.t + sample_time
            status, failure = get_int([vr["solver_status"], vr["failure_reason"]])
            out.append(FMUUpdate(np.array(get_real(thrust_vr)), int(status), int(failure),
                                 float(get_real([vr["solve_time"]])[0]), step_s))
        slave.terminate()
        return out
    finally:
        if slave is not None:
            slave.freeInstance()
        shutil.rmtree(unzip_dir, ignore_errors=True)


@dataclass
class UpdateComparison:
    """The FMU's commands against the Python controller's."""

    updates: int
    """Updates of the Python run."""
    max_thrust_difference: float
    """Largest |thrust difference| (N) over the updates before the first IPOPT rescue."""
    status_mismatches: list = field(default_factory=list)
    """(index, t, Python status, FMU status) where they differ (before the first rescue)."""
    rescues: list = field(default_factory=list)
    """Times (s) of the updates Python's IPOPT rescued."""
    compared: int = 0
    """Updates compared (up to the first rescue: after it, the warm starts differ)."""


def compare_updates(python: list[PythonUpdate], fmu: list[FMUUpdate]) -> UpdateComparison:
    """Line up the two sequences of updates."""
    rescues = [p.t for p in python if p.status == "ok_ipopt"]
    cmp = UpdateComparison(updates=len(python), max_thrust_difference=0.0, rescues=rescues)
    for i, (p, f) in enumerate(zip(python, fmu)):
        expected = fmu_status_of(p)
        if expected is None:
            break
        cmp.compared += 1
        cmp.max_thrust_difference = max(cmp.max_thrust_difference, float(np.max(np.abs(p.thrust - f.thrust))))
        if expected != f.status:
            cmp.status_mismatches.append((i, p.t, f"{p.status}/{p.solver_status}", f.status))
    return cmp


def _percentiles(values) -> dict:
    v = np.asarray(values, dtype=float)
    return {"median_ms": float(np.median(v) * 1e3), "p99_ms": float(np.percentile(v, 99) * 1e3),
            "max_ms": float(v.max() * 1e3)}


def bench_controller(scenario, fmu_path) -> dict:
    """The FMU and the Python controller on the updates of ``scenario``'s closed loop: agreement and timings.

    Returns a dict: ``solver`` (the scenario's, ``fast`` or ``rti``), ``updates``, ``compared``,
    ``max_thrust_difference_N``, ``status_mismatches``, ``rescues`` (times), and the time per update
    (median, p99, max in ms) of the Python controller's ``update`` (``python_update``, with ``rti`` its
    preparation of the next update included), its fast solver (``python_solve``: ``solve_ms``, with ``rti``
    the feedback's or a full solve's), the FMU's ``solve_time`` (``fmu_solve``: the update in C, with
    ``rti`` its preparation of the next not included) and its ``doStep`` through fmpy (``fmu_do_step``,
    everything included); with ``rti`` also Python's preparation (``python_prepare``, ``prep_ms``).
    """
    python, _ = record_python_updates(scenario)
    fmu = replay_in_fmu(fmu_path, python, current=scenario.current)
    cmp = compare_updates(python, fmu)
    out = {
        "solver": scenario.controller.solver, "updates": cmp.updates, "compared": cmp.compared, "max_thrust_difference_N": cmp.max_thrust_difference,
        "status_mismatches": cmp.status_mismatches, "rescues": cmp.rescues,
        "python_update": _percentiles([p.wall_s for p in python]),
        "python_solve": _percentiles([p.solve_ms * 1e-3 for p in python]),
        "fmu_solve": _percentiles([f.solve_time for f in fmu]),
        "fmu_do_step": _percentiles([f.step_s for f in fmu]),
    }
    if scenario.controller.solver == "rti":
        out["python_prepare"] = _percentiles([p.prep_ms * 1e-3 for p in python])
    return out
