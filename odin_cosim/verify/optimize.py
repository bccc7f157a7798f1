"""Falsification by optimization: the property's margin minimized over u in [0, 1]^D.

Beside hypothesis (:mod:`odin_cosim.verify.search`), ``verify --method``
takes an optimizer over the fixed parameterization of the scenario space
(:class:`~odin_cosim.verify.parameterization.ScenarioSpace`: a scenario is a
pure function of u).  The objective of property P is P's margin on the run
of u, the number hypothesis' ``target()`` is fed; a run on which P has no
margin (safety without obstacles) scores :data:`NO_MARGIN_OBJECTIVE`.  A
margin below 0 falsifies P and ends its search.

Methods (:data:`OPTIMIZERS`):

``cross-entropy``
    The cross-entropy method: a Gaussian per coordinate (mean 0.5, the
    standard deviation of the uniform distribution), samples clipped to
    [0, 1]; the first generation is uniform.  After each generation the
    elite (the best ``elite_fraction`` of the population, from this
    generation and the elite before: with budgets of tens of runs no good
    sample is thrown away) gives a new mean and deviation, blended with the
    old ones by ``smoothing``; the deviation never falls below
    ``min_sigma``.  A seeded :class:`numpy.random.Generator` draws every
    sample.
``dual-annealing``
    :func:`scipy.optimize.dual_annealing` (generalized simulated annealing)
    without its local search, whose finite-difference gradients would spend
    D + 1 runs a step; stopped at the budget.
``random``
    Uniform random search over [0, 1]^D: the baseline the two must beat.

The properties are searched in turn, in report order, as hypothesis does,
sharing the search's cache of runs (every run is judged on every property):
the margins of different properties pull apart (safety wants obstacles on
the path, tracking strong currents), so one sampling distribution cannot
serve them all, while the cache lets a property use every run another
property's search made.  Each property's search starts from the same seeded
first generation, so those runs are made once for all properties.  A
property that an earlier search's run already falsified is not searched:
that run is its first counterexample.

A falsifying u is then minimized within the profile's shrink budget (new
runs): the optional parts are switched off one at a time (the current, the
plant/model mismatch, the start offset), the path speed and the plant preset
set to their simplest values, each kept when the run still falsifies; then
the obstacles are dropped: first all but the one nearest the vehicle at its
closest approach, else one at a time.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from odin_cosim.verify.budget import Budget
from odin_cosim.verify.parameterization import ScenarioSpace
from odin_cosim.verify.strategies import timed

__all__ = [
    "OPTIMIZERS",
    "NO_MARGIN_OBJECTIVE",
    "CrossEntropySettings",
    "budget_note",
    "objective",
    "optimize_properties",
]

NO_MARGIN_OBJECTIVE = 1e6
"""The objective of a run on which the property has no margin (e.g. safety without obstacles)."""

OPTIMIZERS = ("cross-entropy", "dual-annealing", "random")
"""The optimizers ``verify --method`` takes besides ``hypothesis``."""


@dataclass(frozen=True)
class CrossEntropySettings:
    """Settings of the cross-entropy method (defaults in one place)."""

    population: int = 6
    """Samples per generation (the first generation is uniform over [0, 1]^D)."""
    elite_fraction: float = 0.34
    """Share of the population kept as the elite (at least 2 samples)."""
    smoothing: float = 0.7
    """Weight of the elite's mean and deviation against the previous ones."""
    min_sigma: float = 0.05
    """Smallest standard deviation of a coordinate."""

    def __post_init__(self) -> None:
        if self.population < 2:
            raise ValueError(f"population={self.population!r} must be >= 2")
        if not 0 < self.elite_fraction <= 1:
            raise ValueError(f"elite_fraction={self.elite_fraction!r} must be in (0, 1]")
        if not 0 < self.smoothing <= 1:
            raise ValueError(f"smoothing={self.smoothing!r} must be in (0, 1]")
        if not 0 < self.min_sigma <= 0.5:
            raise ValueError(f"min_sigma={self.min_sigma!r} must be in (0, 0.5]")


def budget_note(method: str, n_examples: int, settings: CrossEntropySettings | None = None) -> str | None:
    """Why a search at this budget is another method's: cross-entropy within its first generation is random search.

    The cross-entropy method's first generation is uniform over [0, 1]^D and
    drawn from the same seeded generator as random search (common random
    numbers: the two are compared on the same first samples); it adapts from
    its second generation on.  With ``n_examples`` <= the population it never
    gets there and makes exactly random search's runs.  None for any other case.
    """
    population = (settings or CrossEntropySettings()).population
    if method == "cross-entropy" and n_examples <= population:
        return (f"cross-entropy with {n_examples} examples per property is random search: its first generation "
                f"({population} samples) is uniform and drawn as random search's (the same seed, the same samples); "
                f"it adapts from the second generation on (--max-examples > {population})")
    return None


