"""Implementations of ``odin-cosim run`` and ``odin-cosim scenarios``."""

from __future__ import annotations

import os
import sys
import tempfile
import time
from pathlib import Path

from odin_cosim.cosim.metric_definitions import summary_rows
from odin_cosim.cosim.metrics import summary_notes
from odin_cosim.scenario.definition import builtin_names, load_scenario
from odin_cosim.errors import InputError

__all__ = ["run_command", "scenarios_command", "format_summary", "check_output_dir"]

_SUMMARY_ROWS = summary_rows()
"""``(key, label, unit)`` of the summary's rows, from the metric definitions."""


def _fmt(value) -> str:
    if value is None:
        return "-"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        return f"{value:.3f}" if abs(value) < 1000 else f"{value:.0f}"
    return str(value)


def format_summary(metrics: dict) -> str:
    """A short two-column table of the headline metrics, then the notes."""
    lines = []
    for key, label, unit in _SUMMARY_ROWS:
        text = _fmt(metrics.get(key))
        lines.append(f"  {label:<22} {text:>10} {unit}")
    lines += [f"  note: {n}" for n in summary_notes(metrics)]
    return "\n".join(lines)


def check_output_dir(out: Path, option: str = "--out") -> Path:
    """Make sure results can be written into ``out`` before anything is computed.

    Every existing part of the path must be a folder, and the deepest existing
    one writable (tried with a temporary file, removed again).  Nothing is
    created.

    Raises
    ------
    InputError
        Naming the option, the path and the problem.
    """
    out = Path(out)
    probe = out
    while not probe.exists():
        if probe.is_symlink():
            raise InputError(f"{option} {str(out)!r}: {str(probe)!r} is a broken symbolic link")
        parent = probe.parent
        if parent == probe:
            break
        probe = parent
    if probe.exists() and not probe.is_dir():
        what = "is a file, not a folder" if probe == out else f"cannot be created: {str(probe)!r} is a file"
        raise InputError(f"{option} {str(out)!r} {what}")
    try:
        fd, name = tempfile.mkstemp(prefix=".odin-cosim-probe-", dir=probe)
    except OSError as exc:
        raise InputError(f"{option} {str(out)!r}: {str(probe)!r} is not writable ({exc.strerror or exc})") from None
    os.close(fd)
    os.unlink(name)
    return out


def run_command(spec: str, out: Path | None, *, progress: bool = True, fmi_version: int | None = None) -> int:
    """Load, run and write one scenario; returns the exit code.

    ``fmi_version`` (None or 2, or 3) picks the plant FMU: ``ODIN.fmu`` or ``ODIN3.fmu``.

    0 when the run completed, 1 when it failed (a fault ended it, or more
    solves failed than the requirements allow: the files are written all the
    same); bad input raises :class:`InputError` (exit 2) before anything runs.
    """
    scenario = load_scenario(spec)
    out_dir = Path(out) if out is not None else Path("reports") / scenario.name
    check_output_dir(out_dir)
    tick = time.perf_counter()
    from odin_cosim.cosim.master import run_scenario

    import_s = time.perf_counter() - tick
    result = run_scenario(scenario, progress=progress and sys.stderr.isatty(), fmi_version=fmi_version)
    tick = time.perf_counter()
    from odin_cosim.report.run_report import write_run_outputs

    files = write_run_outputs(result, out_dir)
    write_s = time.perf_counter() - tick
    m = result.metrics
    print(f"{scenario.name}: {scenario.controller.mode} controller, {m['simulated_s']:g} s simulated")
    print(format_summary(m))
    print(
        f"  timing: imports {import_s:.2f} s, set-up {m['setup_s']:.2f} s, "
        f"closed loop {m['loop_s']:.2f} s, writing {write_s:.2f} s"
    )
    print(f"wrote {', '.join(str(p) for p in files.values())}")
    failures = result.failures()
    for reason in failures:
        print(f"odin-cosim: run failed: {reason}", file=sys.stderr)
    return 1 if failures else 0


def scenarios_command() -> int:
    """Print the built-in scenarios, one per line with a short description."""
    for name in builtin_names():
        sc = load_scenario(name)
        print(
            f"{name:<14} {sc.duration:5.0f} s, {len(sc.path.waypoints)} waypoints, "
            f"{len(sc.obstacles)} obstacles, vehicle {sc.vehicle}"
        )
    return 0
