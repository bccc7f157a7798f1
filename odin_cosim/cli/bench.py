"""``odin-cosim bench [--short] [--repeat N] [--long-run SECONDS] [--out FILE]``: the benchmark JSON, printed and written."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from odin_cosim.cli.common import check_output_file, positive_float, positive_int, write_json_file

__all__ = ["add_bench_parser", "bench_command"]


def add_bench_parser(sub) -> None:
    """The ``bench`` subcommand's arguments."""
    bench = sub.add_parser("bench", help="benchmark the solvers and the master loop; prints JSON")
    bench.add_argument("--out", type=Path, default=None, help="also write the JSON here")
    bench.add_argument("--short", action="store_true", help="a short run that checks every key")
    bench.add_argument(
        "--repeat",
        type=positive_int,
        default=None,
        help="closed-loop runs of the fast solver per scenario; its solve times are per-update minima "
        "(default: odin_cosim.cosim.bench.FAST_REPEATS, 4)",
    )
    bench.add_argument(
        "--long-run",
        type=positive_float,
        default=None,
        metavar="SECONDS",
        help="instead: one run of paper-xy this long, its closed loop against writing its files and report",
    )


def bench_command(args: argparse.Namespace) -> int:
    """Print the benchmark JSON (and write it to ``--out``)."""
    from odin_cosim.cosim.bench import FAST_REPEATS, bench, long_run

    if args.out is not None:
        check_output_file(args.out)
    if args.long_run is not None:
        from odin_cosim.report.run_report import render_run_report

        result = long_run(args.long_run, render=render_run_report)
    else:
        result = bench(short=args.short, repeat=FAST_REPEATS if args.repeat is None else args.repeat)
    print(json.dumps(result, indent=2))
    if args.out is not None:
        write_json_file(args.out, result)
    return 0
