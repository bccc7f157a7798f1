"""STL requirements judged on a run: the signals from the trajectory, robustness, the deciding sample.

Each formula of ``requirements.stl`` (:mod:`odin_cosim.scenario.stl`) is
evaluated by RTAMT's discrete-time offline monitor on every communication
step of the run (the rows of the trajectory; sampling period the scenario's
``communication_step``, time bounds in seconds).  Its **robustness at t = 0**
is the formula's margin: >= 0 holds, < 0 falsifies, the more negative the
worse (the quantitative semantics of Donzé and Maler; RTAMT's).

**Where it is decided.** STL robustness is built of min and max, so its value
at t = 0 is the robustness of one atomic predicate (a comparison such as
``clearance >= 0.2``) at one sample.  ``decided_at_s`` is the time of the
earliest such sample: for ``always (clearance >= 0.2)`` the step of the
smallest clearance, for ``eventually[60:60] (goal_distance <= 0.3)`` t = 60 s.
It is None when no sample attains it (an infinite robustness, a window beyond
the end of the run).

**Signals that are not numbers.** ``clearance`` and ``hull_clearance`` are +inf
in a field without obstacles (no obstacle is infinitely far away); a formula
whose robustness is +inf then has no margin (held, like the safety property's
"no obstacles").  Any other signal not finite at some step it reads (the last
row of a diverged run) makes the formula not hold, robustness -inf.
"""

from __future__ import annotations

import dataclasses
import math
import weakref
from dataclasses import dataclass

import numpy as np

from odin_cosim.scenario.stl import STL_SIGNALS, StlFormulaError, compiled, signals_of

__all__ = ["StlOutcome", "signal_values", "evaluate_formula", "evaluate_stl", "stl_metrics", "faulted_stl_metrics",
           "formula_unit"]


@dataclass(frozen=True)
class StlOutcome:
    """One formula judged on one run."""

    name: str
    """The formula's name in ``[requirements.stl]``."""
    formula: str
    """The formula as written."""
    robustness: float
    """Robustness at t = 0 (+inf: nothing to measure; -inf or NaN: a signal was not finite)."""
    decided_at_s: float | None
    """Time of the earliest sample whose predicate attains the robustness (s); None when none does."""
    signals: tuple[str, ...]
    """The signals the formula reads."""
    period_s: float
    """The sampling period it was evaluated at: the communication step (s)."""
    note: str | None = None
    """Why the robustness is not finite, when it is not."""

    @property
    def holds(self) -> bool:
        """Robustness >= 0 (+inf included)."""
        return bool(self.robustness >= 0.0)

    @property
    def margin(self) -> float | None:
        """The robustness as a property's margin: None when it is +inf (nothing measured)."""
        if math.isnan(self.robustness):
            return -math.inf
        return None if self.robustness == math.inf else float(self.robustness)


def formula_unit(signals: tuple[str, ...]) -> str:
    """The unit of a formula's robustness: its signals' common unit ("" when they differ or it reads none)."""
    units = {STL_SIGNALS[s].unit for s in signals}
    return units.pop() if len(units) == 1 else ""


def _column(frame, name: str) -> np.ndarray:
    return frame[name].to_numpy(dtype=float)


def _positions(frame, prefix: str = "") -> np.ndarray:
    return np.column_stack([_column(frame, f"{prefix}{c}") for c in ("x", "y", "z")])


def _clearance(frame, column: str, scenario) -> np.ndarray:
    if not scenario.obstacles:
        return np.full(len(frame), math.inf)
    return _column(frame, column)


def _speed(frame, scenario) -> np.ndarray:
    from odin_cosim.model.geometry import _rotations as body_to_inertial

    attitudes = np.column_stack([_column(frame, c) for c in ("phi", "theta", "psi")])
    body = np.column_stack([_column(frame, c) for c in ("u", "v", "w")])
    inertial = np.einsum("nij,nj->ni", body_to_inertial(attitudes), body) + np.asarray(scenario.current, dtype=float)
    return np.linalg.norm(inertial, axis=1)


