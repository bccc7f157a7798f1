"""``odin-cosim run SCENARIO`` and ``odin-cosim scenarios``: one closed loop, and the built-in list."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from odin_cosim.cli.common import check_output_dir, show_progress
from odin_cosim.cosim.metric_definitions import summary_rows
from odin_cosim.files import folder_lock

__all__ = ["add_run_parser", "add_scenarios_parser", "run_command", "scenarios_command", "format_summary"]

_SUMMARY_ROWS = summary_rows()
"""``(key, label, unit)`` of the summary's rows, from the metric definitions."""


def add_run_parser(sub) -> None:
    """The ``run`` subcommand's arguments."""
    run = sub.add_parser("run", help="run one scenario closed loop and write its results")
    run.add_argument("scenario", help="a built-in scenario name or a .toml file")
    run.add_argument("--out", type=Path, default=None, help="output directory (default reports/NAME)")
    run.add_argument("--no-progress", action="store_true", help="do not show a progress bar")
    run.add_argument("--fmi", type=int, choices=(2, 3), default=None,
                     help="FMI version of the plant FMU: 2 (ODIN.fmu, the default) or 3 (ODIN3.fmu)")


def add_scenarios_parser(sub) -> None:
    """The ``scenarios`` subcommand (no arguments)."""
    sub.add_parser("scenarios", help="list the built-in scenarios")


def _fmt(value) -> str:
    if value is None:
        return "-"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        return f"{value:.3f}" if abs(value) < 1000 else f"{value:.0f}"
    return str(value)


_NAVIGATION_ROWS = ("nav_error_rms_m", "nav_error_max_m")
"""Summary rows of a run with ``[navigation]`` only (without it the controller gets the true state)."""


def format_summary(metrics: dict, *, navigation: bool = True) -> str:
    """A short two-column table of the headline metrics, the STL formulas' verdicts (if any), then the notes.

    ``navigation=False`` (a scenario without ``[navigation]``) leaves out the
    navigation error rows: the controller got the true state, there is no
    error to speak of (metrics.json keeps them, at 0).
    """
    from odin_cosim.cosim.metrics import summary_notes

    lines = []
    for key, label, unit in _SUMMARY_ROWS:
        if not navigation and key in _NAVIGATION_ROWS:
            continue
        text = _fmt(metrics.get(key))
        lines.append(f"  {label:<22} {text:>10} {unit}")
    lines += _stl_lines(metrics.get("stl") or {})
    lines += [f"  note: {n}" for n in summary_notes(metrics)]
    return "\n".join(lines)


def _stl_lines(stl: dict) -> list[str]:
    """One line per STL formula: held or violated, its robustness and when it is decided."""
    lines = []
    width = max([18, *(len(name) for name in stl)])
    for name, entry in stl.items():
        robustness, decided = entry.get("robustness"), entry.get("decided_at_s")
        verdict = "holds" if entry.get("holds") else "VIOLATED" if not entry.get("fault") else "FAULT"
        value = "-" if robustness is None else f"{robustness:.4g}"
        at = f" at t = {decided:.2f} s" if decided is not None else ""
        lines.append(f"  stl.{name:<{width}} {verdict:>8}  robustness {value}{at}")
    return lines


def run_command(args: argparse.Namespace) -> int:
    """Load, run and write one scenario; returns the exit code.

    ``args.fmi`` (None or 2, or 3) picks the plant FMU: ``ODIN.fmu`` or ``ODIN3.fmu``.

    0 when the run completed, 1 when it failed (a fault ended it, or more
    solves failed than the requirements allow: the files are written all the
    same); bad input raises :class:`~odin_cosim.errors.InputError` (exit 2)
    before anything runs.
    """
    from odin_cosim.cosim.loading import load_scenario

    scenario = load_scenario(args.scenario)
    out_dir = Path(args.out) if args.out is not None else Path("reports") / scenario.name
    check_output_dir(out_dir)
    tick = time.perf_counter()
    from odin_cosim.cosim.master import run_scenario

    import_s = time.perf_counter() - tick
    from odin_cosim.report.run_report import write_run_outputs

    with folder_lock(out_dir, wait=False):  # another run writing here: exit 2 before any work
        result = run_scenario(scenario, progress=show_progress(args), fmi_version=args.fmi, keep_on_interrupt=True)
        tick = time.perf_counter()
        files = write_run_outputs(result, out_dir)
        write_s = time.perf_counter() - tick
    m = result.metrics
    user = scenario.controller.user
    named = "" if user is None else f" {user.name}"  # a user's controller: which one
    print(f"{scenario.name}: {scenario.controller.mode} controller{named}, {m['simulated_s']:g} s simulated")
    print(format_summary(m, navigation=scenario.navigation is not None))
    print(
        f"  timing: imports {import_s:.2f} s, set-up {m['setup_s']:.2f} s, "
        f"closed loop {m['loop_s']:.2f} s, writing {write_s:.2f} s"
    )
    print(f"wrote {', '.join(str(p) for p in files.values())}")
    for missed in result.failures()[len(result.faults()):]:
        print(f"  requirement missed: {missed}")
    faults = result.faults()
    for reason in faults:
        print(f"odin-cosim: run failed: {reason}", file=sys.stderr)
    if result.error is not None and result.error.get("kind") == "interrupted":
        return 130
    return 1 if faults else 0


def scenarios_command(args: argparse.Namespace) -> int:
    """Print the built-in scenarios, one per line with a short description."""
    from odin_cosim.cosim.loading import load_scenario
    from odin_cosim.scenario.definition import builtin_names

    for name in builtin_names():
        sc = load_scenario(name)
        print(
            f"{name:<14} {sc.duration:5.0f} s, {len(sc.path.waypoints)} waypoints, "
            f"{len(sc.obstacles)} obstacles, vehicle {sc.vehicle}"
        )
    return 0
