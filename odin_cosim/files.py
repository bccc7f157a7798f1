"""Reading and writing the project's files: one TOML reader, one atomic writer.

Every TOML file the toolkit reads (a scenario, a campaign, a ``verify`` config or
requirements file) goes through :func:`read_toml`, so a missing file, a folder, a
file that is not UTF-8 and a TOML syntax error are reported alike: a
:class:`~odin_cosim.errors.ScenarioError` that names the file and the problem
(exit code 2 from the CLI).

Every file the toolkit writes goes through :func:`atomic_write_bytes` or
:func:`atomic_write_text`: the content is written to a fresh, unique temporary
name beside the target and moved into place with :func:`os.replace`, so a
reader sees the old file or the new one, never half of one, and two writers of
the same file never share a temporary name (the later one wins, whole).  The
file gets the mode ``0666`` less the process umask (``0644`` under the usual
umask), like any file ``open()`` creates.
"""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import os
import re
import secrets
import threading
import tomllib
from pathlib import Path

from odin_cosim.errors import InputError, ScenarioError

__all__ = [
    "read_toml", "parse_toml", "atomic_write_bytes", "atomic_write_text", "temporary_name", "cache_home",
    "FolderInUse", "folder_lock", "LOCK_NAME", "file_sha256", "register_shipped_file", "local_copy",
]

_TOML_POSITION = re.compile(r"\(at (line \d+, column \d+|end of document)\)\s*$")


def parse_toml(text: str, source: str) -> dict:
    """Parse TOML text; a syntax error becomes a ScenarioError with line and column.

    Parameters
    ----------
    text : str
        The TOML document.
    source : str
        The file name the messages name.

    Returns
    -------
    dict
        The document's table.

    Raises
    ------
    ScenarioError
        ``SOURCE: is not valid TOML: WHAT at line L, column C``.
    """
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        msg = str(exc)
        m = _TOML_POSITION.search(msg)
        where = m.group(1) if m else "an unknown position"
        what = msg[: m.start()].strip() if m else msg
        raise ScenarioError(source, "", f"is not valid TOML: {what} at {where}") from None


def read_toml(path: str | os.PathLike, source: str | None = None, *, what: str = "TOML file") -> dict:
    """Read and parse a TOML file, every failure a ScenarioError naming the file.

    Parameters
    ----------
    path : str or os.PathLike
        The file.
    source : str, optional
        The name the messages use (default: ``path`` as given).
    what : str
        What the file should be, for the message about a folder, e.g.
        ``"scenario file"``: ``SOURCE: is a directory, not a scenario file``.

    Returns
    -------
    dict
        The document's table.

    Raises
    ------
    ScenarioError
        When the file does not exist, is a directory, cannot be read, is not
        UTF-8 or is not valid TOML.
    """
    p = Path(path)
    source = str(path) if source is None else source
    if not p.exists():
        raise ScenarioError(source, "", "does not exist")
    if p.is_dir():
        raise ScenarioError(source, "", f"is a directory, not a {what}")
    try:
        text = p.read_bytes().decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ScenarioError(source, "", f"is not UTF-8 text (byte {exc.start})") from None
    except OSError as exc:
        raise ScenarioError(source, "", f"cannot be read: {exc.strerror or exc}") from None
    return parse_toml(text, source)


