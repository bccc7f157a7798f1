"""Property search: hypothesis (or an optimizer) drives closed-loop runs toward counterexamples.

One hypothesis search per property, all drawing from the same strategy with the
same seed, and sharing one cache of closed-loop runs (a scenario is run once,
every property is evaluated on it).  ``hypothesis.target`` is fed the
property's margin, negated, so the search climbs toward the worst case; a
falsified property is shrunk to a minimal example within a budget of new runs,
and written as a replayable scenario file.  ``method`` chooses the search:
``hypothesis`` (this module) or an optimizer over a fixed parameterization of
the same space (:mod:`odin_cosim.verify.optimize`), with the same cache,
budgets, outcomes and counterexample files.  Every property records the
1-based index, among all closed-loop runs of the search, of the first run
that falsified it (``simulations_to_falsify``).
"""

from __future__ import annotations

import contextlib
import math
import time
from dataclasses import dataclass, field
from pathlib import Path

from hypothesis import HealthCheck, Phase, given, seed, settings, target

from odin_cosim.files import atomic_write_text
from odin_cosim.scenario.requirements import Requirements
from odin_cosim.scenario.stl import DEFAULT_PERIOD_S
from odin_cosim.cosim.properties import check_property, evaluate_all, property_names
from odin_cosim.cosim.identity import identity_of_table
from odin_cosim.verify.budget import Budget
from odin_cosim.verify.optimize import OPTIMIZERS
from odin_cosim.verify.strategies import FieldSettings, scenarios

__all__ = [
    "METHODS",
    "DEFAULT_METHOD",
    "PROFILES",
    "SearchProfile",
    "PropertyOutcome",
    "SearchReport",
    "search",
    "PropertyFalsified",
    "controller_d_safe",
    "write_counterexample",
]


@contextlib.contextmanager
def _no_local_constants():
    """Keep hypothesis from drawing "local constants" while the search runs.

    Hypothesis (6.173 here) sometimes draws integers/floats from a pool of
    literals scanned out of every *local* module present in ``sys.modules``
    when an example is drawn.  That pool depends on what the process imported
    before (after a first ``verify`` the linear analysis and the report modules
    are loaded) and on whether odin_cosim is installed or run from a checkout,
    so the same seed gave different examples: in one process the no-avoidance
    search held after the default search and was falsified alone.  The search
    must depend on its seed and strategy only: the pool is empty meanwhile
    (hypothesis' own global constants still apply).
    """
    try:
        from hypothesis.internal.conjecture import providers
    except ImportError:  # pragma: no cover - other hypothesis layouts
        yield
        return
    get = getattr(providers, "_get_local_constants", None)
    constants_cls = getattr(providers, "Constants", None)
    # the permitted-constant tuples computed from the process's pool
    clear_cache = getattr(getattr(getattr(providers, "CONSTANTS_CACHE", None), "cache", None), "clear", lambda: None)
    if get is None or constants_cls is None:  # pragma: no cover - hypothesis without local constants
        yield
        return
    empty = constants_cls()
    providers._get_local_constants = lambda: empty
    clear_cache()
    try:
        yield
    finally:
        providers._get_local_constants = get
        clear_cache()


@dataclass(frozen=True)
class SearchProfile:
    """Settings of one search."""

    max_examples: int
    """Generated scenarios (before shrinking)."""
    shrink: bool = True
    """Shrink each falsifying example to a minimal one."""
    max_shrink_runs: int = 40
    """New closed-loop runs allowed for shrinking one property's failure."""


PROFILES = {
    "quick": SearchProfile(max_examples=8, max_shrink_runs=12),
    "thorough": SearchProfile(max_examples=60, max_shrink_runs=200),
}
"""Named profiles: ``quick`` (CI) and ``thorough``."""

METHODS = ("hypothesis",) + OPTIMIZERS
"""The searches ``verify --method`` takes: hypothesis, or an optimizer of :mod:`odin_cosim.verify.optimize`."""
DEFAULT_METHOD = "hypothesis"
"""The search of ``verify`` without ``--method``."""


