"""The system C compiler: found by one rule, run by one function.

Everything the toolkit compiles -- the plant FMU's binary
(:mod:`odin_cosim.fmu.build`), the NMPC's generated code
(:mod:`odin_cosim.control.codegen_cache`) and the small helper libraries of one
C file each (:func:`cached_library`: the trajectory CSV writer, the plant's
stepping loop) -- goes through :func:`run_compiler`, so they find the same
compiler and fail alike:

* the compiler is ``$CC`` split into words as a shell would (``CC="gcc -O1"``
  runs ``gcc -O1 ...``), else ``cc``, else ``gcc`` (:func:`compiler_command`);
* a compiler that is not on ``PATH``, one that fails, and one that does not
  finish within the timeout each raise :class:`CompilerError`, which names the
  compiler (and where it came from), the command, and quotes the compiler's
  standard error.
"""

from __future__ import annotations

import ctypes
import hashlib
import logging
import os
import shlex
import shutil
import subprocess
from collections.abc import Callable, Sequence
from pathlib import Path

from odin_cosim.errors import OdinCosimError
from odin_cosim.files import temporary_name

__all__ = ["CompilerError", "DEFAULT_TIMEOUT_S", "compiler_command", "compiler_version", "run_compiler",
           "cached_library", "optional_function"]

DEFAULT_TIMEOUT_S = 600.0
"""How long one compiler run may take (s) before it is stopped and reported."""

_DEFAULT_COMPILERS = ("cc", "gcc")
_STDERR_TAIL = 4000  # characters of the compiler's standard error quoted in an error
_VERSIONS: dict[tuple[str, ...], str] = {}


class CompilerError(OdinCosimError, RuntimeError):
    """The C compiler is missing, failed or timed out (the message names it and quotes its stderr)."""


def compiler_command() -> tuple[str, ...]:
    """The C compiler as command words: ``$CC`` split like a shell word list, else ``cc`` (``gcc`` if no ``cc``).

    Raises
    ------
    CompilerError
        ``$CC`` cannot be split (an unclosed quote).
    """
    env = os.environ.get("CC", "").strip()
    if env:
        try:
            return tuple(shlex.split(env))
        except ValueError as exc:
            raise CompilerError(f"CC={env!r} is not a valid command: {exc}") from None
    return (_DEFAULT_COMPILERS[0],) if shutil.which(_DEFAULT_COMPILERS[0]) else (_DEFAULT_COMPILERS[1],)


def _origin() -> str:
    return "from $CC" if os.environ.get("CC", "").strip() else "the default"


def _require(compiler: tuple[str, ...]) -> None:
    if not compiler or shutil.which(compiler[0]) is None:
        name = compiler[0] if compiler else ""
        raise CompilerError(f"no C compiler: {name!r} ({_origin()}) is not on PATH (set CC or install gcc)")


def _stderr_suffix(text: str | None) -> str:
    """``":\n"`` and the end of the compiler's standard error, or nothing when it wrote none."""
    text = (text or "").strip()
    return f":\n{text[-_STDERR_TAIL:]}" if text else ""


def _run(cmd: list[str], what: str, timeout: float) -> subprocess.CompletedProcess:
    name = cmd[0]
    try:
        result = subprocess.run(cmd, capture_output=True, text=True, check=False, timeout=timeout)
    except subprocess.TimeoutExpired as exc:
        stderr = exc.stderr.decode("utf-8", "replace") if isinstance(exc.stderr, bytes) else exc.stderr
        raise CompilerError(f"the C compiler {name!r} did not finish {what} within {timeout:g} s "
                            f"({' '.join(cmd)}){_stderr_suffix(stderr)}") from None
    except OSError as exc:
        raise CompilerError(f"the C compiler {name!r} ({_origin()}) cannot be run {what}: "
                            f"{exc.strerror or exc} ({' '.join(cmd)})") from None
    if result.returncode != 0:
        raise CompilerError(f"the C compiler {name!r} failed with exit code {result.returncode} {what} "
                            f"({' '.join(cmd)}){_stderr_suffix(result.stderr)}")
    return result


def compiler_version(compiler: tuple[str, ...] | None = None) -> str:
    """The first line of ``COMPILER --version`` (the words themselves if it prints none); run once per process.

    Raises
    ------
    CompilerError
        The compiler is missing or fails.
    """
    compiler = compiler_command() if compiler is None else tuple(compiler)
    if compiler not in _VERSIONS:
        _require(compiler)
        out = _run([*compiler, "--version"], "when asked for its version", DEFAULT_TIMEOUT_S).stdout
        _VERSIONS[compiler] = out.splitlines()[0] if out else " ".join(compiler)
    return _VERSIONS[compiler]


