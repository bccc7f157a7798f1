"""What odin-cosim keeps in its caches, and pruning them (``odin-cosim cache info | prune``).

Everything in these caches is rebuilt on demand, so any of it may go:

=============================  ===============================================================  =================
folder                         what                                                             one prunable item
=============================  ===============================================================  =================
``SOLVERS/<name>-<key>``       a compiled solver or filter library (``lib.so``)                 the folder
``SOLVERS/objects``            compiled units shared by the libraries                           a ``.o`` file
``SOLVERS/problems``           the analysed problem of a shape (``.npz``)                       a file
``OTHERS/plotly``              plotly.js, compressed for the reports                            a file
``OTHERS/csv``                 the trajectory CSV writer                                        a file
``OTHERS/plant-loop``          the plant's stepping loop (:mod:`odin_cosim.fmu.plant`)          a file
``OTHERS/controller-kernels``  the controller's update in C (:mod:`odin_cosim.control.native`)  a file
``OTHERS/clearance``           the clearance metrics (:mod:`odin_cosim.cosim.metrics`)          a file
``OTHERS/period-loop``         the master's periods in C (:mod:`odin_cosim.cosim.period_loop`)  a file
``HOME/controller-fmu``        the controller FMU's compiled libraries per design               the folder
=============================  ===============================================================  =================

``SOLVERS`` is ``$ODIN_COSIM_CACHE`` or ``HOME/nmpc``, ``OTHERS`` is
``$ODIN_COSIM_CACHE`` or ``HOME``, and ``HOME`` is :func:`~odin_cosim.files.cache_home`
(``~/.cache/odin-cosim``).  Not touched:
``HOME/locks`` (the output folders in use), ``HOME/solver-objects`` (the units
``odin-cosim fmu build`` installs) and the plant FMU of an installed package.

An item's last use is the newest modification time of its files: a solver
library is touched each time a process loads it (a cache hit), an object file
each time a library is linked from it.  :func:`prune` removes the items unused
for longer than a given time and then, oldest first, as many as it takes to
bring the total under a given size; it skips a solver folder whose lock a build
or a load holds.  A process that has a library loaded keeps running on it.
"""

from __future__ import annotations

import fcntl
import math
import os
import shutil
import time
from dataclasses import dataclass
from pathlib import Path

from odin_cosim.files import cache_home

__all__ = ["CacheItem", "CacheSummary", "PruneResult", "SOLVER_CACHE_ENV", "solver_cache_root", "helper_cache_root",
           "mark_used", "cache_items", "summary", "prune"]

SOLVER_CACHE_ENV = "ODIN_COSIM_CACHE"
"""Environment variable that moves the solver cache (and the plotly and CSV caches inside it)."""
_LOCK = ".lock"


def solver_cache_root() -> Path:
    """The solver cache: ``$ODIN_COSIM_CACHE``, else ``~/.cache/odin-cosim/nmpc``."""
    env = os.environ.get(SOLVER_CACHE_ENV)
    return Path(env) if env else cache_home() / "nmpc"


def helper_cache_root() -> Path:
    """Where the small compiled helpers and plotly.js are kept (``OTHERS`` above): ``$ODIN_COSIM_CACHE``, else
    :func:`~odin_cosim.files.cache_home`."""
    env = os.environ.get(SOLVER_CACHE_ENV)
    return Path(env) if env else cache_home()


def mark_used(path: Path) -> None:
    """Mark the cache file ``path`` used now (its modification time, which :func:`prune` goes by); a read-only
    cache keeps its times."""
    try:
        os.utime(path)
    except OSError:
        pass


@dataclass(frozen=True)
class CacheItem:
    """One thing :func:`prune` may remove."""

    path: Path
    """The folder or file."""
    kind: str
    """``"solver"``, ``"objects"``, ``"problems"``, ``"plotly"``, ``"csv"``, ``"plant-loop"``,
    ``"controller-kernels"``, ``"clearance"``, ``"period-loop"`` or ``"controller-fmu"``."""
    size: int
    """Bytes on disk (every file under a folder)."""
    last_used: float
    """The newest modification time of its files (seconds since the epoch)."""


@dataclass(frozen=True)
class CacheSummary:
    """Where the caches are and what they hold, per kind."""

    solver_root: Path
    """The solver cache (:func:`solver_cache_root`)."""
    home: Path
    """:func:`~odin_cosim.files.cache_home`."""
    kinds: dict
    """Per kind: ``(items, bytes)``."""

    @property
    def total_bytes(self) -> int:
        """Bytes of every item."""
        return sum(size for _, size in self.kinds.values())


@dataclass(frozen=True)
class PruneResult:
    """What :func:`prune` removed (or, dry, would remove) and what it kept."""

    removed: tuple
    """The :class:`CacheItem` removed, oldest first."""
    skipped: tuple
    """Items in use (their lock held) that would have gone."""
    kept_bytes: int
    """Bytes of the items left."""

    @property
    def removed_bytes(self) -> int:
        """Bytes of the removed items."""
        return sum(item.size for item in self.removed)