def _tracking_rmse(frame, requirements) -> np.ndarray:
    """Running RMS tracking error over the free steps so far (the tracking property's RMS at the last sample)."""
    err = np.linalg.norm(_positions(frame) - _positions(frame, "ref_"), axis=1)
    free = ~(_column(frame, "clearance_m") <= requirements.influence_m)  # NaN (no obstacles) counts as free
    sums = np.cumsum(np.where(free, err**2, 0.0))
    counts = np.cumsum(free)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(counts > 0, np.sqrt(sums / np.maximum(counts, 1)), 0.0)


def _failed_solve_fraction(frame) -> np.ndarray:
    """Running share of failed control updates (the rows with a solve time are the updates)."""
    from odin_cosim.cosim.columns import RESOLVED_STATUSES

    updates = np.isfinite(_column(frame, "solve_ms"))
    failed = updates & ~frame["solver_status"].astype(str).isin(RESOLVED_STATUSES).to_numpy()
    counts = np.cumsum(updates)
    return np.where(counts > 0, np.cumsum(failed) / np.maximum(counts, 1), 0.0)


def _tau_mismatch(frame, scenario) -> np.ndarray:
    from odin_cosim.cosim.columns import TAU_COLUMNS, THRUST_COLUMNS
    from odin_cosim.model.allocation import allocation_matrix

    thrust = np.column_stack([_column(frame, c) for c in THRUST_COLUMNS])
    tau = np.column_stack([_column(frame, c) for c in TAU_COLUMNS])
    return np.max(np.abs(thrust @ allocation_matrix(scenario.plant_parameters()).T - tau), axis=1)


def signal_values(frame, scenario, requirements, names) -> dict[str, np.ndarray]:
    """The signals ``names`` of a run at every communication step (each an (n,) float array).

    Parameters
    ----------
    frame : pandas.DataFrame
        The trajectory (:data:`~odin_cosim.cosim.results.TRAJECTORY_COLUMNS`).
    scenario : Scenario
        The run's scenario (goal, obstacles, current, plant parameters).
    requirements : Requirements
        ``influence_m`` decides which steps ``tracking_rmse`` counts.
    names : iterable of str
        Keys of :data:`~odin_cosim.scenario.stl.STL_SIGNALS`.
    """
    from odin_cosim.cosim.columns import THRUST_COLUMNS

    derived = {
        "t": lambda: _column(frame, "time"),
        "clearance": lambda: _clearance(frame, "clearance_m", scenario),
        "hull_clearance": lambda: _clearance(frame, "hull_clearance_m", scenario),
        "goal_distance": lambda: np.linalg.norm(_positions(frame) - np.asarray(scenario.goal, dtype=float), axis=1),
        "tracking_error": lambda: np.linalg.norm(_positions(frame) - _positions(frame, "ref_"), axis=1),
        "speed": lambda: _speed(frame, scenario),
        "max_thrust": lambda: np.max(np.abs(np.column_stack([_column(frame, c) for c in THRUST_COLUMNS])), axis=1),
        "tracking_rmse": lambda: _tracking_rmse(frame, requirements),
        "failed_solve_fraction": lambda: _failed_solve_fraction(frame),
        "tau_mismatch": lambda: _tau_mismatch(frame, scenario),
        "nav_error": lambda: (_column(frame, "nav_error_m") if "nav_error_m" in frame else np.zeros(len(frame))),
    }
    out = {}
    for name in names:
        if name not in STL_SIGNALS:
            raise StlFormulaError(f"reads {name!r}, which is not a signal; the signals are {', '.join(STL_SIGNALS)}")
        out[name] = derived[name]() if name in derived else _column(frame, name)
    return out


def _decided_at(spec, robustness: float, times: list) -> float | None:
    """The time of the earliest sample at which an atomic predicate's robustness is ``robustness`` (up to sign)."""
    from rtamt.syntax.node.ltl.predicate import Predicate

    if not math.isfinite(robustness):
        return None
    target = abs(robustness)
    best = None
    results = getattr(spec.ast, "offline_results", {})
    for node, values in results.items():
        if not isinstance(node, Predicate):
            continue
        hits = np.flatnonzero(np.abs(np.asarray(values, dtype=float)) == target)
        if hits.size and (best is None or hits[0] < best):
            best = int(hits[0])
    return None if best is None else float(times[best])