def objective(verdict) -> float:
    """What the optimizers minimize: the verdict's margin; no margin -> :data:`NO_MARGIN_OBJECTIVE`; NaN -> -inf."""
    if verdict.margin is None:
        return NO_MARGIN_OBJECTIVE
    if math.isnan(verdict.margin):
        return -math.inf
    return float(verdict.margin)


class _Falsified(Exception):
    """Raised inside an optimizer's loop by the first run that falsifies the property (ends the loop)."""

    def __init__(self, result, verdict) -> None:
        super().__init__("falsified")
        self.result, self.verdict = result, verdict


class _Spent(Exception):
    """Raised inside an optimizer's loop when the property's examples are used up."""


@dataclass
class _Point:
    """Where a run came from: its u, the simplest value of each coordinate it used, its scenario."""

    u: np.ndarray
    simplest: dict
    scenario: object


@dataclass
class _Optimization:
    """One optimizer's pass over the properties: the search's shared state and where each run came from."""

    state: object
    space: ScenarioSpace
    points: dict = field(default_factory=dict)
    """``id(RunResult)`` to its :class:`_Point`."""
    new_runs_left: int | None = None
    """New closed-loop runs the searches (not the minimizing) may still make, all properties together; None: no cap."""

    def run(self, name: str, budget, u=None, scenario=None, simplest=None):
        """Run (or look up) the scenario of ``u`` (or ``scenario``); ``(result, verdict of name)`` or None (budget).

        Raises
        ------
        _Spent
            When the scenario is not yet run and the searches' shared budget of new runs is spent.
        """
        if scenario is None:
            scenario, simplest = self.space.draw(u)
        if self.new_runs_left is not None and not budget.failed and scenario.to_toml() not in self.state.runs:
            if self.new_runs_left <= 0:
                raise _Spent
            self.new_runs_left -= 1
        found = self.state.evaluate(scenario, budget)
        if found is None:
            return None
        result, verdicts = found
        self.points.setdefault(id(result), _Point(None if u is None else np.asarray(u, dtype=float), simplest, scenario))
        return result, verdicts[name]


def _cross_entropy(score, dimension: int, n_examples: int, rng: np.random.Generator, cfg: CrossEntropySettings) -> None:
    """Minimize ``score(u)`` with the cross-entropy method until ``n_examples`` samples (or ``score`` raises)."""
    mean = np.full(dimension, 0.5)
    sigma = np.full(dimension, math.sqrt(1.0 / 12.0))
    n_elite = min(cfg.population, max(2, math.ceil(cfg.elite_fraction * cfg.population)))
    elite: list[tuple[float, int, np.ndarray]] = []
    used = 0
    while used < n_examples:
        size = min(cfg.population, n_examples - used)
        if used == 0:
            samples = rng.uniform(size=(size, dimension))
        else:
            samples = np.clip(rng.normal(mean, sigma, size=(size, dimension)), 0.0, 1.0)
        for u in samples:
            elite.append((score(u), used, u))
            used += 1
        elite = sorted(elite, key=lambda item: (item[0], item[1]))[:n_elite]
        chosen = np.array([u for _, _, u in elite])
        mean = cfg.smoothing * chosen.mean(axis=0) + (1.0 - cfg.smoothing) * mean
        sigma = np.maximum(cfg.min_sigma, cfg.smoothing * chosen.std(axis=0) + (1.0 - cfg.smoothing) * sigma)


def _dual_annealing(score, dimension: int, n_examples: int, rng: np.random.Generator) -> None:
    """Minimize ``score(u)`` with scipy's dual annealing (no local search) for ``n_examples`` evaluations."""
    from scipy.optimize import dual_annealing

    calls = 0

    def counted(u):
        nonlocal calls
        if calls >= n_examples:
            raise _Spent
        calls += 1
        return score(np.clip(u, 0.0, 1.0))

    try:
        dual_annealing(
            counted, bounds=[(0.0, 1.0)] * dimension, maxfun=n_examples, rng=rng, no_local_search=True,
            x0=rng.uniform(size=dimension),
        )
    except _Spent:
        pass


def _random_search(score, dimension: int, n_examples: int, rng: np.random.Generator) -> None:
    """``n_examples`` uniform samples of [0, 1]^D."""
    for _ in range(n_examples):
        score(rng.uniform(size=dimension))


def _search_one(opt: _Optimization, name: str, budget, method: str, n_examples: int, seed_value: int, cfg):
    """One property's optimization: ``(result, verdict)`` of its first falsifying run, or None when it held."""

    def score(u):
        result, verdict = opt.run(name, budget, u=u)
        if not verdict.held:
            raise _Falsified(result, verdict)
        return objective(verdict)

    rng = np.random.default_rng(seed_value)
    try:
        if method == "cross-entropy":
            _cross_entropy(score, opt.space.dimension, n_examples, rng, cfg)
        elif method == "dual-annealing":
            _dual_annealing(score, opt.space.dimension, n_examples, rng)
        else:
            _random_search(score, opt.space.dimension, n_examples, rng)
    except _Falsified as found:
        return found.result, found.verdict
    except _Spent:  # the searches' shared budget of new runs is spent
        pass
    return None


