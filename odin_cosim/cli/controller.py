"""``odin-cosim controller export | bench``: our controller as an FMU, and the FMU against the Python controller.

``controller export SCENARIO [--fmi 2|3] --out DIR`` writes ``DIR/ODIN_NMPC.fmu`` and the
closed loop with the ODIN plant (``closed_loop.ssp``, ``OspSystemStructure.xml``, ``ODIN.fmu``);
:func:`write_controller_outputs` is where the command's files are made (what
the closed loop needs beside the FMU goes there too, so that one command
writes the whole folder).  ``controller bench SCENARIO`` exports the FMU
(FMI 2.0 and 3.0, compiled afresh), runs the scenario closed loop with the
Python controller and replays its updates in the FMU: it prints the FMUs'
sizes, the export times, the agreement and the time per update of both.
"""

from __future__ import annotations

import argparse
import logging
import os
import time
from pathlib import Path

__all__ = ["add_controller_parser", "controller_command", "write_controller_outputs", "format_bench"]


def add_controller_parser(sub) -> None:
    """The ``controller`` subcommand and its ``export`` subcommand."""
    controller = sub.add_parser("controller", help="take our NMPC-APF controller elsewhere (as an FMU)")
    controller_sub = controller.add_subparsers(dest="controller_command", required=True)
    export = controller_sub.add_parser(
        "export", help="write DIR/ODIN_NMPC.fmu: the scenario's controller as a Co-Simulation FMU (native C)")
    export.add_argument("scenario", help="a built-in scenario name or a .toml file (mode nmpc, solver fast or rti)")
    export.add_argument("--fmi", type=int, choices=(2, 3), default=2, help="FMI version (default 2)")
    export.add_argument("--out", type=Path, required=True, help="the folder to write into")
    export.add_argument("--obstacle-slots", type=_slots, default=None, metavar="N",
                        help="obstacles the OCP constrains at once, compiled in (default: the scenario's; give "
                             "more to add obstacles to resources/obstacles.csv later)")
    bench = controller_sub.add_parser(
        "bench", help="the exported FMU against the Python controller on a scenario's updates: sizes, export "
                      "times, agreement, time per update, for the full SQP (fast) and the real-time "
                      "iteration (rti) side by side")
    bench.add_argument("scenario", help="a built-in scenario name or a .toml file (mode nmpc, solver fast or rti)")
    bench.add_argument("--cached", action="store_true",
                       help="take the compiled library from the cache when it is there (default: compile, to time it)")


