"""Implementations of ``odin-cosim verify`` and ``odin-cosim linearize``."""

from __future__ import annotations

import json
import sys
from pathlib import Path

from odin_cosim.scenario.requirements import Requirements, RequirementsError
from odin_cosim.errors import InputError, ScenarioError
from odin_cosim.files import read_toml

__all__ = ["verify_command", "linearize_command", "load_config", "load_requirements", "run_verification"]

_CONFIG_KEYS = {"controller", "vehicle"}


def load_config(path: Path | None) -> tuple[dict, str | None]:
    """Read a ``--config`` file: its ``[controller]`` table and optional ``vehicle``.

    The table is validated exactly as a scenario's ``[controller]`` section;
    errors name the file and the field (exit code 2 from the CLI).  Without
    ``vehicle`` (None) the examples are drawn on both plant presets.
    """
    if path is None:
        return {}, None
    source = str(path)
    data = read_toml(path, source, what="config file")
    unknown = sorted(set(data) - _CONFIG_KEYS)
    if unknown:
        raise ScenarioError(source, unknown[0], f"is not a config key; allowed: {sorted(_CONFIG_KEYS)}")
    controller = data.get("controller", {})
    if not isinstance(controller, dict):
        raise ScenarioError(source, "controller", f"= {controller!r} must be a table")
    vehicle = data.get("vehicle")
    # validate through the scenario schema, on a trivial scenario of each preset the search may draw
    from odin_cosim.verify.strategies import FieldSettings

    for preset_name in FieldSettings().vehicles if vehicle is None else (vehicle,):
        _check_config(source, controller, preset_name)
    return controller, vehicle


def _check_config(source: str, controller: dict, vehicle) -> None:
    from odin_cosim.scenario.definition import scenario_from_dict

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
        return Requirements.from_dict(data["requirements"])
    except RequirementsError as exc:
        raise ScenarioError(source, "[requirements]", str(exc)) from None
    except TypeError as exc:  # a dataclass refusing a key
        raise ScenarioError(source, "[requirements]", str(exc)) from None


def _margin_json(outcome):
    if outcome.measured and outcome.worst_margin != float("inf"):
        return outcome.worst_margin
    return None


def _margin_text(outcome) -> str:
    if outcome.measured and outcome.worst_margin != float("inf"):
        return f"{outcome.worst_margin:.4g} {outcome.unit}"
    if outcome.note:
        return outcome.note
    return "-"


def _replay_counterexamples(report, out_dir: Path) -> None:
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
        )
        check = replay_in_fresh_process(path, name, report.requirements)
        if check.reproduced:
            Path(outcome.counterexample_path).unlink(missing_ok=True)  # superseded: it does not fail on its own
            outcome.counterexample, outcome.counterexample_path, outcome.replay_command = first, path, command
            outcome.replay = ReplayOutcome(
                True, check.margin,
                f"{check.message}; the shrunk example was not, so this is the search's first falsifying run, unshrunk",
            )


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
):
    """Run the property search and the linear analysis; write the report. Returns the SearchReport.

    ``vehicle`` None draws examples from both plant presets (the linear
    analysis then covers each of them).
    """
    from odin_cosim.cosim.master import run_scenario
    from odin_cosim.verify.search import search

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
        run_scenario,
        controller=controller,
        profile=profile,
        max_examples=max_examples,
        seed_value=seed,
        out_dir=out_dir,
        vehicle=vehicle,
        progress=tick,
        requirements=requirements,
    )
    if bar is not None:
        bar.close()
    _replay_counterexamples(report, out_dir)
    from odin_cosim.verify.linear import analyze

    # one preset's linear analysis: the pinned one, else hydro (the preset with damping and saturation)
    linear = analyze(report.vehicles[0] if len(report.vehicles) == 1 else "hydro")
    from odin_cosim.report.verification_report import write_verification_report

    out_dir.mkdir(parents=True, exist_ok=True)
    write_verification_report(report, linear, out_dir / "verification.html")
    summary = {
        "all_held": report.all_held,
        "examples_run": report.examples_run,
        "runs": report.runs,
        "seed": report.seed,
        "profile": report.profile,
        "wall_s": report.wall_s,
        "controller": report.controller,
        "controller_d_safe_m": report.controller_d_safe_m,
        "requirements": report.requirements.to_dict(),
        "vehicles": list(report.vehicles),
        "properties": {
            name: {
                "held": o.held,
                "worst_margin": _margin_json(o),
                "unit": o.unit,
                "note": None if o.measured else o.note,
                "not_applicable_runs": o.not_applicable,
                "counterexample": str(o.counterexample_path) if o.counterexample_path else None,
                "replay": o.replay_command,
                "replay_reproduced": None if o.replay is None else o.replay.reproduced,
                "replay_margin": None if o.replay is None else o.replay.margin,
            }
            for name, o in report.outcomes.items()
        },
    }
    tmp = out_dir / ".verification.json.tmp"
    tmp.write_text(json.dumps(summary, indent=2) + "\n", encoding="utf-8")
    tmp.replace(out_dir / "verification.json")
    return report


def verify_command(args) -> int:
    """``odin-cosim verify``: exit 0 when every property held, 1 when one was falsified."""
    if args.max_examples is not None and args.max_examples < 1:
        raise InputError(f"--max-examples={args.max_examples} must be >= 1")
    controller, vehicle = load_config(args.config)
    requirements = load_requirements(getattr(args, "requirements", None))
    report = run_verification(
        requirements=requirements,
        controller=controller,
        vehicle=vehicle,
        profile=args.profile,
        max_examples=args.max_examples,
        seed=args.seed,
        out_dir=args.out,
        progress=not args.no_progress and sys.stderr.isatty(),
    )
    print(f"verification ({report.profile}, seed {report.seed}): {report.examples_run} examples, {report.runs} runs")
    d_safe = "-" if report.controller_d_safe_m is None else f"{report.controller_d_safe_m:g} m"
    print(
        f"  requirement: hull clearance >= {report.requirements.min_clearance_m:g} m, "
        f"tracking RMSE <= {report.requirements.tracking_rmse_m:g} m, "
        f"goal within {report.requirements.goal_tolerance_m:g} m; controller d_safe = {d_safe} (design parameter)"
    )
    print(f"  {'property':<14} {'verdict':<10} {'worst margin':>14}")
    for name, o in report.outcomes.items():
        verdict = "held" if o.held else "FALSIFIED"
        margin = _margin_text(o)
        print(f"  {name:<14} {verdict:<10} {margin:>14}")
        if o.replay_command:
            print(f"      replay: {o.replay_command}")
        if o.replay is not None:
            print(f"      {o.replay.message}")
    print(f"wrote {Path(args.out) / 'verification.html'}")
    return 0 if report.all_held else 1


def linearize_command(args) -> int:
    """``odin-cosim linearize``: delegated to :mod:`odin_cosim.verify.linear_command`."""
    from odin_cosim.verify.linear_command import linearize_command as run

    return run(args)