def _nearest_obstacle(result, obstacles) -> int | None:
    """Index of the obstacle nearest the vehicle when its clearance was smallest (None without a clearance)."""
    frame = result.trajectory
    if not obstacles or "clearance_m" not in frame or not np.isfinite(frame["clearance_m"].to_numpy()).any():
        return None
    row = frame.iloc[int(np.nanargmin(frame["clearance_m"].to_numpy()))]
    position = np.array([row["x"], row["y"], row["z"]], dtype=float)
    gaps = [np.linalg.norm(position - np.asarray(o.center, dtype=float)) - o.radius for o in obstacles]
    return int(np.argmin(gaps))


_SIMPLIFY_BLOCKS = ("current", "mismatch", "start", "speed", "vehicle")
"""Blocks of u set to their simplest values, one at a time, while minimizing."""


def _minimize(opt: _Optimization, name: str, budget, result) -> None:
    """Make the falsifying ``result`` simpler while it still falsifies, within the shrink budget."""
    point = opt.points.get(id(result))
    if point is None:
        return

    def falsifies(**where) -> bool | None:
        found = opt.run(name, budget, **where)
        if found is None:
            return None
        candidate, verdict = found
        if verdict.held:
            return False
        opt.state.falsified(name, candidate, verdict)
        nonlocal point
        point = opt.points[id(candidate)]
        return True

    if point.u is not None:
        for block_name in _SIMPLIFY_BLOCKS:
            block = opt.space.blocks[block_name]
            indices = [i for i in range(block.offset, block.offset + block.size) if i in point.simplest]
            if not indices or all(point.u[i] == point.simplest[i] for i in indices):
                continue
            u = point.u.copy()
            u[indices] = [point.simplest[i] for i in indices]
            if falsifies(u=u) is None:
                return
    obstacles = list(point.scenario.obstacles)
    nearest = _nearest_obstacle(opt.state.runs[point.scenario.to_toml()], obstacles)
    if nearest is not None and len(obstacles) > 1:
        outcome = falsifies(scenario=timed(point.scenario.replace(obstacles=(obstacles[nearest],)), opt.space.settings))
        if outcome is None:
            return
        if outcome:
            obstacles = [obstacles[nearest]]
    # then one at a time, from the last; safety keeps one (without obstacles it has no margin to falsify)
    keep = 1 if name == "safety" else 0
    for i in reversed(range(len(obstacles))):
        if len(obstacles) <= keep:
            break
        rest = obstacles[:i] + obstacles[i + 1 :]
        outcome = falsifies(scenario=timed(point.scenario.replace(obstacles=tuple(rest)), opt.space.settings))
        if outcome is None:
            return
        if outcome:
            obstacles = rest


def optimize_properties(
    state, names, *, method: str, space: ScenarioSpace, n_examples: int, seed_value: int, shrink: bool,
    settings: CrossEntropySettings | None = None,
) -> None:
    """Search each property of ``names`` in turn with optimizer ``method``; fold what is found into ``state``.

    Parameters
    ----------
    state : odin_cosim.verify.search._SearchState
        The search's shared cache of runs and its outcomes.
    names : sequence of str
        Properties, in search order.
    method : str
        One of :data:`OPTIMIZERS`.
    space : ScenarioSpace
    n_examples : int
        Examples (evaluations of u) per property, and the new closed-loop runs the searches make in all
        (before minimizing): a property's search may reuse every run made so far, but makes new ones
        only while fewer than ``n_examples`` were made (``--max-examples 4`` runs at most 4).
    seed_value : int
        Seed of every sample: the same seed, the same runs.
    shrink : bool
        Minimize each falsifying example within ``state.max_shrink_runs`` new runs.
    settings : CrossEntropySettings, optional
    """
    if method not in OPTIMIZERS:
        raise ValueError(f"method={method!r} is unknown; choose one of {list(OPTIMIZERS)}")
    cfg = settings or CrossEntropySettings()
    opt = _Optimization(state, space, new_runs_left=int(n_examples))
    for name in names:
        start = time.perf_counter()
        budget = Budget()
        outcome = state.outcomes[name]
        if outcome.worst is not None and outcome.worst_margin < 0:  # a run of an earlier search falsified it
            failing = outcome.worst, outcome.worst_verdict
        else:
            failing = _search_one(opt, name, budget, method, n_examples, seed_value, cfg)
        outcome.examples_run = budget.examples
        if failing is not None:
            budget.failed = True
            state.falsified(name, *failing)
            if shrink:
                _minimize(opt, name, budget, failing[0])
        outcome.wall_s = time.perf_counter() - start
