"""A whole verification: the property search, the fresh-process replays, the linear analysis.

:func:`run_verification` returns a :class:`VerificationResult` that carries
everything the report and ``verification.json`` show, verdicts included; the
command line (:mod:`odin_cosim.cli.verify`) writes and prints it.  The
counterexample files are written by the search itself, into ``out_dir``: a
counterexample is replayed from its file in a fresh process.
"""

from __future__ import annotations

import math
import tempfile
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

from odin_cosim.errors import ScenarioError, did_you_mean
from odin_cosim.files import read_toml
from odin_cosim.scenario.definition import requirements_error
from odin_cosim.scenario.requirements import Requirements, RequirementsError
from odin_cosim.scenario.stl import DEFAULT_PERIOD_S
from odin_cosim.scenario.user_controller import USER_MODES

__all__ = [
    "VerificationResult",
    "load_config",
    "load_requirements",
    "load_world",
    "run_verification",
    "replay_counterexamples",
    "margin_value",
    "counterexample_margin",
    "verify",
]

_CONFIG_KEYS = {"controller", "vehicle", "world"}
_DICT_SOURCE = "<controller>"
"""What messages call a ``[controller]`` table given to :func:`verify` as a dict."""


def load_config(path: Path | None) -> tuple[dict, str | None]:
    """Read a ``--config`` file: its ``[controller]`` table and optional ``vehicle``.

    The table is validated exactly as a scenario's ``[controller]`` section;
    errors name the file and the field (exit code 2 from the CLI).  Without
    ``vehicle`` (None) the examples are drawn on both plant presets.  A user's
    controller (``python = "module:factory"``, ``fmu = "file.fmu"``) is found
    from the config file's folder and returned resolved (``python_file``, the
    FMU's absolute path), so that every example and counterexample names it.
    """
    if path is None:
        return {}, None
    source = str(path)
    data = read_toml(path, source, what="config file")
    unknown = sorted(set(data) - _CONFIG_KEYS)
    if unknown:
        raise ScenarioError(source, unknown[0],
                            f"is not a config key{did_you_mean(unknown[0], sorted(_CONFIG_KEYS))} (allowed: {sorted(_CONFIG_KEYS)})")
    controller = data.get("controller", {})
    if not isinstance(controller, dict):
        raise ScenarioError(source, "controller", f"= {controller!r} must be a table")
    from odin_cosim.cosim.loading import resolve_controller_table

    controller = resolve_controller_table(controller, source)  # a module or FMU taken from the file's folder
    vehicle = data.get("vehicle")
    # validate through the scenario schema, on a trivial scenario of each preset the search may draw
    from odin_cosim.verify.strategies import FieldSettings

    for preset_name in FieldSettings().vehicles if vehicle is None else (vehicle,):
        _check_config(source, controller, preset_name)
    return controller, vehicle


def _check_config(source: str, controller: dict, vehicle) -> None:
    from odin_cosim.cosim.loading import scenario_from_dict

    scenario_from_dict(
        {
            "name": "config-check",
            "duration": 1.0,
            "vehicle": vehicle,
            "path": {"waypoints": [[0, 0, 0], [1, 0, 0]]},
            "controller": controller,
        },
        source=source,
    )


def load_world(path: Path | None):
    """The :class:`~odin_cosim.verify.world_space.WorldDraws` of a ``--config`` file's ``[world]`` table (None: none)."""
    if path is None:
        return None
    data = read_toml(path, str(path), what="config file")
    if "world" not in data:
        return None
    from odin_cosim.verify.world_space import world_from_table

    return world_from_table(data["world"], str(path))


def load_requirements(path: Path | None) -> Requirements:
    """Read a ``--requirements`` file: a TOML file with one ``[requirements]`` table.

    Raises
    ------
    ScenarioError
        Naming the file and the key, when the file is missing, not TOML, has
        other top-level keys, or a requirement is unknown or out of range
        (exit code 2 from the CLI).
    """
    if path is None:
        return Requirements()
    source = str(path)
    data = read_toml(path, source, what="requirements file")
    unknown = sorted(set(data) - {"requirements"})
    if unknown:
        raise ScenarioError(source, unknown[0], "is not allowed here; the file holds one [requirements] table")
    if "requirements" not in data:
        raise ScenarioError(source, "requirements", "table is missing: write [requirements] and its keys")
    try:
        requirements = Requirements.from_dict(data["requirements"])
        requirements.check_period(DEFAULT_PERIOD_S)  # STL time bounds: the search's communication step
    except RequirementsError as exc:
        raise requirements_error(source, exc) from None
    return requirements


def margin_value(outcome) -> float | None:
    """The worst margin of a :class:`~odin_cosim.verify.search.PropertyOutcome`; None when no run measured it
    (or when its worst run is one a fault ended: margin -inf, see ``fault``)."""
    return outcome.margin


def counterexample_margin(outcome) -> float | None:
    """The margin of a property's counterexample (the shrunk run the search kept): None when it has none or it is
    not finite (a fault)."""
    verdict = outcome.counterexample_verdict
    if verdict is None or verdict.margin is None or not math.isfinite(verdict.margin):
        return None
    return float(verdict.margin)