def _scan(path: Path) -> tuple[int, float]:
    """(bytes, newest modification time) of a file, or of every file under a folder."""
    if path.is_file():
        stat = path.stat()
        return stat.st_size, stat.st_mtime
    size, newest = 0, path.stat().st_mtime
    for root, _, files in os.walk(path):
        for name in files:
            try:
                stat = (Path(root) / name).stat()
            except OSError:  # removed meanwhile
                continue
            size += stat.st_size
            if name != _LOCK:  # a lock file is opened by every load: its time says nothing of use
                newest = max(newest, stat.st_mtime)
    return size, newest


def _flat_folders() -> list[Path]:
    """The folders whose files are items one by one: the solver cache's units and problems, and the plotly.js,
    CSV-writer, plant-loop, controller-kernel, clearance and period-loop caches (:func:`helper_cache_root`)."""
    root = solver_cache_root()
    others = helper_cache_root()
    return [root / "objects", root / "problems", others / "plotly", others / "csv", others / "plant-loop",
            others / "controller-kernels", others / "clearance", others / "period-loop"]


def cache_items() -> list[CacheItem]:
    """Every prunable item of the caches (see the module's table), in no particular order."""
    items = []
    flat = _flat_folders()
    for folder in flat:
        if folder.is_dir():
            items.extend(CacheItem(entry, folder.name, *_scan(entry)) for entry in folder.iterdir()
                         if entry.is_file() and not entry.name.startswith("."))
    root = solver_cache_root()
    if root.is_dir():
        for child in root.iterdir():
            if child not in flat and child.is_dir() and ((child / _LOCK).exists() or (child / "manifest.json").is_file()):
                items.append(CacheItem(child, "solver", *_scan(child)))
    fmus = cache_home() / "controller-fmu"
    if fmus.is_dir():
        items.extend(CacheItem(entry, "controller-fmu", *_scan(entry)) for entry in fmus.iterdir() if entry.is_dir())
    return items


def summary() -> CacheSummary:
    """How many items and bytes of each kind the caches hold."""
    kinds: dict = {}
    for item in cache_items():
        count, size = kinds.get(item.kind, (0, 0))
        kinds[item.kind] = (count + 1, size + item.size)
    return CacheSummary(solver_cache_root(), cache_home(), dict(sorted(kinds.items())))


def _remove(item: CacheItem) -> bool:
    """Remove ``item``; False when a solver folder's lock is held (a build or a load is using it)."""
    if item.kind != "solver":
        if item.path.is_dir():
            shutil.rmtree(item.path, ignore_errors=True)
        else:
            item.path.unlink(missing_ok=True)
        return True
    try:
        lock = open(item.path / _LOCK, "a")
    except OSError:  # no lock file to take: nothing uses the folder through one
        shutil.rmtree(item.path, ignore_errors=True)
        return True
    with lock:
        try:
            fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            return False
        shutil.rmtree(item.path, ignore_errors=True)
    return True


def prune(*, older_than_days: float | None = None, max_bytes: int | None = None, dry_run: bool = False,
          now: float | None = None) -> PruneResult:
    """Remove the cache items unused for ``older_than_days``, then the oldest until ``max_bytes`` are left.

    Parameters
    ----------
    older_than_days : float, optional
        Remove every item last used longer ago than this.
    max_bytes : int, optional
        Then remove the least recently used items until the rest take at most this many bytes.
    dry_run : bool
        Remove nothing; say what would go.
    now : float, optional
        The time to judge ages from (default: now).

    Raises
    ------
    ValueError
        Neither limit given, or one that is negative or not finite.
    """
    if older_than_days is None and max_bytes is None:
        raise ValueError("give older_than_days, max_bytes or both")
    if older_than_days is not None and not (0.0 <= float(older_than_days) < float("inf")):
        raise ValueError(f"older_than_days={older_than_days!r} must be a finite number >= 0")
    if max_bytes is not None and (isinstance(max_bytes, bool) or not isinstance(max_bytes, int) or max_bytes < 0):
        raise ValueError(f"max_bytes={max_bytes!r} must be an integer >= 0")
    now = time.time() if now is None else float(now)
    items = sorted(cache_items(), key=lambda item: item.last_used)
    # the items to go are always the oldest: those past the age, then as many more as the size asks
    cutoff = -math.inf if older_than_days is None else now - float(older_than_days) * 86400.0
    split = next((k for k, item in enumerate(items) if item.last_used >= cutoff), len(items))
    if max_bytes is not None:
        total = sum(item.size for item in items[split:])
        while split < len(items) and total > max_bytes:
            total -= items[split].size
            split += 1
    doomed = items[:split]
    removed, skipped = [], []
    for item in doomed:
        if dry_run or _remove(item):
            removed.append(item)
        else:
            skipped.append(item)
    kept = sum(item.size for item in items) - sum(item.size for item in removed)
    return PruneResult(tuple(removed), tuple(skipped), kept)