class PropertyFalsified(AssertionError):
    """Base of the per-property failure exceptions raised inside the search."""

    def __init__(self, verdict) -> None:
        self.verdict = verdict
        super().__init__(f"{verdict.name} falsified: margin {verdict.margin} {verdict.unit}")


@dataclass
class PropertyOutcome:
    """What the search found for one property."""

    name: str
    held: bool = True
    worst_margin: float = math.inf
    unit: str = ""
    worst: object = None
    """RunResult of the worst example seen."""
    counterexample: object = None
    """RunResult of the minimal falsifying example, if any."""
    first_counterexample: object = None
    """RunResult of the first falsifying example the search met (before shrinking)."""
    worst_verdict: object = None
    """:class:`~odin_cosim.cosim.properties.Verdict` of the property on ``worst``."""
    counterexample_verdict: object = None
    """Verdict of the property on ``counterexample``."""
    first_counterexample_verdict: object = None
    """Verdict of the property on ``first_counterexample``."""
    counterexample_path: Path | None = None
    replay_command: str | None = None
    examples_run: int = 0
    """Examples this property's search evaluated (before shrinking)."""
    replay: object = None
    """:class:`~odin_cosim.verify.replay.ReplayOutcome` of the counterexample's fresh-process replay, if done."""
    not_applicable: int = 0
    """Runs on which the property had nothing to measure (e.g. safety without obstacles)."""
    note: str | None = None
    """Why the property has no margin on those runs (e.g. ``"no obstacles"``)."""
    wall_s: float = 0.0
    """Wall time of this property's own search (s); the runs it shares with earlier properties' searches are
    cached, so the first property's search takes the longest."""
    simulations_to_falsify: int | None = None
    """1-based index, among all closed-loop runs of the search, of the first run that falsified the property (None: held)."""

    @property
    def measured(self) -> bool:
        """True when at least one run gave this property a margin."""
        return self.worst is not None

    @property
    def margin(self) -> float | None:
        """The worst margin; None when no run measured it (or its worst run ended in a fault: margin -inf)."""
        return self.worst_margin if self.measured and math.isfinite(self.worst_margin) else None

    @property
    def fault(self) -> str | None:
        """The fault that ended the counterexample's (else the worst) run, when one did (:func:`run_fault`)."""
        for verdict in (self.counterexample_verdict, self.worst_verdict):
            if verdict is not None and verdict.fault is not None:
                return verdict.fault
        return None

    @property
    def verdict(self) -> str:
        """``"held"``, ``"falsified"``, or ``"falsified by fault"`` when the counterexample's run faulted.

        A run a fault ended is never evidence that a property held: every
        property is falsified on it (:attr:`~odin_cosim.cosim.properties.Verdict.fault`).
        """
        if self.held:
            return "held"
        judged = self.counterexample_verdict or self.worst_verdict
        return judged.outcome if judged is not None else "falsified"


@dataclass
class SearchReport:
    """The outcome of a whole search."""

    outcomes: dict[str, PropertyOutcome]
    examples_run: int
    runs: int
    seed: int
    profile: str
    wall_s: float
    controller: dict = field(default_factory=dict)
    requirements: Requirements = field(default_factory=Requirements)
    """What every run was judged against."""
    controller_d_safe_m: float | None = None
    """The controller's d_safe (a design parameter, shown beside ``requirements.min_clearance_m``)."""
    controller_identity: dict = field(default_factory=dict)
    """Which controller the search verified (:func:`odin_cosim.cosim.identity.controller_identity`)."""
    vehicles: tuple[str, ...] = ()
    interrupted: bool = False
    """Ctrl-C ended the search early: the verdicts are those of the runs made until then."""
    """Plant presets the examples were drawn from."""
    method: str = DEFAULT_METHOD
    """The search that ran (one of :data:`METHODS`)."""
    faulted_runs: int = 0
    """Closed-loop runs that a fault ended (an FMU or controller error, a divergence): each falsifies every property."""

    @property
    def all_held(self) -> bool:
        """True when no property was falsified."""
        return all(o.held for o in self.outcomes.values())


