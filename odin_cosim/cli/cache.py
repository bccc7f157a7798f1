"""``odin-cosim cache info | prune``: what the caches of compiled code hold, and making room.

``info`` prints where the caches are and, per kind (:mod:`odin_cosim.caches`),
how many items and how many MB.  ``prune`` removes what has not been used for
``--older-than`` days (default 30 when ``--max-size`` is not given either), then
the least recently used items until ``--max-size`` MB are left; ``--dry-run``
lists what would go.  Everything removed is rebuilt when next needed (a run
then compiles its solver again).  Bad limits exit 2 before anything is removed.
"""

from __future__ import annotations

import argparse
import math

from odin_cosim.errors import InputError

__all__ = ["add_cache_parser", "cache_command", "DEFAULT_OLDER_THAN_DAYS"]

DEFAULT_OLDER_THAN_DAYS = 30.0
"""What ``prune`` removes without a limit of its own: items unused for this many days."""
_MB = 1024 * 1024


def add_cache_parser(sub) -> None:
    """The ``cache`` subcommand and its ``info`` and ``prune`` subcommands."""
    cache = sub.add_parser("cache", help="show or prune the caches of compiled solvers and FMU libraries")
    cache_sub = cache.add_subparsers(dest="cache_command", required=True)
    cache_sub.add_parser("info", help="where the caches are and what they hold")
    prune = cache_sub.add_parser("prune", help="remove what was not used lately (it is rebuilt when needed)")
    prune.add_argument("--older-than", type=float, default=None, metavar="DAYS",
                       help=f"remove items unused for this many days (default {DEFAULT_OLDER_THAN_DAYS:g} "
                            "when --max-size is not given)")
    prune.add_argument("--max-size", type=float, default=None, metavar="MB",
                       help="then remove the least recently used items until at most this many MB are left")
    prune.add_argument("--dry-run", action="store_true", help="list what would be removed, remove nothing")


def _mb(size: int) -> str:
    return f"{size / _MB:.1f} MB"


def _limit(value: float | None, option: str) -> float | None:
    if value is not None and not (math.isfinite(value) and value >= 0):
        raise InputError(f"{option} {value:g}: must be a finite number >= 0")
    return value


def cache_command(args: argparse.Namespace) -> int:
    """Print the caches' contents, or prune them and print what went."""
    from odin_cosim import caches

    if args.cache_command == "info":
        found = caches.summary()
        print(f"solver cache: {found.solver_root}")
        print(f"cache home:   {found.home}")
        for kind, (count, size) in found.kinds.items():
            print(f"  {kind:15s} {count:6d} items  {_mb(size):>10s}")
        print(f"  {'total':15s} {sum(c for c, _ in found.kinds.values()):6d} items  {_mb(found.total_bytes):>10s}")
        return 0
    older = _limit(args.older_than, "--older-than")
    size = _limit(args.max_size, "--max-size")
    if older is None and size is None:
        older = DEFAULT_OLDER_THAN_DAYS
    result = caches.prune(older_than_days=older, max_bytes=None if size is None else int(size * _MB),
                          dry_run=args.dry_run)
    verb = "would remove" if args.dry_run else "removed"
    for item in result.removed:
        print(f"{verb} {item.path} ({item.kind}, {_mb(item.size)})")
    for item in result.skipped:
        print(f"kept {item.path}: in use (its lock is held)")
    print(f"{verb} {len(result.removed)} items, {_mb(result.removed_bytes)}; {_mb(result.kept_bytes)} left")
    return 0