_CACHE: dict[int, tuple] = {}
"""Per live trajectory table (by id, with a weak reference to it): the outcomes computed on it, by
(formula, period, influence, goal).  A DataFrame is not hashable, so it cannot key a WeakKeyDictionary."""


def _cache_of(frame) -> dict:
    key = id(frame)
    entry = _CACHE.get(key)
    if entry is not None and entry[0]() is frame:
        return entry[1]
    try:
        ref = weakref.ref(frame, lambda _ref, key=key: _CACHE.pop(key, None))
    except TypeError:  # an object that takes no weak reference: not cached
        return {}
    cached: dict = {}
    _CACHE[key] = (ref, cached)
    return cached


def evaluate_formula(frame, scenario, requirements, name: str, text: str) -> StlOutcome:
    """Formula ``text`` (named ``name``) judged on the trajectory ``frame`` of a run of ``scenario``.

    Sampled at the scenario's ``communication_step``; computed once per table
    and formula (cached while ``frame`` lives).
    """
    period = float(scenario.communication_step)
    key = (text, period, float(requirements.influence_m), tuple(scenario.goal))
    cached = _cache_of(frame)
    if key in cached:
        found = cached[key]
        return found if found.name == name else dataclasses.replace(found, name=name)
    used = signals_of(text)
    if len(frame) == 0:
        outcome = StlOutcome(name, text, -math.inf, None, used, period, note="the run recorded no step")
        cached[key] = outcome
        return outcome
    values = signal_values(frame, scenario, requirements, used)
    bad = [s for s, v in values.items() if np.isnan(v).any()]
    times = _column(frame, "time").tolist()
    if bad:
        k = int(np.flatnonzero(np.isnan(values[bad[0]]))[0])
        outcome = StlOutcome(name, text, -math.inf, float(times[k]), used, period,
                             note=f"signal {bad[0]} is not a number at t = {times[k]:.2f} s")
    else:
        spec = compiled(text, period)
        try:
            result = spec.evaluate({"time": times, **{s: v.tolist() for s, v in values.items()}})
        except (ArithmeticError, ValueError) as exc:  # a division by a signal that is 0, sqrt of a negative one
            outcome = StlOutcome(name, text, -math.inf, None, used, period,
                                 note=f"its arithmetic failed on this run ({exc}): a formula whose value cannot be "
                                      "computed at some step does not hold")
            cached[key] = outcome
            return outcome
        except Exception as exc:  # noqa: BLE001 - RTAMT raises its own RTAMTException: ours to the caller
            raise StlFormulaError(f"could not be evaluated on this run: {exc}") from None
        robustness = float(result[0][1])
        note = None
        if robustness == math.inf:
            note = "robustness +inf: nothing to measure (no obstacle in the field, or an always window beyond the end of the run)"
        elif robustness == -math.inf:
            note = "robustness -inf: a time window of the formula lies beyond the end of the run"
        elif math.isnan(robustness):
            note = "robustness is not a number (infinite signals subtracted from each other)"
        outcome = StlOutcome(name, text, robustness, _decided_at(spec, robustness, times), used, period, note)
    cached[key] = outcome
    return outcome


def evaluate_stl(frame, scenario, requirements) -> dict[str, StlOutcome]:
    """Every formula of ``requirements.stl`` judged on a run, by name, in the table's order."""
    return {name: evaluate_formula(frame, scenario, requirements, name, text) for name, text in requirements.stl}


def stl_metrics(outcomes: dict[str, StlOutcome]) -> dict[str, dict]:
    """The ``metrics.json`` entry ``stl``: ``{name: {robustness, holds, decided_at_s}}`` (an infinite robustness as null)."""
    return {
        name: {
            "robustness": o.robustness if math.isfinite(o.robustness) else None,
            "holds": o.holds,
            "decided_at_s": o.decided_at_s,
        }
        for name, o in outcomes.items()
    }


def faulted_stl_metrics(entries: dict[str, dict], fault: str | None) -> dict[str, dict]:
    """The ``stl`` entry of a run that ``fault`` ended: no formula holds on it (each entry gets ``fault``).

    A run that did not finish is no evidence that a formula held; the
    robustness of the steps recorded is kept as measured.
    """
    if fault is None:
        return entries
    return {name: {**entry, "holds": False, "fault": fault} for name, entry in entries.items()}