def replay_counterexamples(report, out_dir: Path) -> None:
    """Replay each counterexample in a fresh process; where the shrunk one does not fail again there,
    try the search's first falsifying run (met before any shrinking) and keep it if it does."""
    from odin_cosim.verify.replay import ReplayOutcome, replay_in_fresh_process
    from odin_cosim.verify.search import write_counterexample

    for name, outcome in report.outcomes.items():
        if outcome.counterexample_path is None:
            continue
        outcome.replay = replay_in_fresh_process(outcome.counterexample_path, name, report.requirements)
        first = outcome.first_counterexample
        if outcome.replay.reproduced or first is None or first is outcome.counterexample:
            continue
        path, command = write_counterexample(
            out_dir, name, first, report.seed, report.requirements,
            note="the search's first falsifying run, unshrunk: the shrunk one did not fail in a fresh process",
            method=getattr(report, "method", "hypothesis"),
        )
        check = replay_in_fresh_process(path, name, report.requirements)
        if check.reproduced:
            Path(outcome.counterexample_path).unlink(missing_ok=True)  # superseded: it does not fail on its own
            outcome.counterexample, outcome.counterexample_path, outcome.replay_command = first, path, command
            outcome.counterexample_verdict = outcome.first_counterexample_verdict
            outcome.replay = ReplayOutcome(
                True, check.margin,
                f"{check.message}; the shrunk example was not, so this is the search's first falsifying run, unshrunk",
            )


def _stl_entry(outcome) -> dict:
    """An STL property's formula and when its worst run was decided (nothing for a built-in property)."""
    verdict = outcome.worst_verdict
    if not outcome.name.startswith("stl.") or verdict is None:
        return {}
    return {"formula": verdict.details.get("formula"), "decided_at_s": verdict.details.get("decided_at_s")}


@dataclass
class VerificationResult:
    """What ``odin-cosim verify`` found: the search (verdicts, counterexamples, replays) and the linear analysis."""

    search: object
    """The :class:`~odin_cosim.verify.search.SearchReport`."""
    linear: object
    """The :class:`~odin_cosim.verify.linear.LinearAnalysis` of the pinned preset, else of ``hydro``."""

    @property
    def all_held(self) -> bool:
        """True when no property was falsified (the exit code's verdict)."""
        return self.search.all_held

    def to_dict(self) -> dict:
        """The ``verification.json`` document."""
        report = self.search
        return {
            "all_held": report.all_held,
            "faulted_runs": report.faulted_runs,
            "interrupted": report.interrupted,
            "examples_run": report.examples_run,
            "runs": report.runs,
            "seed": report.seed,
            "profile": report.profile,
            "method": report.method,
            "wall_s": report.wall_s,
            "controller": report.controller,
            "controller_identity": report.controller_identity,
            "controller_d_safe_m": report.controller_d_safe_m,
            "requirements": report.requirements.to_dict(),
            "vehicles": list(report.vehicles),
            "properties": {
                name: {
                    "held": o.held,
                    "verdict": o.verdict,
                    "fault": o.fault,
                    "worst_margin": margin_value(o),
                    "counterexample_margin": counterexample_margin(o),
                    "unit": o.unit,
                    "note": None if o.measured else o.note,
                    "not_applicable_runs": o.not_applicable,
                    "simulations_to_falsify": o.simulations_to_falsify,
                    "counterexample": str(o.counterexample_path) if o.counterexample_path else None,
                    "replay": o.replay_command,
                    "replay_reproduced": None if o.replay is None else o.replay.reproduced,
                    "replay_margin": None if o.replay is None else o.replay.margin,
                    **_stl_entry(o),
                }
                for name, o in report.outcomes.items()
            },
        }


def run_verification(
    *,
    controller: dict,
    vehicle: str | None,
    profile: str,
    max_examples,
    seed: int,
    out_dir: Path,
    progress: bool,
    requirements: Requirements | None = None,
    method: str = "hypothesis",
    world=None,
) -> VerificationResult:
    """Run the property search, replay its counterexamples, and run the linear analysis.

    ``vehicle`` None draws examples from both plant presets (the linear
    analysis then covers hydro, the preset with damping and saturation).
    The counterexample files go to ``out_dir/counterexamples/``.  ``method``
    is the search (:data:`odin_cosim.verify.search.METHODS`).  ``world``
    (:class:`~odin_cosim.verify.world_space.WorldDraws`, from the config's
    ``[world]``) makes each example draw the world's figures too.
    """
    from odin_cosim.cosim.master import run_scenario
    from odin_cosim.verify.search import search
    from odin_cosim.verify.strategies import FieldSettings

    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(desc="verify", unit="run", leave=False)

    def tick(runs, phase):
        if bar is not None:
            bar.set_postfix_str(phase)
            bar.update(1)

    out_dir = Path(out_dir)
    report = search(
        run_scenario, controller=controller, profile=profile, max_examples=max_examples, seed_value=seed,
        out_dir=out_dir, vehicle=vehicle, progress=tick, requirements=requirements, method=method,
        field_settings=None if world is None else FieldSettings(world=world),
    )
    if bar is not None:
        bar.close()
    if report.interrupted:  # Ctrl-C: the report of what ran, without the replays and the linear analysis
        return VerificationResult(report, None)
    replay_counterexamples(report, out_dir)
    if report.controller_identity.get("kind") in USER_MODES:  # the linear analysis is of our NMPC: not this one
        return VerificationResult(report, None)
    from odin_cosim.verify.linear import analyze

    # one preset's linear analysis: the pinned one, else hydro (the preset with damping and saturation)
    linear = analyze(report.vehicles[0] if len(report.vehicles) == 1 else "hydro")
    return VerificationResult(report, linear)


