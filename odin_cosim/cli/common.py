"""What every command of the command line shares: argument types, the ``--out`` check, JSON files."""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
from pathlib import Path

from odin_cosim.errors import InputError
from odin_cosim.files import atomic_write_text

__all__ = ["positive_int", "positive_float", "check_output_dir", "check_output_file", "show_progress", "write_json_file",
           "write_junit"]


def positive_int(text: str) -> int:
    """argparse type: an integer >= 1 (the message quotes the value)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"{value} must be >= 1")
    return value


def positive_float(text: str) -> float:
    """argparse type: a finite number > 0 (the message quotes the value)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not (value > 0 and value < float("inf")):
        raise argparse.ArgumentTypeError(f"{text} must be a finite number > 0")
    return value


def show_progress(args: argparse.Namespace) -> bool:
    """Whether a command shows its progress bar: not ``--no-progress`` and stderr is a terminal."""
    return not args.no_progress and sys.stderr.isatty()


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


def check_output_file(path: Path, option: str = "--out") -> Path:
    """Make sure a file can be written at ``path`` before anything is computed.

    ``path`` must not be a folder, and its folder must pass :func:`check_output_dir`.

    Raises
    ------
    InputError
        Naming the option, the path and the problem.
    """
    path = Path(path)
    if path.is_dir():
        raise InputError(f"{option} {str(path)!r} is a folder; give a file name")
    check_output_dir(path.parent if str(path.parent) else Path("."), option=f"{option} {str(path)!r}: its folder")
    return path


def write_json_file(path: Path, document, *, allow_nan: bool = True, make_parent: bool = True) -> Path:
    """Write ``document`` as indented JSON and a final newline to ``path``, atomically; returns the path."""
    path = Path(path)
    if make_parent:
        path.parent.mkdir(parents=True, exist_ok=True)
    return atomic_write_text(path, json.dumps(document, indent=2, allow_nan=allow_nan) + "\n")


def write_junit(path: Path, text: str) -> Path:
    """Write the JUnit XML ``text`` (``--junit FILE``) to ``path`` atomically, its folder made; returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    return atomic_write_text(path, text)
