"""``odin-cosim bench [--short] [--repeat N] [--out FILE]``: the benchmark JSON, printed and written."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from odin_cosim.cli.common import check_output_file, positive_int, write_json_file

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


def bench_command(args: argparse.Namespace) -> int:
    """Print the benchmark JSON (and write it to ``--out``)."""
    from odin_cosim.cosim.bench import FAST_REPEATS, bench

    if args.out is not None:
        check_output_file(args.out)
    result = bench(short=args.short, repeat=FAST_REPEATS if args.repeat is None else args.repeat)
    print(json.dumps(result, indent=2))
    if args.out is not None:
        write_json_file(args.out, result)
    return 0