def _requirements(value):
    if value is None or isinstance(value, Requirements):
        return value if value is not None else Requirements()
    if isinstance(value, Mapping):
        return Requirements.from_dict(dict(value))
    return load_requirements(Path(value))


def _controller(value, vehicle: str | None = None) -> tuple[dict, str | None]:
    """The ``[controller]`` table and pinned vehicle of ``verify(controller=...)``, checked before any run.

    A dict is checked as ``--config``'s table is (:func:`load_config`), on a
    trivial scenario of each preset the search may draw: a bad key or value
    raises :class:`~odin_cosim.errors.ScenarioError` naming ``<controller>``
    and the field, before hypothesis starts.
    """
    if value is None:
        return {}, None
    if isinstance(value, Mapping):
        from odin_cosim.cosim.loading import resolve_controller_table
        from odin_cosim.verify.strategies import FieldSettings

        table = resolve_controller_table(dict(value), _DICT_SOURCE)  # a module next to the working folder
        for preset_name in FieldSettings().vehicles if vehicle is None else (vehicle,):
            _check_config(_DICT_SOURCE, table, preset_name)
        return table, None
    return load_config(Path(value))


def verify(
    *,
    controller=None,
    requirements=None,
    vehicle: str | None = None,
    profile: str = "quick",
    max_examples: int | None = None,
    seed: int = 0,
    out=None,
    progress: bool = False,
    method: str = "hypothesis",
    world=None,
):
    """Search for scenarios that falsify the properties, as ``odin-cosim verify`` does.

    Parameters
    ----------
    controller : Mapping or path, optional
        A ``[controller]`` table (dict), or a ``--config`` TOML file (which may
        also pin ``vehicle``); default: our controller's defaults.  Either may
        name a user's controller (``{"python": "blind:factory"}``,
        ``{"fmu": "my.fmu"}``): a dict's module and FMU are taken from the
        working folder, a file's from its folder.
    requirements : Requirements, Mapping or path, optional
        What runs are judged against: an object, a ``[requirements]`` table or
        a ``--requirements`` file; default: the defaults.
    vehicle : {"paper", "hydro"}, optional
        Draw examples on this plant preset only (default: both).
    profile : {"quick", "thorough"}
    max_examples : int, optional
        Examples per property (default: the profile's).
    seed : int
        Seed of the search: the same seed gives the same examples.
    out : path, optional
        Where the counterexample files go (``OUT/counterexamples/``); default:
        a new temporary folder.
    progress : bool
        Show a progress bar.
    method : str
        The search: ``"hypothesis"`` or an optimizer (``"cross-entropy"``,
        ``"dual-annealing"``, ``"random"``; see :mod:`odin_cosim.verify.optimize`).
    world : Mapping or WorldDraws, optional
        What every example also draws of the world (a ``[world]`` table, see
        :mod:`odin_cosim.verify.world_space`); default: a config file's ``[world]``, else nothing.

    Returns
    -------
    odin_cosim.verify.verification.VerificationResult
        ``.all_held``, ``.search`` (verdicts, counterexamples, replays),
        ``.linear``; ``.to_dict()`` is ``verification.json``.
    """
    table, pinned = _controller(controller, vehicle)
    drawn = None
    if world is not None:
        from odin_cosim.verify.world_space import WorldDraws, world_from_table

        drawn = world if isinstance(world, WorldDraws) else world_from_table(dict(world), "<world>")
    elif controller is not None and not isinstance(controller, Mapping):
        drawn = load_world(Path(controller))  # a --config file's [world]
    judged = _requirements(requirements)  # checked before a folder is made: bad input leaves nothing behind
    if out is not None:
        return run_verification(
            controller=table, vehicle=vehicle or pinned, profile=profile, max_examples=max_examples, seed=seed,
            out_dir=Path(out), progress=progress, requirements=judged, method=method, world=drawn,
        )
    out_dir = Path(tempfile.mkdtemp(prefix="odin-cosim-verify-"))
    finished = False
    try:
        result = run_verification(
            controller=table, vehicle=vehicle or pinned, profile=profile, max_examples=max_examples, seed=seed,
            out_dir=out_dir, progress=progress, requirements=judged, method=method, world=drawn,
        )
        finished = True
        return result
    finally:
        if not finished and not any(out_dir.iterdir()):  # refused (or stopped) before anything was written
            out_dir.rmdir()
