"""The ``odin-cosim`` command line.

Subcommands: ``run``, ``verify``, ``fmu build``, ``fmu validate``, ``fmu export``,
``controller export``, ``linearize``, ``bench``, ``scenarios``, ``campaign``, ``cache``.  Invalid input exits with code 2 and a
one-paragraph message; nothing is half-written.

Each command family has its module here (:mod:`~odin_cosim.cli.run`,
:mod:`~odin_cosim.cli.verify`, :mod:`~odin_cosim.cli.fmu`, :mod:`~odin_cosim.cli.controller`,
:mod:`~odin_cosim.cli.linearize`, :mod:`~odin_cosim.cli.bench`,
:mod:`~odin_cosim.cli.campaign`, :mod:`~odin_cosim.cli.cache`): its arguments, what it prints and the files it
writes.  The library below returns results; only this package prints and
writes them.
"""

from __future__ import annotations

import argparse
import logging
import shlex
import sys

from odin_cosim.cli.bench import add_bench_parser, bench_command
from odin_cosim.cli.cache import add_cache_parser, cache_command
from odin_cosim.cli.campaign import add_campaign_parser, campaign_command
from odin_cosim.cli.controller import add_controller_parser, controller_command
from odin_cosim.cli.fmu import add_fmu_parser, fmu_command
from odin_cosim.cli.linearize import add_linearize_parser, linearize_command
from odin_cosim.cli.run import add_run_parser, add_scenarios_parser, run_command, scenarios_command
from odin_cosim.cli.verify import add_verify_parser, verify_command
from odin_cosim.errors import FMUError, InputError

__all__ = ["main", "build_parser"]

_COMMANDS = {
    "run": (add_run_parser, run_command),
    "verify": (add_verify_parser, verify_command),
    "fmu": (add_fmu_parser, fmu_command),
    "controller": (add_controller_parser, controller_command),
    "linearize": (add_linearize_parser, linearize_command),
    "bench": (add_bench_parser, bench_command),
    "scenarios": (add_scenarios_parser, scenarios_command),
    "campaign": (add_campaign_parser, campaign_command),
    "cache": (add_cache_parser, cache_command),
}
"""Each subcommand's parser builder and implementation, in ``--help`` order."""


DESCRIPTION = (
    "FMI co-simulation and verification of the ODIN underwater vehicle: run a scenario closed loop "
    "(NMPC-APF controller driving the plant FMU), search for counterexamples, run campaigns, "
    "linearize, benchmark, build the FMU, export the controller as an FMU."
)
"""What ``odin-cosim --help`` says of the tool (plain text, no markup)."""

EPILOG = "Run 'odin-cosim COMMAND --help' for a command's options. Exit codes: 0 ok, 1 failed or falsified, 2 bad input, 130 interrupted."
"""The last lines of ``odin-cosim --help``."""


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``odin-cosim``."""
    from odin_cosim.provenance import VERSION

    parser = argparse.ArgumentParser(prog="odin-cosim", description=DESCRIPTION, epilog=EPILOG)
    parser.add_argument("--version", action="version", version=f"odin-cosim {VERSION}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for add_parser, _ in _COMMANDS.values():
        add_parser(sub)
    return parser


def _dispatch(args: argparse.Namespace) -> int:
    if args.command not in _COMMANDS:
        raise InputError(f"unknown command {args.command!r}")
    _, command = _COMMANDS[args.command]
    return command(args)


class _StderrHandler(logging.StreamHandler):
    """A handler that writes to the ``sys.stderr`` of the moment, not the one of when it was made (a caller
    that swaps stderr, as a test's capture or a notebook does, and closes the old one gets the lines)."""

    def __init__(self) -> None:
        super().__init__(sys.stderr)

    @property
    def stream(self):
        return sys.stderr

    @stream.setter
    def stream(self, value) -> None:  # logging.StreamHandler.__init__ sets it; the property wins
        pass


def _show_notices() -> None:
    """Lines of the ``odin_cosim.notice`` logger (e.g. "compiling the NMPC solver ...") go to stderr."""
    notice = logging.getLogger("odin_cosim.notice")
    if not notice.handlers:
        handler = _StderrHandler()
        handler.setFormatter(logging.Formatter("odin-cosim: %(message)s"))
        notice.addHandler(handler)
        notice.setLevel(logging.INFO)
        notice.propagate = False


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``odin-cosim``; returns the exit code."""
    _show_notices()
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return _dispatch(args)
    except InputError as exc:
        print(f"odin-cosim: error: {exc}", file=sys.stderr)
        return 2
    except FMUError as exc:
        print(f"odin-cosim: FMU error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("odin-cosim: interrupted", file=sys.stderr)
        if args.command == "campaign":
            argv = sys.argv[1:] if argv is None else list(argv)
            again = ["odin-cosim", *argv, *([] if "--resume" in argv else ["--resume"])]
            print(
                "odin-cosim: the runs finished so far are stored; continue the campaign with:\n    "
                + " ".join(shlex.quote(a) for a in again),
                file=sys.stderr,
            )
        return 130
