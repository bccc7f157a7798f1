"""``odin-cosim bench [--short] [--repeat N] [--long-run SECONDS] [--falsification] [--campaign-rates] [--peer acados] [--blasfeo] [--out FILE]``: the benchmark JSON, printed and written.

``--peer acados`` runs instead :mod:`odin_cosim.cosim.peer_bench`: ours and
acados on the same paper-3d updates, a table printed, the JSON to ``--out``.

``--falsification`` runs the falsification benchmark instead
(:mod:`odin_cosim.verify.falsification_bench`): it prints the Markdown table
and writes the JSON to ``--out`` and the table beside it (``.md``).
``--campaign-rates`` measures instead the two rates that bound a campaign on
any number of machines (:mod:`odin_cosim.verify.campaign.throughput`): the
store's writes and the scheduler's tasks, a few seconds each.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import sys

from odin_cosim.cli.common import check_output_file, positive_float, positive_int, write_json_file
from odin_cosim.errors import InputError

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
    bench.add_argument(
        "--falsification", action="store_true",
        help="instead: simulations each verify --method needs to falsify each seeded fault (x --trials seeds)",
    )
    bench.add_argument(
        "--campaign-rates", action="store_true",
        help="instead: rows/s the campaign store writes and tasks/s the Dask scheduler completes (2 local workers)",
    )
    bench.add_argument(
        "--peer", choices=("acados",), default=None,
        help="instead: ours (fast SQP, RTI) and acados (SQP, SQP-RTI, from build/peer-venv: make peer-bench) on the "
        "same paper-3d updates, median / p99 / max per update side by side",
    )
    bench.add_argument(
        "--blasfeo", action="store_true",
        help="instead: the fast solver on CasADi's generic BLASFEO and on the one built for this CPU (AVX2, FMA), each "
        "in a child process: paper-3d and the 20 fields, median / p99 / max, and how far the trajectories differ",
    )
    bench.add_argument("--trials", type=positive_int, default=None, help="with --falsification: seeds per fault and method (10)")
    bench.add_argument("--budget", type=positive_int, default=None, help="with --falsification: closed-loop runs per trial (60)")
    bench.add_argument(
        "--methods", default=None,
        help="with --falsification: comma-separated methods (default: every verify --method)",
    )
    bench.add_argument("--workers", type=positive_int, default=1, help="with --falsification: processes (default 1)")


def _falsification(args: argparse.Namespace) -> int:
    from odin_cosim.files import atomic_write_text
    from odin_cosim.verify.falsification_bench import BENCH_BUDGET, BENCH_TRIALS, falsification_bench, markdown_table
    from odin_cosim.verify.search import METHODS

    methods = METHODS if args.methods is None else tuple(m.strip() for m in args.methods.split(",") if m.strip())
    unknown = [m for m in methods if m not in METHODS]
    if unknown or not methods:
        raise InputError(f"--methods={args.methods!r}: choose from {', '.join(METHODS)}")

    def tell(trial):
        shown = "held" if trial.simulations_to_falsify is None else f"falsified by simulation {trial.simulations_to_falsify}"
        print(f"odin-cosim: {trial.fault} {trial.method} seed {trial.seed}: {shown} ({trial.runs} runs, {trial.wall_s:.0f} s)",
              file=sys.stderr, flush=True)

    document = falsification_bench(
        methods=methods, trials=args.trials or BENCH_TRIALS, budget=args.budget or BENCH_BUDGET,
        workers=args.workers, progress=tell,
    )
    table = markdown_table(document)
    print(table, end="")
    if args.out is not None:
        write_json_file(args.out, document)
        atomic_write_text(Path(args.out).with_suffix(".md"), table)
    return 0


def _print_table(document: dict, format_table, out) -> int:
    """Print a side-by-side bench's table of ``document`` (and write it as JSON to ``out`` when given); exit 0."""
    print(format_table(document))
    if out is not None:
        write_json_file(out, document)
    return 0


def bench_command(args: argparse.Namespace) -> int:
    """Print the benchmark JSON (and write it to ``--out``)."""
    from odin_cosim.cosim.bench import FAST_REPEATS, bench, long_run

    if args.out is not None:
        check_output_file(args.out)
    falsification_only = [name for name in ("trials", "budget", "methods") if getattr(args, name, None) is not None]
    if getattr(args, "falsification", False):
        return _falsification(args)
    if falsification_only:
        raise InputError(f"--{falsification_only[0]} needs --falsification")
    if getattr(args, "peer", None) is not None:
        from odin_cosim.cosim.peer_bench import format_table, peer_bench

        return _print_table(peer_bench(peer=args.peer), format_table, args.out)
    if getattr(args, "blasfeo", False):
        from odin_cosim.cosim.blasfeo_bench import blasfeo_bench, format_blasfeo_table

        return _print_table(blasfeo_bench(short=args.short), format_blasfeo_table, args.out)
    if getattr(args, "campaign_rates", False):
        from odin_cosim.verify.campaign.throughput import campaign_rates

        result = campaign_rates()
    elif args.long_run is not None:
        from odin_cosim.report.run_report import render_run_report

        result = long_run(args.long_run, render=render_run_report)
    else:
        result = bench(short=args.short, repeat=FAST_REPEATS if args.repeat is None else args.repeat)
    print(json.dumps(result, indent=2))
    if args.out is not None:
        write_json_file(args.out, result)
    return 0