def run_compiler(
    args: Sequence[str],
    *,
    compiler: tuple[str, ...] | None = None,
    what: str = "compiling",
    timeout: float = DEFAULT_TIMEOUT_S,
) -> subprocess.CompletedProcess:
    """Run the C compiler with ``args`` (flags, sources, ``-o`` ...).

    Parameters
    ----------
    args : sequence of str
        Everything after the compiler's own words.
    compiler : tuple of str, optional
        The compiler's words; default :func:`compiler_command`.
    what : str
        What the run does, for the messages (e.g. ``"compiling the FMU"``).
    timeout : float
        Seconds before the run is stopped.

    Returns
    -------
    subprocess.CompletedProcess
        The finished run (text output captured).

    Raises
    ------
    CompilerError
        The compiler is not on ``PATH``, cannot be run, exits with an error
        (its standard error is quoted) or takes longer than ``timeout``.
    """
    compiler = compiler_command() if compiler is None else tuple(compiler)
    _require(compiler)
    return _run([*compiler, *args], what, timeout)


def cached_library(source: Path | Sequence[Path], folder: Path, stem: str, flags: Sequence[str], *, what: str,
                   depends: Sequence[Path] = (), prebuilt: Path | None = None) -> Path:
    """The shared library of the C file ``source`` (or files), compiled once into ``folder``.

    The file is ``folder/<stem>_<key>.so``, ``key`` a hash of the source, the
    files it ``depends`` on, the flags and the compiler (its words and
    version), so an edited source or header or another compiler builds anew
    beside the old one.  It is written under a
    temporary name and renamed, so a process never loads half a library.

    Parameters
    ----------
    source : pathlib.Path or sequence of pathlib.Path
        The C file, or the C files compiled together.
    folder : pathlib.Path
        The cache folder (made when missing).
    stem : str
        The library's name before its key.
    flags : sequence of str
        The compiler's flags (``-shared`` and ``-fPIC`` among them); ``-lm`` is added.
    what : str
        What the build is, for the messages (e.g. ``"building the CSV writer"``).
    depends : sequence of pathlib.Path
        The headers ``source`` includes (their text is part of the key).
    prebuilt : pathlib.Path, optional
        A folder of libraries built before (``odin-cosim fmu build`` installs
        some beside the plant FMU): one of the same name, hence the same key,
        is copied into ``folder`` instead of compiled.

    Returns
    -------
    pathlib.Path
        The library (the one already in ``folder`` when there is one).

    Raises
    ------
    CompilerError
        As :func:`run_compiler`.
    OSError
        ``folder`` cannot be written.
    """
    sources = [Path(source)] if isinstance(source, (str, os.PathLike)) else [Path(f) for f in source]
    code = b"".join(f.read_bytes() for f in (*sources, *depends))
    key = hashlib.sha256(code + repr((tuple(flags), compiler_command(), compiler_version())).encode()).hexdigest()[:16]
    library = Path(folder) / f"{stem}_{key}.so"
    if not library.is_file():
        library.parent.mkdir(parents=True, exist_ok=True)
        tmp = temporary_name(library)
        try:
            if prebuilt is not None and (Path(prebuilt) / library.name).is_file():
                shutil.copyfile(Path(prebuilt) / library.name, tmp)
            else:
                run_compiler([*flags, *map(str, sources), "-o", str(tmp), "-lm"], what=what)
            os.replace(tmp, library)
        finally:
            tmp.unlink(missing_ok=True)
    return library


def optional_function(library_path: Callable[[], Path], name: str, argtypes, restype, *, what: str, instead: str,
                      log: logging.Logger):
    """The function ``name`` of the library ``library_path()`` builds (a :func:`cached_library`), typed with
    ``argtypes`` and ``restype``; None where it cannot be built or loaded, with one warning on ``log``: ``what`` is
    not available, and ``instead`` what runs in its place (the caller caches the answer)."""
    try:
        function = getattr(ctypes.CDLL(str(library_path())), name)
    except (CompilerError, OSError, AttributeError) as exc:  # FileNotFoundError is an OSError
        log.warning("%s is not available (%s); %s", what, exc, instead)
        return None
    function.argtypes = argtypes
    function.restype = restype
    return function

