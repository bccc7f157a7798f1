"""Implementations of ``odin-cosim verify`` and ``odin-cosim linearize``."""

from __future__ import annotations

import json
import sys
import tomllib
from pathlib import Path

from odin_cosim.errors import InputError, ScenarioError

__all__ = ["verify_command", "linearize_command", "load_config", "run_verification"]

_CONFIG_KEYS = {"controller", "vehicle"}


def load_config(path: Path | None) -> tuple[dict, str]:
    """Read a ``--config`` file: its ``[controller]`` table and optional ``vehicle``.

    The table is validated exactly as a scenario's ``[controller]`` section;
    errors name the file and the field (exit code 2 from the CLI).
    """
    if path is None:
        return {}, "hydro"
    source = str(path)
    try:
        data = tomllib.loads(Path(path).read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ScenarioError(source, "", "file not found") from None
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(source, "", f"is not valid TOML: {exc}") from None
    unknown = sorted(set(data) - _CONFIG_KEYS)
    if unknown:
        raise ScenarioError(source, unknown[0], f"is not a config key; allowed: {sorted(_CONFIG_KEYS)}")
    controller = data.get("controller", {})
    if not isinstance(controller, dict):
        raise ScenarioError(source, "controller", f"= {controller!r} must be a table")
    vehicle = data.get("vehicle", "hydro")
    # validate through the scenario schema, on a trivial scenario
    from odin_cosim.cosim.scenario import scenario_from_dict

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
    return controller, vehicle


def run_verification(
    *, controller: dict, vehicle: str, profile: str, max_examples, seed: int, out_dir: Path, progress: bool
):
    """Run the property search and the linear analysis; write the report. Returns the SearchReport."""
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
    )
    if bar is not None:
        bar.close()
    from odin_cosim.verify.linear import analyze

    linear = analyze(vehicle)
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
        "properties": {
            name: {
                "held": o.held,
                "worst_margin": o.worst_margin if o.worst_margin != float("inf") else None,
                "unit": o.unit,
                "counterexample": str(o.counterexample_path) if o.counterexample_path else None,
                "replay": o.replay_command,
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
    report = run_verification(
        controller=controller,
        vehicle=vehicle,
        profile=args.profile,
        max_examples=args.max_examples,
        seed=args.seed,
        out_dir=args.out,
        progress=not args.no_progress and sys.stderr.isatty(),
    )
    print(f"verification ({report.profile}, seed {report.seed}): {report.examples_run} examples, {report.runs} runs")
    print(f"  {'property':<14} {'verdict':<10} {'worst margin':>14}")
    for name, o in report.outcomes.items():
        verdict = "held" if o.held else "FALSIFIED"
        margin = "-" if o.worst_margin == float("inf") else f"{o.worst_margin:.4g} {o.unit}"
        print(f"  {name:<14} {verdict:<10} {margin:>14}")
        if o.replay_command:
            print(f"      replay: {o.replay_command}")
    print(f"wrote {Path(args.out) / 'verification.html'}")
    return 0 if report.all_held else 1


def linearize_command(args) -> int:
    """``odin-cosim linearize``: delegated to :mod:`odin_cosim.verify.linear_command`."""
    from odin_cosim.verify.linear_command import linearize_command as run

    return run(args)