_HYPOTHESIS_SETTINGS = {
    "database": None,
    "deadline": None,
    "derandomize": False,
    "print_blob": False,
    "suppress_health_check": list(HealthCheck),
}
"""The hypothesis settings of every property's search but its example count and phases."""


@dataclass
class _SearchState:
    """What the searches of all properties share: the cache of runs and verdicts, and what they found."""

    runner: object
    requirements: Requirements
    max_shrink_runs: int
    progress: object = None
    outcomes: dict = field(default_factory=dict)
    runs: dict = field(default_factory=dict)
    """Scenario TOML to its RunResult."""
    verdicts: dict = field(default_factory=dict)
    """Scenario TOML to its verdicts by property."""
    last_failure: dict = field(default_factory=dict)
    """Property to ``(RunResult, Verdict)`` of the last (shrunk) falsifying run."""
    first_failure: dict = field(default_factory=dict)
    """Property to ``(RunResult, Verdict)`` of the first falsifying run."""
    examples_seen: set = field(default_factory=set)
    not_applicable: dict = field(default_factory=dict)
    first_falsifying_run: dict = field(default_factory=dict)
    """Property to the 1-based index of the first run (of all runs) on which it did not hold."""

    def __post_init__(self) -> None:
        names = property_names(self.requirements)  # the built-in properties, then one per STL formula
        self.outcomes = self.outcomes or {name: PropertyOutcome(name) for name in names}
        self.not_applicable = self.not_applicable or {name: set() for name in names}

    def evaluate(self, scenario, budget: Budget):
        """Run ``scenario`` (once: cached) and fold its verdicts in; None when the shrink budget is spent."""
        key = scenario.to_toml()
        if key not in self.runs:
            if budget.failed:
                if budget.shrink_runs >= self.max_shrink_runs:
                    return None  # budget spent: not run, so not known to fail
                budget.shrink_runs += 1
            self.runs[key] = self.runner(scenario)
            self.verdicts[key] = evaluate_all(self.runs[key], self.requirements)
            for name, v in self.verdicts[key].items():
                if not v.held:
                    self.first_falsifying_run.setdefault(name, len(self.runs))
            if self.progress is not None:
                self.progress(len(self.runs), "shrink" if budget.failed else "generate")
        if not budget.failed:
            self.examples_seen.add(key)
            budget.examples += 1
        verdicts = self.verdicts[key]
        for name, v in verdicts.items():
            outcome = self.outcomes[name]
            outcome.unit = v.unit
            if v.margin is None:
                if not budget.failed:
                    self.not_applicable[name].add(key)
                outcome.note = v.note
                continue
            if v.margin < outcome.worst_margin:
                outcome.worst_margin = v.margin
                outcome.worst = self.runs[key]
                outcome.worst_verdict = v
        return self.runs[key], verdicts

    def falsified(self, name: str, result, verdict) -> None:
        """Record that ``result`` falsified property ``name``."""
        self.outcomes[name].held = False
        self.last_failure[name] = (result, verdict)
        self.first_failure.setdefault(name, (result, verdict))

    def finish(self) -> None:
        """Counts of runs without a margin; failures met by another property's search; the counterexamples."""
        for name, keys in self.not_applicable.items():
            self.outcomes[name].not_applicable = len(keys)
        for name, index in self.first_falsifying_run.items():
            self.outcomes[name].simulations_to_falsify = index
        for name, outcome in self.outcomes.items():
            # every run is a scenario of the search space: one that falsified a property while another
            # property's search ran it is a counterexample too (not shrunk for this property)
            if outcome.held and outcome.worst is not None and outcome.worst_margin < 0:
                outcome.held = False
                self.last_failure[name] = (outcome.worst, outcome.worst_verdict)
                self.first_failure[name] = (outcome.worst, outcome.worst_verdict)
        for name, (result, verdict) in self.last_failure.items():
            outcome = self.outcomes[name]
            outcome.counterexample, outcome.counterexample_verdict = result, verdict
            outcome.first_counterexample, outcome.first_counterexample_verdict = self.first_failure[name]


