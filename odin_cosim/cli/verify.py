"""``odin-cosim verify``: search for scenarios that falsify the properties; write and print the verdicts.

Writes ``OUT/verification.html`` and ``OUT/verification.json`` (the
counterexample files beside them come from the search, see
:mod:`odin_cosim.verify.verification`), and with ``--junit FILE`` the verdicts
as JUnit XML for CI (:mod:`odin_cosim.report.junit`); exit 0 when every
property held, 1 when one was falsified (also by a fault: a run that a fault
ended falsifies every property, see ``docs/verification.md``).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from odin_cosim.cli.common import check_output_dir, check_output_file, show_progress, write_json_file, write_junit
from odin_cosim.errors import InputError

__all__ = ["add_verify_parser", "verify_command", "margin_text", "write_verification"]


def add_verify_parser(sub) -> None:
    """The ``verify`` subcommand's arguments."""
    verify = sub.add_parser("verify", help="search for scenarios that falsify the safety and tracking properties")
    verify.add_argument("--max-examples", type=int, default=None, help="examples per property (default: profile)")
    verify.add_argument("--seed", type=int, default=0, help="seed of the search (default 0)")
    verify.add_argument("--out", type=Path, default=Path("reports/verification"), help="output directory")
    verify.add_argument("--config", type=Path, default=None, help="TOML file with a [controller] section")
    verify.add_argument(
        "--requirements", type=Path, default=None,
        help="TOML file with a [requirements] table: what runs are judged against (default: the defaults)",
    )
    verify.add_argument("--profile", choices=("quick", "thorough"), default="quick", help="settings profile")
    verify.add_argument(
        "--method", default=None, metavar="NAME",
        help="the search: hypothesis (default), cross-entropy, dual-annealing or random (see docs/falsification.md); "
             "bisection with a [boundary] config (docs/perception-and-faults.md)",
    )
    verify.add_argument("--no-progress", action="store_true", help="do not show a progress bar")
    verify.add_argument("--junit", type=Path, default=None, metavar="FILE",
                        help="also write the verdicts as JUnit XML (a test case per property) for CI")


def margin_text(outcome) -> str:
    """The worst margin of a property as the terminal shows it: value and unit, or why there is none."""
    from odin_cosim.verify.verification import margin_value

    value = margin_value(outcome)
    if value is not None:
        return f"{value:.4g} {outcome.unit}"
    if outcome.fault is not None:
        return "none (fault)"
    if outcome.note:
        return outcome.note
    return "-"


def write_verification(result, out_dir: Path) -> dict[str, Path]:
    """Write ``verification.html`` and ``verification.json`` of a VerificationResult into ``out_dir``."""
    from odin_cosim.report.verification_report import write_verification_report

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    html = write_verification_report(result.search, result.linear, out_dir / "verification.html")
    return {"html": html, "json": write_json_file(out_dir / "verification.json", result.to_dict())}


def _print_verdicts(report) -> None:
    from odin_cosim.verify.verification import counterexample_margin, margin_value

    print(f"verification ({report.profile}, seed {report.seed}): {report.examples_run} examples, {report.runs} runs")
    d_safe = "-" if report.controller_d_safe_m is None else f"{report.controller_d_safe_m:g} m"
    print(
        f"  requirement: vehicle clearance (hull and pods) >= {report.requirements.min_clearance_m:g} m, "
        f"tracking RMSE <= {report.requirements.tracking_rmse_m:g} m, "
        f"goal within {report.requirements.goal_tolerance_m:g} m; controller d_safe = {d_safe} (design parameter)"
    )
    identity = getattr(report, "controller_identity", None) or {}
    if identity.get("kind") in ("python", "fmu"):  # ours are named by the config's mode
        from odin_cosim.cosim.identity import describe_identity

        print(f"  controller: {describe_identity(identity)}")
    for name, formula in report.requirements.stl:
        print(f"  requirement: stl.{name} = {formula!r} (robustness >= 0)")
    width = max([14, *map(len, report.outcomes)])
    verdicts = {name: o.verdict.upper() if not o.held else o.verdict for name, o in report.outcomes.items()}
    column = max([10, *map(len, verdicts.values())])
    print(f"  {'property':<{width}} {'verdict':<{column}} {'worst margin':>14}")
    for name, o in report.outcomes.items():
        print(f"  {name:<{width}} {verdicts[name]:<{column}} {margin_text(o):>14}")
        if o.fault is not None:
            print(f"      fault: {o.fault}")
        shrunk = counterexample_margin(o)
        if not o.held and shrunk is not None and shrunk != margin_value(o):
            print(f"      counterexample margin (shrunk, the run the replay makes): {shrunk:.4g} {o.unit}")
        if o.replay_command:
            print(f"      replay: {o.replay_command}")
        if o.replay is not None:
            print(f"      {o.replay.message}")
        if o.simulations_to_falsify is not None:
            print(f"      first falsified by simulation {o.simulations_to_falsify} of {report.runs} ({report.method})")