def _slots(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if not 1 <= value <= 64:
        raise argparse.ArgumentTypeError(f"{value} must be from 1 to 64")
    return value


def write_controller_outputs(scenario, out_dir: Path, *, fmi_version: int, obstacle_slots: int | None) -> list[Path]:
    """Write the command's files into ``out_dir`` (created); returns them in the order written.

    ``ODIN_NMPC.fmu``, then the closed loop with the ODIN plant FMU of the
    same FMI version (:func:`odin_cosim.exchange.ssp.write_closed_loop`):
    ``closed_loop.ssp``, ``OspSystemStructure.xml`` (FMI 2 only: libcosim
    loads no FMI 3) and the copy of ``ODIN.fmu`` (carrying the scenario's
    start values) the OSP file names.  What a user should know about the
    system (no OSP file for FMI 3) goes to stderr.
    """
    from odin_cosim.fmu.build import ensure_fmu
    from odin_cosim.exchange.controller_export import export_controller
    from odin_cosim.exchange.ssp import write_closed_loop

    controller_fmu = export_controller(scenario, out_dir, fmi_version=fmi_version, obstacle_slots=obstacle_slots)
    loop = write_closed_loop(out_dir, scenario, plant_fmu=ensure_fmu(fmi_version), controller_fmu=controller_fmu)
    for note in loop.notes:
        logging.getLogger("odin_cosim.notice").warning("note: %s", note)
    return [controller_fmu, loop.ssp, *([loop.osp] if loop.osp is not None else []), *loop.fmus]


_BENCH_ROWS = (("fmu_solve", "FMU solve_time"), ("fmu_do_step", "FMU fmi2DoStep through fmpy"),
               ("python_solve", "Python solver (solve_ms)"), ("python_update", "Python update()"),
               ("python_prepare", "Python RTI preparation (prep_ms)"))


def format_bench(name: str, exports: list, benches: dict) -> str:
    """The bench's lines: sizes and export times, the agreement and the time per update of each solver, side by side.

    ``benches`` maps a solver (``fast``, ``rti``) to its :func:`~odin_cosim.exchange.controller_bench.bench_controller`.
    """
    first = next(iter(benches.values()))
    lines = [f"{name}: {first['updates']} control updates"]
    for r in exports:
        how = "compiled" if r.compiled else "library from the cache"
        lines.append(f"  ODIN_NMPC.fmu FMI {r.fmi_version}.0, solver {r.solver}: {r.size} bytes, exported in "
                     f"{r.seconds:.1f} s ({how})")
    for solver, bench in benches.items():
        lines.append(f"  {solver}: FMU against the Python controller: {bench['compared']} updates compared, largest "
                     f"thrust difference {bench['max_thrust_difference_N']:.2g} N, {len(bench['status_mismatches'])} "
                     f"status mismatches, {len(bench['rescues'])} IPOPT rescues in Python")
    head = "".join(f"{f'{solver} median':>13}{'p99':>8}{'max':>8}" for solver in benches)
    lines.append(f"  {'time per update (ms)':<36}{head}")
    for key, label in _BENCH_ROWS:
        if not any(key in bench for bench in benches.values()):
            continue
        cells = "".join(f"{b[key]['median_ms']:>13.3f}{b[key]['p99_ms']:>8.3f}{b[key]['max_ms']:>8.3f}" if key in b
                        else f"{'-':>13}{'-':>8}{'-':>8}" for b in benches.values())
        lines.append(f"  {label:<36}{cells}")
    lines.append("  load average at the end (1, 5, 15 min): " + ", ".join(f"{v:.2f}" for v in os.getloadavg()))
    return "\n".join(lines)


def _bench(args: argparse.Namespace) -> int:
    import tempfile

    from odin_cosim.exchange.controller_bench import bench_controller
    from odin_cosim.exchange.controller_export import EXPORTABLE_SOLVERS, check_exportable, export_controller_result
    from odin_cosim.cosim.loading import load_scenario

    scenario = load_scenario(args.scenario)
    check_exportable(scenario)
    variants = {s: scenario.replace(controller=scenario.controller.replace(solver=s)) for s in EXPORTABLE_SOLVERS}
    with tempfile.TemporaryDirectory(prefix="odin-nmpc-bench-") as tmp:
        exports = [export_controller_result(variants["fast"], Path(tmp) / f"fmi{v}", fmi_version=v,
                                            use_cache=args.cached) for v in (2, 3)]
        exports.append(export_controller_result(variants["rti"], Path(tmp) / "rti", fmi_version=2,
                                                use_cache=args.cached))
        benches = {"fast": bench_controller(variants["fast"], exports[0].path),
                   "rti": bench_controller(variants["rti"], exports[2].path)}
    print(format_bench(scenario.name, exports, benches))
    return 0


def controller_command(args: argparse.Namespace) -> int:
    """Export (prints each written file with its size and the time taken) or bench (prints its table)."""
    from odin_cosim.cli.common import check_output_dir
    from odin_cosim.cosim.loading import load_scenario

    if args.controller_command == "bench":
        return _bench(args)
    out_dir = check_output_dir(args.out)
    scenario = load_scenario(args.scenario)
    tick = time.perf_counter()
    paths = write_controller_outputs(scenario, out_dir, fmi_version=args.fmi, obstacle_slots=args.obstacle_slots)
    seconds = time.perf_counter() - tick
    for path in paths:
        print(f"wrote {path} ({path.stat().st_size} bytes)")
    print(f"{scenario.name}: controller exported (FMI {args.fmi}.0) in {seconds:.1f} s")
    from odin_cosim.control.blasfeo import installed_haswell

    shipped = installed_haswell() is not None  # what the export copied into the FMU beside the generic one
    kernels = "the Haswell build (AVX2, FMA) and the generic one" if shipped else "the generic one only"
    print(f"BLASFEO in the FMU: {kernels}, chosen at its first instantiation by the CPU and ODIN_COSIM_BLASFEO")
    return 0
