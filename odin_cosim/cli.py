"""The ``odin-cosim`` command line.

Subcommands: ``run``, ``verify``, ``fmu build``, ``fmu validate``, ``fmu export``,
``linearize``, ``bench``, ``scenarios``, ``campaign``.  Invalid input exits with code 2 and a
one-paragraph message; nothing is half-written.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from odin_cosim.errors import FMUError, InputError

__all__ = ["main", "build_parser"]


def _positive_int(text: str) -> int:
    """argparse type: an integer >= 1 (the message quotes the value)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"{value} must be >= 1")
    return value


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``odin-cosim``."""
    parser = argparse.ArgumentParser(prog="odin-cosim", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)

    run = sub.add_parser("run", help="run one scenario closed loop and write its results")
    run.add_argument("scenario", help="a built-in scenario name or a .toml file")
    run.add_argument("--out", type=Path, default=None, help="output directory (default reports/NAME)")
    run.add_argument("--no-progress", action="store_true", help="do not show a progress bar")
    run.add_argument("--fmi", type=int, choices=(2, 3), default=None,
                     help="FMI version of the plant FMU: 2 (ODIN.fmu, the default) or 3 (ODIN3.fmu)")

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
    verify.add_argument("--no-progress", action="store_true", help="do not show a progress bar")

    fmu = sub.add_parser("fmu", help="build or validate the ODIN plant FMU")
    fmu_sub = fmu.add_subparsers(dest="fmu_command", required=True)
    fmu_build = fmu_sub.add_parser("build", help="build ODIN.fmu (only when its sources changed)")
    fmu_build.add_argument("--out", type=Path, default=None, help="where to write the .fmu")
    fmu_build.add_argument("--force", action="store_true", help="rebuild even when up to date")
    fmu_build.add_argument("--fmi", type=int, choices=(2, 3), default=2,
                           help="FMI version: 2 (default, build/fmu/ODIN.fmu) or 3 (build/fmu/ODIN3.fmu)")
    fmu_validate = fmu_sub.add_parser("validate", help="validate an FMU with fmpy")
    fmu_validate.add_argument("path", type=Path)
    fmu_export = fmu_sub.add_parser("export", help="write the FMU with the FMI cross-check files (_ref.csv, _in.csv, ...)")
    fmu_export.add_argument("--fmi", type=int, choices=(2, 3), default=2, help="FMI version (default 2)")
    fmu_export.add_argument("--out", type=Path, required=True, help="the folder to write into")

    lin = sub.add_parser("linearize", help="linear analysis of the model (python-control)")
    lin.add_argument("--vehicle", default="hydro", help="vehicle preset (default hydro)")
    lin.add_argument("--out", type=Path, default=None, help="write the analysis as JSON here")

    bench = sub.add_parser("bench", help="benchmark the solvers and the master loop; prints JSON")
    bench.add_argument("--out", type=Path, default=None, help="also write the JSON here")
    bench.add_argument("--short", action="store_true", help="a short run that checks every key")
    bench.add_argument(
        "--repeat",
        type=_positive_int,
        default=None,
        help="closed-loop runs of the fast solver per scenario; its solve times are per-update minima "
        "(default: odin_cosim.cosim.bench.FAST_REPEATS, 4)",
    )

    sub.add_parser("scenarios", help="list the built-in scenarios")

    camp = sub.add_parser("campaign", help="run many scenarios x controller configurations on Dask; verdicts")
    camp.add_argument("file", type=Path, help="the campaign .toml file")
    where = camp.add_mutually_exclusive_group()
    where.add_argument("--workers", type=int, default=None, help="local process workers (default one per core; 1: serial)")
    where.add_argument("--scheduler", default=None, help="a running Dask scheduler, e.g. tcp://10.0.0.5:8786")
    camp.add_argument("--runs", type=int, default=None, help="scenarios per configuration (overrides the file)")
    camp.add_argument("--out", type=Path, default=None, help="output folder (default reports/NAME)")
    camp.add_argument("--db", type=Path, default=None, help="the SQLite file (default DIR/campaign.db)")
    camp.add_argument("--resume", action="store_true", help="continue the campaign stored in the database")
    camp.add_argument("--no-progress", action="store_true", help="do not show a progress bar")
    return parser


def _dispatch(args: argparse.Namespace) -> int:
    if args.command == "run":
        from odin_cosim.cosim.commands import run_command

        return run_command(args.scenario, args.out, progress=not args.no_progress, fmi_version=args.fmi)
    if args.command == "scenarios":
        from odin_cosim.cosim.commands import scenarios_command

        return scenarios_command()
    if args.command == "fmu":
        from odin_cosim.fmu import build as fmu_build

        if args.fmu_command == "build":
            path = fmu_build.build_fmu(args.out, force=args.force, fmi_version=args.fmi)
            print(path)
            return 0
        if args.fmu_command == "export":
            from odin_cosim.fmu.export import export_fmu

            for path in export_fmu(args.out, fmi_version=args.fmi).values():
                print(path)
            return 0
        messages = fmu_build.validate_fmu_file(args.path)
        if messages:
            print(f"{args.path}: invalid FMU", file=sys.stderr)
            for m in messages:
                print(f"  {m}", file=sys.stderr)
            return 1
        print(f"{args.path}: valid (fmpy found no problem)")
        return 0
    if args.command == "verify":
        from odin_cosim.verify.commands import verify_command

        return verify_command(args)
    if args.command == "linearize":
        from odin_cosim.verify.commands import linearize_command

        return linearize_command(args)
    if args.command == "bench":
        from odin_cosim.cosim.bench import bench_command

        return bench_command(args)
    if args.command == "campaign":
        from odin_cosim.verify.campaign.command import campaign_command

        return campaign_command(args)
    raise InputError(f"unknown command {args.command!r}")


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``odin-cosim``; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return _dispatch(args)
    except InputError as exc:
        print(f"odin-cosim: error: {exc}", file=sys.stderr)
        return 2
    except FMUError as exc:
        print(f"odin-cosim: FMU error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("odin-cosim: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
