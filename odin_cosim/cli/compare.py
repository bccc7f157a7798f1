"""``python -m odin_cosim.cli.compare [--out FILE] [--solver NAME] [--curves CSV] [SCENARIO ...]``.

Prints the README's comparison table (:mod:`odin_cosim.cosim.compare`): each
built-in scenario in paper mode and with our controller, beside the published
figures; ``--out`` also writes the rows as JSON.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from odin_cosim.cli.common import write_json_file
from odin_cosim.cosim import compare
from odin_cosim.cosim.compare import DEFAULT_CURVES, comparison_rows, markdown_table, table_rows
from odin_cosim.scenario.definition import builtin_names
from odin_cosim.scenario.schema import SOLVERS

__all__ = ["main"]


def main(argv=None) -> int:
    """Print the comparison table; ``--out`` also writes the rows as JSON."""
    parser = argparse.ArgumentParser(prog="python -m odin_cosim.cli.compare", description=compare.__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=None, help="write the rows as JSON here")
    parser.add_argument("--solver", choices=SOLVERS, default=None, help="solver of our controller")
    parser.add_argument("--curves", type=Path, default=DEFAULT_CURVES, help="the published curves (CSV)")
    parser.add_argument("scenarios", nargs="*", help="built-in names (default: all)")
    args = parser.parse_args(argv)
    unknown = sorted(set(args.scenarios) - set(builtin_names()))
    if unknown:
        parser.error(f"unknown scenario(s) {', '.join(unknown)}; built-ins: {', '.join(builtin_names())}")
    if args.curves != DEFAULT_CURVES and not args.curves.is_file():
        parser.error(f"--curves {args.curves}: no such file")
    rows = comparison_rows(args.scenarios or None, solver=args.solver, curves=args.curves)
    print(markdown_table(rows))
    if args.out is not None:
        write_json_file(args.out, table_rows(rows), make_parent=False)
    return 0


if __name__ == "__main__":
    sys.exit(main())