def _search_property(state: _SearchState, name: str, strategy, n_examples: int, phases: list, seed_value: int) -> None:
    """One hypothesis search for property ``name``: it shrinks its own failure; runs are shared via the state."""
    budget = Budget()
    start = time.perf_counter()

    @settings(max_examples=n_examples, phases=phases, **_HYPOTHESIS_SETTINGS)
    @seed(seed_value)
    @given(strategy)
    def check(scenario) -> None:
        found = state.evaluate(scenario, budget)
        if found is None:
            return
        result, verdicts = found
        verdict = verdicts[name]
        if verdict.margin is not None:
            target(-verdict.margin if math.isfinite(verdict.margin) else 1e6, label=name)
        if not verdict.held:
            budget.failed = True
            state.falsified(name, result, verdict)
            raise PropertyFalsified(verdict)

    try:
        check()
    except (PropertyFalsified, BaseExceptionGroup):
        pass
    state.outcomes[name].examples_run = budget.examples
    state.outcomes[name].wall_s = time.perf_counter() - start


def search(
    runner,
    *,
    controller: dict | None = None,
    profile: str = "quick",
    max_examples: int | None = None,
    seed_value: int = 0,
    out_dir: Path | None = None,
    requirements: Requirements | None = None,
    field_settings: FieldSettings | None = None,
    vehicle: str | None = None,
    progress=None,
    method: str = DEFAULT_METHOD,
    properties=None,
    shrink: bool | None = None,
) -> SearchReport:
    """Search for scenarios that falsify the properties.

    Parameters
    ----------
    runner : callable
        ``runner(scenario) -> RunResult`` (normally :func:`odin_cosim.cosim.master.run_scenario`).
    controller : dict, optional
        ``[controller]`` table applied to every generated scenario.
    profile : {"quick", "thorough"}
    max_examples : int, optional
        Overrides the profile's example count.
    seed_value : int
        Seed of the search; the same seed gives the same examples.
    requirements : Requirements, optional
        What every run is judged against (default :class:`Requirements`());
        written into each generated scenario where the scenario format has a
        ``[requirements]`` table, so that counterexamples replay against it.
    field_settings : FieldSettings, optional
        The search space (default :class:`FieldSettings`()).
    vehicle : str, optional
        Plant (and model) preset of every example; None draws from
        ``field_settings.vehicles``.
    out_dir : Path, optional
        Where ``counterexamples/<property>-<n>.toml`` are written (they must
        exist as files to be replayed in a fresh process).
    progress : callable, optional
        Called with ``(runs_so_far, phase)`` after every run.
    method : str
        One of :data:`METHODS`: hypothesis, or an optimizer over the fixed
        parameterization (:mod:`odin_cosim.verify.optimize`).
    properties : sequence of str, optional
        Search these properties only, in this order (default: all, in
        report order); every run is still judged on every property.
    shrink : bool, optional
        Overrides the profile's shrinking (minimizing, for an optimizer).
    """
    if profile not in PROFILES:
        raise ValueError(f"profile={profile!r} is unknown; choose one of {sorted(PROFILES)}")
    if method not in METHODS:
        raise ValueError(f"method={method!r} is unknown; choose one of {list(METHODS)}")
    if requirements is not None and not isinstance(requirements, Requirements):
        raise TypeError(f"requirements={requirements!r} must be a Requirements")
    requirements = requirements or Requirements()
    known = list(property_names(requirements))  # the built-in properties, then one per STL formula
    names = known if properties is None else list(properties)
    unknown = [n for n in names if n not in known]
    if unknown or not names:
        raise ValueError(f"properties={properties!r}: choose from {known}")
    requirements.check_period(DEFAULT_PERIOD_S)  # the generated fields' communication step
    field_settings = field_settings or FieldSettings()
    prof = PROFILES[profile]
    shrink = prof.shrink if shrink is None else bool(shrink)
    n_examples = prof.max_examples if max_examples is None else int(max_examples)
    if n_examples < 1:
        raise ValueError(f"max_examples={n_examples!r} must be >= 1")
    state = _SearchState(runner, requirements, prof.max_shrink_runs, progress)
    strategy = scenarios(controller, vehicle=vehicle, settings=field_settings, requirements=requirements)
    phases = [Phase.explicit, Phase.generate, Phase.target] + ([Phase.shrink] if shrink else [])

    start = time.perf_counter()
    interrupted = False
    with _no_local_constants():
        try:
            if method == "hypothesis":
                for name in names:
                    _search_property(state, name, strategy, n_examples, phases, seed_value)
            else:
                from odin_cosim.verify.optimize import optimize_properties
                from odin_cosim.verify.parameterization import ScenarioSpace

                space = ScenarioSpace(controller, vehicle, field_settings, requirements)
                optimize_properties(
                    state, names, method=method, space=space, n_examples=n_examples, seed_value=seed_value, shrink=shrink
                )
        except KeyboardInterrupt:  # Ctrl-C: report what ran, marked as cut short
            interrupted = True
    wall = time.perf_counter() - start
    state.finish()
    if out_dir is not None:
        for name in state.last_failure:
            outcome = state.outcomes[name]
            outcome.counterexample_path, outcome.replay_command = write_counterexample(
                Path(out_dir), name, outcome.counterexample, seed_value, requirements, method=method
            )
    return SearchReport(
        outcomes=state.outcomes,
        examples_run=len(state.examples_seen),
        runs=len(state.runs),
        seed=seed_value,
        profile=profile,
        wall_s=wall,
        controller=dict(controller or {}),
        requirements=requirements,
        controller_d_safe_m=controller_d_safe(controller),
        controller_identity=identity_of_table(controller or {}),
        vehicles=(vehicle,) if vehicle is not None else tuple(field_settings.vehicles),
        interrupted=interrupted,
        method=method,
        faulted_runs=sum(getattr(r, "error", None) is not None for r in state.runs.values()),
    )