def temporary_name(target: str | os.PathLike) -> Path:
    """A fresh hidden name beside ``target`` for a file to be moved onto it.

    Unique per process and call (the process id and 64 random bits), so
    concurrent writers of one target never collide.
    """
    target = Path(target)
    return target.with_name(f".{target.name}.{os.getpid()}.{secrets.token_hex(8)}.tmp")


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (see the module docstring).

    The parent folder must exist.  On any failure, the temporary file is
    removed and the target is left as it was.

    Returns
    -------
    pathlib.Path
        The written file.
    """
    target = Path(path)
    tmp = temporary_name(target)
    try:
        # "x": a new file whose mode follows the umask (mkstemp's 0600 would survive the rename)
        with open(tmp, "xb") as fh:
            fh.write(data)
        os.replace(tmp, target)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return target


def atomic_write_text(path: str | os.PathLike, text: str, *, encoding: str = "utf-8") -> Path:
    """Write ``text`` to ``path`` atomically, encoded (UTF-8 by default), with ``\\n`` line ends."""
    return atomic_write_bytes(path, text.encode(encoding))


def cache_home() -> Path:
    """The folder of odin-cosim's caches: ``$XDG_CACHE_HOME/odin-cosim``.

    ``~/.cache/odin-cosim`` when ``XDG_CACHE_HOME`` is unset or not absolute
    (the XDG base directory rule).  The FMU of an installed package, the
    compiled NMPC solvers (``nmpc/``) and the compressed plotly.js
    (``plotly/``) live here; ``$ODIN_COSIM_CACHE`` moves the last two.
    """
    cache = os.environ.get("XDG_CACHE_HOME", "")
    base = Path(cache) if cache and Path(cache).is_absolute() else Path.home() / ".cache"
    return base / "odin-cosim"


LOCK_NAME = "locks"
"""The folder under :func:`cache_home` that holds one lock file per output folder in use."""


_LOCAL = threading.local()
"""Per thread: ``held``, the folders this thread holds (a lock is taken once per thread and folder)."""


class FolderInUse(InputError):
    """Another process is writing into the output folder (exit 2 from the CLI)."""


@contextlib.contextmanager
def folder_lock(folder: str | os.PathLike, *, wait: bool, option: str = "--out"):
    """Hold the output folder ``folder`` for one writer (created when missing).

    Parameters
    ----------
    folder : path-like
        The output folder.  Its lock is a file in ``cache_home()/locks/``
        named by a hash of the folder's absolute path, so that nothing but the
        results lands in the folder.
    wait : bool
        Wait for another writer to finish (the later one wins, with a whole and
        consistent set of files), or refuse at once.
    option : str
        The option the folder came from, for the message.

    Raises
    ------
    FolderInUse
        With ``wait=False``, when another process holds the folder.
    """
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    key = str(folder.resolve())
    held = _LOCAL.__dict__.setdefault("held", set())
    if key in held:  # this thread holds it already (the command around a library write)
        yield folder
        return
    locks = cache_home() / LOCK_NAME
    locks.mkdir(parents=True, exist_ok=True)
    name = hashlib.sha256(key.encode()).hexdigest()[:32] + ".lock"
    with open(locks / name, "a+") as handle:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | (0 if wait else fcntl.LOCK_NB))
        except BlockingIOError:
            raise FolderInUse(
                f"{option} {str(folder)!r} is in use by another odin-cosim run; wait for it or choose another folder"
            ) from None
        held.add(key)
        try:
            yield folder
        finally:
            held.discard(key)
            fcntl.flock(handle, fcntl.LOCK_UN)


def file_sha256(path: str | os.PathLike) -> str:
    """The SHA-256 of a file's bytes, in hex (read in 1 MiB blocks)."""
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


_SHIPPED: dict[str, Path] = {}
"""The user's files this process was sent (a Dask worker of a remote scheduler): the client's path to the local copy."""


def register_shipped_file(original: str | os.PathLike, local: str | os.PathLike) -> None:
    """Note that the file the client knows as ``original`` (absolute) is at ``local`` in this process.

    A Dask worker that shares no file system with the client gets the user's
    controller files as bytes (:class:`odin_cosim.verify.campaign.executor.UserFilesPlugin`);
    :func:`local_copy` then answers with the copy.
    """
    _SHIPPED[str(Path(original))] = Path(local)


def local_copy(path: str | os.PathLike) -> Path:
    """Where the file ``path`` (as a scenario names it) is in this process: a shipped copy, else ``path`` itself."""
    return _SHIPPED.get(str(Path(path)), Path(path))