def _boundary_config(args):
    """The :class:`~odin_cosim.verify.boundary.BoundarySettings` of a ``--config`` file with ``[boundary]``; else None."""
    if args.config is None:
        return None
    from odin_cosim.files import read_toml

    data = read_toml(args.config, str(args.config), what="config file")
    if "boundary" not in data:
        return None
    from odin_cosim.verify.boundary import load_boundary_config

    if getattr(args, "method", None) not in (None, "bisection"):
        raise InputError(f"--method={args.method!r}: a [boundary] config is searched by bisection; give --method "
                         "bisection or no --method")
    return load_boundary_config(args.config, data)


def _boundary_command(args, settings) -> int:
    """``verify --method bisection``: the boundary of one figure; exit 0 when a boundary was found in the bracket."""
    from odin_cosim.verify.boundary import find_boundary
    from odin_cosim.verify.verification import load_requirements

    check_output_dir(args.out)
    requirements = load_requirements(getattr(args, "requirements", None))

    def progress(record):
        if show_progress(args):
            margins = ", ".join(f"{k} {v:.4g}" if v is not None else f"{k} -" for k, v in record["margins"].items())
            print(f"  {settings.parameter} = {record['value']:.4g}: {'held' if record['held'] else 'FAILED'} "
                  f"({margins})", file=sys.stderr)

    result = find_boundary(settings, requirements, seed=args.seed, out_dir=args.out, progress=progress)
    write_json_file(Path(args.out) / "boundary.json", result.to_dict())
    side = "smallest" if settings.holds_at == "high" else "largest"
    print(f"boundary of {settings.parameter} on {settings.scenario.name} (seed {args.seed}), "
          f"{len(result.probes)} runs, properties {', '.join(settings.properties)}:")
    for record in result.probes:
        print(f"  {record['value']:10.4f}  {'held' if record['held'] else 'FAILED':<7} "
              f"min clearance {record['min_clearance_m']:.3f} m, goal {'reached' if record['goal_reached'] else 'missed'}")
    if result.boundary is None:
        print(f"  no value in [{settings.low:g}, {settings.high:g}] holds")
    elif result.failing is None:
        print(f"  every value in [{settings.low:g}, {settings.high:g}] holds")
    else:
        print(f"  {side} value that holds: {result.boundary:.4f} (fails at {result.failing:.4f})")
    for key, path in result.files.items():
        print(f"  {key}: {path}  (replay: odin-cosim run {path})")
    print(f"wrote {Path(args.out) / 'boundary.json'}")
    return 0 if result.boundary is not None and result.failing is not None else 1


def verify_command(args: argparse.Namespace) -> int:
    """``odin-cosim verify``: exit 0 when every property held, 1 when one was falsified."""
    from odin_cosim.report.junit import verification_junit
    from odin_cosim.verify.search import DEFAULT_METHOD, METHODS
    from odin_cosim.verify.verification import load_config, load_requirements, load_world, run_verification

    if args.max_examples is not None and args.max_examples < 1:
        raise InputError(f"--max-examples={args.max_examples} must be >= 1")
    boundary = _boundary_config(args)
    if boundary is not None:
        return _boundary_command(args, boundary)
    if getattr(args, "method", None) == "bisection":
        raise InputError("--method bisection needs a --config file with a [boundary] table (see docs/perception-and-faults.md)")
    method = DEFAULT_METHOD if getattr(args, "method", None) is None else args.method
    if method not in METHODS:
        raise InputError(f"--method={method!r} is unknown; choose one of {', '.join(METHODS)}")
    check_output_dir(args.out)
    junit = getattr(args, "junit", None)
    if junit is not None:
        check_output_file(junit, "--junit")
    controller, vehicle = load_config(args.config)
    world = load_world(args.config)
    requirements = load_requirements(getattr(args, "requirements", None))
    result = run_verification(
        requirements=requirements,
        controller=controller,
        vehicle=vehicle,
        profile=args.profile,
        max_examples=args.max_examples,
        seed=args.seed,
        out_dir=args.out,
        progress=show_progress(args),
        method=method,
        world=world,
    )
    write_verification(result, args.out)
    if junit is not None:
        write_junit(junit, verification_junit(result))
    _print_verdicts(result.search)
    from odin_cosim.verify.optimize import budget_note
    from odin_cosim.verify.search import PROFILES

    examples = args.max_examples if args.max_examples is not None else PROFILES[args.profile].max_examples
    note = budget_note(method, examples)
    if note:
        print(f"  note: {note}")
    print(f"wrote {Path(args.out) / 'verification.html'}" + (f", {junit}" if junit is not None else ""))
    if result.search.interrupted:
        print(f"odin-cosim: interrupted: the report holds the {result.search.runs} runs made until then",
              file=sys.stderr)
        return 130
    if result.search.faulted_runs:
        print(f"odin-cosim: {result.search.faulted_runs} of {result.search.runs} runs ended in a fault: no property "
              "can hold on them (exit 1)", file=sys.stderr)
    return 0 if result.all_held else 1