def controller_d_safe(controller: dict | None) -> float | None:
    """The d_safe a ``[controller]`` table gives (its own value or the default); None for a user's controller."""
    from odin_cosim.scenario.definition import ControllerSettings
    from odin_cosim.scenario.user_controller import USER_CONTROLLER_KEYS

    if any(key in (controller or {}) for key in USER_CONTROLLER_KEYS):
        return None
    value = (controller or {}).get("d_safe", ControllerSettings.d_safe)
    return float(value) if value is not None else None


def write_counterexample(
    out_dir: Path, name: str, result, seed_value: int, requirements: Requirements, *, note: str | None = None,
    method: str = DEFAULT_METHOD,
) -> tuple[Path, str]:
    """Write ``result``'s scenario as ``out_dir/counterexamples/<name>-<n>.toml``; return it and its replay command.

    An STL property ``stl.NAME`` is written as ``stl-NAME-<n>.toml``.

    The header gives the seed (and the method, when not hypothesis), the
    requirements, the margin, ``note`` (if any) and the replay command; the
    file is written atomically.
    """
    folder = out_dir / "counterexamples"
    folder.mkdir(parents=True, exist_ok=True)
    stem = name.replace(".", "-")  # stl.NAME: a scenario name has no dot
    n = 1
    while (folder / f"{stem}-{n}.toml").exists():
        n += 1
    path = folder / f"{stem}-{n}.toml"
    scenario = result.scenario.replace(name=f"{stem}-{n}")
    verdict = check_property(name, result, requirements)
    command = f"odin-cosim run {path} --out {out_dir / 'replays' / path.stem}"
    judged = ", ".join(f"{k} = {v:g}" for k, v in requirements.to_dict().items() if not isinstance(v, dict))
    judged += "".join(f", stl.{k} = {v!r}" for k, v in requirements.stl)
    margin = "n/a" if verdict.margin is None else f"{verdict.margin:.6g} {verdict.unit}"
    header = (
        f"# Counterexample to the '{name}' property found by odin-cosim verify"
        + ("" if method == DEFAULT_METHOD else f" --method {method}")
        + f" (seed {seed_value}).\n"
        f"# judged against the requirements: {judged}\n"
        f"# margin {margin}: {verdict.details}\n"
        + (f"# {note}\n" if note else "")
        + f"# replay: {command}\n"
    )
    atomic_write_text(path, header + scenario.to_toml())
    return path, command
