"""``odin-cosim linearize [--vehicle NAME] [--out FILE]``: the linear analysis on the command line.

Prints a summary (operating points, CasADi vs FMU Jacobian difference,
controllability ranks with single and double thruster failures, spectral
radii, stability margins, the verdict of every check) and writes the full
analysis as JSON to ``--out`` when given.  Exit code 0 when every check
passed, 1 when one failed; an unknown vehicle raises
:class:`~odin_cosim.errors.InputError` (exit code 2 in the CLI) before any
work is done.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

from odin_cosim.cli.common import check_output_file, write_json_file
from odin_cosim.errors import InputError

__all__ = ["add_linearize_parser", "linearize_command", "format_summary", "write_json"]


def add_linearize_parser(sub) -> None:
    """The ``linearize`` subcommand's arguments."""
    lin = sub.add_parser("linearize", help="linear analysis of the model (python-control)")
    lin.add_argument("--vehicle", default="hydro", help="vehicle preset (default hydro)")
    lin.add_argument("--out", type=Path, default=None, help="write the analysis as JSON here")


def _num(value, fmt: str = ".4g") -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "-"
    if isinstance(value, float) and math.isinf(value):
        return "inf"
    return format(value, fmt)


def _table(headers: list[str], rows: list[list[str]], indent: str = "  ") -> list[str]:
    widths = [max(len(h), *(len(r[i]) for r in rows)) if rows else len(h) for i, h in enumerate(headers)]
    line = indent + "  ".join(h.ljust(w) for h, w in zip(headers, widths))
    out = [line, indent + "  ".join("-" * w for w in widths)]
    out += [indent + "  ".join(c.ljust(w) for c, w in zip(r, widths)) for r in rows]
    return out


def format_summary(analysis) -> str:
    """Readable multi-line summary of a :class:`~odin_cosim.verify.linear.LinearAnalysis`."""
    a = analysis
    lines = [f"linear analysis of {a.vehicle!r} (Ts = {a.sample_time:g} s, cruise {a.cruise_speed:g} m/s)", ""]

    jac = {r["point"]: r for r in a.jacobians}
    ctrb = {r["point"]: r for r in a.controllability}
    rows = []
    for p in a.operating_points:
        j = jac.get(p["point"])
        c = ctrb[p["point"]]
        direction = "-" if p["direction"] is None else "(" + ", ".join(f"{d:.3g}" for d in p["direction"]) + ")"
        rows.append(
            [
                p["point"],
                direction,
                _num(p["speed"], ".3g"),
                _num(p["max_thrust"], ".3f"),
                "not run" if j is None else _num(j["max_abs_diff"], ".2e"),
                "-" if j is None else ("yes" if j["agree"] else "NO"),
                f"{c['rank']}/{c['n']}",
                f"{len(c['single_failures_kept'])}/8",
                _num(c["pbh_sigma"], ".3g"),
            ]
        )
    lines.append("operating points (CasADi vs FMU Jacobians, controllability of (A, B)):")
    lines += _table(
        ["point", "direction", "m/s", "max |u0| N", "max |dJ|", "agree", "rank", "1-fail ok", "PBH dist"], rows
    )
    for c in a.controllability:
        if c["single_failures_lost"]:
            lines.append(f"  {c['point']}: failing thruster(s) {c['single_failures_lost']} lose controllability")
    lost = [d["thrusters"] for d in a.double_failures if not d["controllable"]]
    lines.append(
        f"  double failures at hover: {len(a.double_failures) - len(lost)}/{len(a.double_failures)} keep "
        f"controllability" + (f"; lost with {', '.join(str(t) for t in lost)}" if lost else "")
    )
    lines.append("")

    lines.append("spectral radii at hover (discrete, Schur stable if < 1):")
    lines += _table(
        ["loop", "spectral radius", "stable"],
        [[s["loop"], _num(s["spectral_radius"], ".6f"), "yes" if s["schur_stable"] else "no"] for s in a.stability],
    )
    if a.mpc_gain_check is not None:
        g = a.mpc_gain_check
        lines.append(
            f"  unconstrained MPC gain vs CasADi OCP (IPOPT, finite differences): "
            f"max |dK| {g['max_abs_diff']:.3g} (relative {g['relative_diff']:.3g})"
        )
    lines.append("")

    lines.append("stability margins of the LQR loops broken at the input:")
    lines += _table(
        ["channel", "other loops", "GM", "GM dB", "w_pc rad/s", "lower GM", "PM deg", "w_gc rad/s", "min|1+L|",
         "checked"],
        [
            [
                m["channel"],
                m["loop"].split("_")[1],
                _num(m["gain_margin"], ".4g"),
                _num(m["gain_margin_db"], ".2f"),
                _num(m["phase_crossover"], ".4g"),
                "none" if m["lower_gain_margin"] == 0 else _num(m["lower_gain_margin"], ".3g"),
                _num(m["phase_margin"], ".2f"),
                _num(m["gain_crossover"], ".4g"),
                _num(m["stability_margin"], ".3f"),
                "yes" if m["margins_verified"] else "NO",
            ]
            for m in a.margins
        ],
    )
    nyquist = math.pi / a.sample_time
    lines.append(
        f"  GM: upper gain margin (w_pc = {nyquist:.4g} rad/s is the Nyquist frequency, z = -1); "
        "lower GM none: the loop gain may drop to 0"
    )
    lines.append("")

    lines.append("checks:")
    for c in a.checks:
        lines.append(f"  [{'pass' if c['passed'] else 'FAIL'}] {c['check']}: {c['detail']}")
    lines.append(f"verdict: {'all checks passed' if a.passed else 'SOME CHECKS FAILED'}")
    return "\n".join(lines)


def write_json(analysis, out) -> Path:
    """Write ``analysis.to_dict()`` to ``out`` (atomically); returns the path."""
    out = Path(out)
    if out.exists() and out.is_dir():
        raise InputError(f"--out {str(out)!r} is a directory; give a file name")
    return write_json_file(out, analysis.to_dict(), allow_nan=False)


def linearize_command(args: argparse.Namespace) -> int:
    """Run the analysis for ``args.vehicle``, print the summary, write ``args.out``.

    Parameters
    ----------
    args : argparse.Namespace
        ``vehicle`` (preset name, default ``"hydro"``) and ``out`` (path or None).

    Returns
    -------
    int
        0 when every check passed, 1 otherwise.

    Raises
    ------
    InputError
        Unknown vehicle or an unusable ``--out``.
    """
    from odin_cosim.verify.linear import analyze, resolve_vehicle

    vehicle = getattr(args, "vehicle", None) or "hydro"
    out = getattr(args, "out", None)
    resolve_vehicle(vehicle)  # fail fast, before building anything
    if out is not None:
        check_output_file(Path(out))
    analysis = analyze(vehicle)
    print(format_summary(analysis))
    if out is not None:
        print(f"wrote {write_json(analysis, out)}")
    return 0 if analysis.passed else 1
