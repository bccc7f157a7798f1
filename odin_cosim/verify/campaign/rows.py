"""A campaign's stored rows and failing runs as sequences read from the store on demand.

:class:`StoredRows` and :class:`FailingRuns` know which ``(config, idx)`` pairs they hold (from the
store's columns, :mod:`odin_cosim.verify.campaign.columns`) and read the rows themselves only when
asked: iterating streams them a batch at a time (:func:`~odin_cosim.verify.campaign.store.stream_rows`),
an index or a slice reads just those.  A finished million-field campaign's rows (gigabytes, each
with its scenario's text) are thus never all in memory.  Each read opens the store file anew, so
the sequences outlive the campaign's own connection.
"""

from __future__ import annotations

import bisect
import os
from collections.abc import Iterator, Sequence
from pathlib import Path

import numpy as np

from odin_cosim.verify.campaign.columns import INVALID_PREFIX, RunColumns
from odin_cosim.verify.campaign.store import connect_existing, stream_rows

__all__ = ["StoredRows", "FailingRuns", "failing_entry", "failing_file"]


def failing_file(folder: Path, row: dict) -> str:
    """The scenario file of a failing run in ``folder``: ``CONFIG-IDX.toml`` (``str(folder / name)``)."""
    return os.path.join(folder, f"{row['config']}-{row['idx']:05d}.toml")


def failing_entry(row: dict, folder: Path) -> dict | None:
    """``row`` with ``why`` (its failure kinds, ``["failed"]`` or ``["invalid scenario"]``) and ``file``
    (:func:`failing_file`), or None when the run does not fail."""
    from odin_cosim.verify.campaign.columns import outcome_flags

    if row["status"] != "ok":
        why = ["invalid scenario"] if (row.get("error") or "").startswith(INVALID_PREFIX) else ["failed"]
    else:
        why = [k for k, v in outcome_flags(row).items() if v]
        if not why:
            return None
    return {**row, "why": why, "file": failing_file(folder, row)}


class _PairRows(Sequence):
    """Rows of some ``(config, idx)`` pairs, in (config, idx) order, read on demand from the store at ``db``."""

    def __init__(self, db: Path, pairs: dict[str, np.ndarray]) -> None:
        self.db = Path(db).resolve()  # read later, perhaps from another working folder
        self._configs = sorted(c for c, idx in pairs.items() if len(idx))  # SQLite's order of the names
        self._idx = {c: np.asarray(pairs[c], dtype=np.int64) for c in self._configs}
        self._starts = list(np.cumsum([0] + [self._idx[c].size for c in self._configs]))

    def __len__(self) -> int:
        return int(self._starts[-1])

    def count(self, config: str) -> int:
        """How many of them are ``config``'s."""
        idx = self._idx.get(config)
        return 0 if idx is None else int(idx.size)

    def indices(self, config: str) -> np.ndarray:
        """``config``'s indices, ascending."""
        return self._idx.get(config, np.zeros(0, dtype=np.int64))

    def _entry(self, row: dict) -> dict:
        return row

    def _read(self, config: str, indices) -> Iterator[dict]:
        db = connect_existing(self.db)
        try:
            for row in stream_rows(db, config, indices=indices):
                entry = self._entry(row)
                if entry is not None:
                    yield entry
        finally:
            db.close()

    def __iter__(self) -> Iterator[dict]:
        for config in self._configs:
            yield from self._read(config, self._idx[config].tolist())

    def head(self, config: str, n: int) -> list[dict]:
        """The first ``n`` of ``config``'s (ascending idx)."""
        return list(self._read(config, self.indices(config)[: max(int(n), 0)].tolist()))

    def __getitem__(self, item):
        if isinstance(item, slice):
            return [self[i] for i in range(*item.indices(len(self)))]
        i = int(item) + (len(self) if int(item) < 0 else 0)
        if not 0 <= i < len(self):
            raise IndexError(f"row {item} of {len(self)}")
        j = bisect.bisect_right(self._starts, i) - 1
        config = self._configs[j]
        return next(self._read(config, [int(self._idx[config][i - self._starts[j]])]))

    def __repr__(self) -> str:
        return f"{type(self).__name__}({len(self)} rows of {self.db})"


class StoredRows(_PairRows):
    """Every stored row of a campaign's configurations and scenarios, ordered by (config, idx), read on demand.

    A sequence (``len``, iteration, indexing, slicing) of the dicts :meth:`RunStore.rows` gives: a run with
    STL results has ``stl``.
    """

    @classmethod
    def of(cls, db: Path, columns: RunColumns) -> "StoredRows":
        """The rows of every run in ``columns``."""
        return cls(db, {c: col.idx for c, col in columns.configs.items()})


class FailingRuns(_PairRows):
    """The rows of the runs that failed or fail a requirement, ordered by (config, idx), read on demand.

    Each has ``why`` and ``file`` (:func:`failing_entry`); their files are written into ``folder``.
    """

    def __init__(self, db: Path, pairs: dict[str, np.ndarray], folder: Path, firsts: dict[str, list[int]] | None = None) -> None:
        super().__init__(db, pairs)
        self.folder = Path(folder)
        self._firsts = firsts or {}

    @classmethod
    def of(cls, db: Path, columns: RunColumns, folder: Path) -> "FailingRuns":
        """The failing runs of ``columns`` (:meth:`ConfigColumns.failing`)."""
        pairs = {c: col.idx[col.failing()] for c, col in columns.configs.items()}
        firsts = {c: col.first_of_each_kind() for c, col in columns.configs.items()}
        return cls(db, pairs, folder, firsts)

    def _entry(self, row: dict) -> dict | None:
        return failing_entry(row, self.folder)

    def representatives(self, extra=()) -> list[dict]:
        """The first failing run of each kind of each configuration, and the runs ``extra`` (``(config, idx)``
        pairs, the failing ones of them), in (config, idx) order: all a JUnit report names."""
        wanted = {c: set(v) for c, v in self._firsts.items()}
        for config, idx in extra:
            wanted.setdefault(config, set()).add(int(idx))
        out = []
        for config in self._configs:
            mine = self._idx[config]
            ask = sorted(i for i in wanted.get(config, ()) if _holds(mine, i))
            out.extend(self._read(config, ask))
        return out


def _holds(sorted_idx: np.ndarray, i: int) -> bool:
    pos = int(np.searchsorted(sorted_idx, i))
    return pos < sorted_idx.size and int(sorted_idx[pos]) == i
