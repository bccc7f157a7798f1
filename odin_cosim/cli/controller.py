"""``odin-cosim controller export SCENARIO [--fmi 2|3] --out DIR``: our controller as an FMU.

:func:`write_controller_outputs` is where the command's files are made; what
the closed loop needs beside the FMU (an SSP, an OSP system structure) goes
there too, so that one command writes the whole folder.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

__all__ = ["add_controller_parser", "controller_command", "write_controller_outputs"]


def add_controller_parser(sub) -> None:
    """The ``controller`` subcommand and its ``export`` subcommand."""
    controller = sub.add_parser("controller", help="take our NMPC-APF controller elsewhere (as an FMU)")
    controller_sub = controller.add_subparsers(dest="controller_command", required=True)
    export = controller_sub.add_parser(
        "export", help="write DIR/ODIN_NMPC.fmu: the scenario's controller as a Co-Simulation FMU (native C)")
    export.add_argument("scenario", help="a built-in scenario name or a .toml file (mode nmpc, solver fast)")
    export.add_argument("--fmi", type=int, choices=(2, 3), default=2, help="FMI version (default 2)")
    export.add_argument("--out", type=Path, required=True, help="the folder to write into")
    export.add_argument("--obstacle-slots", type=_slots, default=None, metavar="N",
                        help="obstacles the OCP constrains at once, compiled in (default: the scenario's; give "
                             "more to add obstacles to resources/obstacles.csv later)")


def _slots(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if not 1 <= value <= 64:
        raise argparse.ArgumentTypeError(f"{value} must be from 1 to 64")
    return value


def write_controller_outputs(scenario, out_dir: Path, *, fmi_version: int, obstacle_slots: int | None) -> list[Path]:
    """Write the command's files into ``out_dir`` (created); returns them in the order written."""
    from odin_cosim.fmu.controller_export import export_controller

    return [export_controller(scenario, out_dir, fmi_version=fmi_version, obstacle_slots=obstacle_slots)]


def controller_command(args: argparse.Namespace) -> int:
    """Export; prints each written file with its size and the time taken."""
    from odin_cosim.cli.common import check_output_dir
    from odin_cosim.scenario.definition import load_scenario

    out_dir = check_output_dir(args.out)
    scenario = load_scenario(args.scenario)
    tick = time.perf_counter()
    paths = write_controller_outputs(scenario, out_dir, fmi_version=args.fmi, obstacle_slots=args.obstacle_slots)
    seconds = time.perf_counter() - tick
    for path in paths:
        print(f"wrote {path} ({path.stat().st_size} bytes)")
    print(f"{scenario.name}: controller exported (FMI {args.fmi}.0) in {seconds:.1f} s")
    return 0
