"""``odin-cosim fmu build | validate | export``: the plant FMU on demand."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

__all__ = ["add_fmu_parser", "fmu_command"]


def add_fmu_parser(sub) -> None:
    """The ``fmu`` subcommand and its three subcommands."""
    fmu = sub.add_parser("fmu", help="build or validate the ODIN plant FMU")
    fmu_sub = fmu.add_subparsers(dest="fmu_command", required=True)
    fmu_build = fmu_sub.add_parser("build", help="build ODIN.fmu (only when its sources changed)")
    fmu_build.add_argument("--out", type=Path, default=None, help="where to write the .fmu")
    fmu_build.add_argument("--force", action="store_true", help="rebuild even when up to date")
    fmu_build.add_argument("--no-solvers", action="store_true",
                           help="do not also compile the NMPC solvers of the built-in scenarios (cached once)")
    fmu_build.add_argument("--fmi", type=int, choices=(2, 3), default=2,
                           help="FMI version: 2 (default, build/fmu/ODIN.fmu) or 3 (build/fmu/ODIN3.fmu)")
    fmu_validate = fmu_sub.add_parser("validate", help="validate an FMU with fmpy")
    fmu_validate.add_argument("path", type=Path)
    fmu_export = fmu_sub.add_parser("export", help="write the FMU with the FMI cross-check files (_ref.csv, _in.csv, ...)")
    fmu_export.add_argument("--fmi", type=int, choices=(2, 3), default=2, help="FMI version (default 2)")
    fmu_export.add_argument("--out", type=Path, required=True, help="the folder to write into")


def fmu_command(args: argparse.Namespace) -> int:
    """Build, export or validate; prints the written paths, or the validation's messages (exit 1)."""
    from odin_cosim.cli.common import check_output_file
    from odin_cosim.errors import InputError
    from odin_cosim.fmu import build as fmu_build

    if args.fmu_command == "build":
        if args.out is not None:
            check_output_file(args.out)
        path = fmu_build.build_fmu(args.out, force=args.force, fmi_version=args.fmi)
        print(path)
        if not args.no_solvers:
            from odin_cosim.control.controller import prepare_solvers
            from odin_cosim.scenario import builtin_names, load_scenario

            from odin_cosim.control.codegen_cache import install_objects, prebuilt_objects_dir

            from odin_cosim.control.codegen_cache import install_helpers
            from odin_cosim.control.native import controller_library_path
            from odin_cosim.cosim.metrics import distances_library_path
            from odin_cosim.cosim.period_loop import period_library_path

            prepare_solvers(load_scenario(name) for name in builtin_names())
            # their compiled units beside the FMU, which a first run with an empty cache links, and the controller's
            # C, the clearance metrics and the master's period loop, which it copies instead of compiling
            installed = install_objects()
            installed += install_helpers([controller_library_path(), distances_library_path(), period_library_path()])
            if installed:
                print(prebuilt_objects_dir())
        return 0
    if args.fmu_command == "export":
        from odin_cosim.exchange.export import export_fmu

        for path in export_fmu(args.out, fmi_version=args.fmi).values():
            print(path)
        return 0
    if not args.path.exists():
        raise InputError(f"{args.path}: does not exist")
    if args.path.is_dir():
        raise InputError(f"{args.path}: is a folder, not an .fmu file")
    messages = fmu_build.validate_fmu_file(args.path)
    if messages:
        print(f"{args.path}: invalid FMU", file=sys.stderr)
        for m in messages:
            print(f"  {m}", file=sys.stderr)
        return 1
    print(f"{args.path}: valid (fmpy found no problem)")
    return 0
