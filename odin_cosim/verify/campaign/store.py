"""The campaign's results store: one SQLite row per (configuration, scenario index).

Rows are written by the client as they arrive, in WAL mode with ``synchronous
= FULL``.  By default each row is its own transaction; a campaign's store
(:data:`CAMPAIGN_COMMIT_ROWS`, :data:`CAMPAIGN_COMMIT_S`) commits at least every
so many rows or seconds, and always on :meth:`RunStore.flush` and
:meth:`RunStore.close` (which the campaign calls however it ends: done, Ctrl-C,
an exception).  A campaign killed at any moment (SIGKILL included) keeps every
committed row, and ``--resume`` skips them; the rows since the last commit are
run again (a run is a pure function of its campaign and index).  The
``runs`` table holds the columns of docs/file-formats.md ("Campaigns") and a few more;
``meta`` holds the campaign's fingerprint so a resume of a different campaign
into the same file is refused.  A campaign with ``[requirements.stl]`` formulas
also has the table ``stl`` (:data:`STL_COLUMNS`): one row per (run, formula)
with its robustness, committed in the same transaction as its run.  The table
is made when a campaign with formulas opens the file, so a campaign without
formulas writes the file it always did.
"""

from __future__ import annotations

import json
import sqlite3
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from odin_cosim.cosim.metric_definitions import METRICS, STORED_KEYS
from odin_cosim.errors import InputError

__all__ = ["COLUMNS", "WALL_CLOCK_COLUMNS", "STL_TABLE", "STL_COLUMNS", "RunStore", "DoneRuns", "read_done",
           "CAMPAIGN_COMMIT_ROWS", "CAMPAIGN_COMMIT_S", "READ_BATCH", "connect_existing", "stream_rows"]

CAMPAIGN_COMMIT_ROWS = 500
"""A campaign's store commits at least every this many rows (:class:`RunStore` ``commit_rows``)."""
CAMPAIGN_COMMIT_S = 0.2
"""... and at least every this many seconds (checked as rows arrive: a row that comes later than this after the
last commit is committed at once, so rows slower than 5 per second are each their own transaction, as
before; faster ones share one, up to :data:`CAMPAIGN_COMMIT_ROWS`)."""
READ_BATCH = 500
"""Rows a streaming read (:func:`stream_rows`) fetches at a time."""

_COLUMN_ORDER = (
    "config", "idx", "status", "scenario_toml", "min_clearance_m", "collisions", "safety_violations",
    "final_error_m", "goal_reached", "solver_failures", "solve_ms_median", "solve_ms_max", "wall_s", "worker",
    "error", "vehicle", "n_obstacles", "tracking_rmse_m", "time_to_goal_s", "simulated_s", "control_updates",
    "loop_s", "overhead_ms", "min_hull_clearance_m", "nav_error_rms_m", "nav_error_max_m", "obstacles_seen",
    "faults_applied",
)  # fmt: skip
"""The order of the ``runs`` table's columns."""

_TASK_COLUMNS = {
    "config": "TEXT NOT NULL",
    "idx": "INTEGER NOT NULL",
    "status": "TEXT NOT NULL CHECK (status IN ('ok', 'failed'))",
    "scenario_toml": "TEXT NOT NULL",
    "wall_s": "REAL",
    "worker": "TEXT",
    "error": "TEXT",
    "vehicle": "TEXT",
    "n_obstacles": "INTEGER",
    "loop_s": "REAL",
    "overhead_ms": "REAL",
}
"""The columns that describe the task, not a metric of its run, and their SQL types.

``wall_s`` here is the whole task's wall time on the worker (scenario parsing and
controller construction included), not the run's ``metrics.json`` ``wall_s``.
"""


def _columns() -> tuple[tuple[str, str], ...]:
    if set(_TASK_COLUMNS) & set(STORED_KEYS) or set(_COLUMN_ORDER) != set(_TASK_COLUMNS) | set(STORED_KEYS):
        raise RuntimeError("the runs table's column order must name every task column and stored metric once")
    return tuple((name, _TASK_COLUMNS[name] if name in _TASK_COLUMNS else METRICS[name].column) for name in _COLUMN_ORDER)


COLUMNS: tuple[tuple[str, str], ...] = _columns()
"""Columns of the ``runs`` table and their SQL types; the first 15 are the contract of docs/file-formats.md.

The metric columns take their SQL types from :mod:`odin_cosim.cosim.metric_definitions`.

``min_clearance_m`` is NULL for a field without obstacles; ``collisions`` and
``safety_violations`` count communication steps with hull clearance < 0 and
< ``requirements.min_clearance_m``; ``loop_s`` is the closed loop's wall time
(the controller's solves, its warm-up solve before t = 0 included, and the
plant steps) and ``overhead_ms`` the rest of the task (scenario parsing,
controller construction, reference path, trajectory and metrics) on the worker.
"""

WALL_CLOCK_COLUMNS = ("solve_ms_median", "solve_ms_max", "wall_s", "worker", "loop_s", "overhead_ms")
"""Columns that depend on the machine and the moment, not on the scenario (left out when tables are compared)."""

_NAMES = tuple(n for n, _ in COLUMNS)

STL_TABLE = "stl"
"""The table of the STL formulas' results."""
STL_COLUMNS: tuple[tuple[str, str], ...] = (
    ("config", "TEXT NOT NULL"),
    ("idx", "INTEGER NOT NULL"),
    ("name", "TEXT NOT NULL"),
    ("robustness", "REAL"),
    ("holds", "INTEGER NOT NULL"),
    ("decided_at_s", "REAL"),
)
"""Columns of the ``stl`` table: the run, the formula's name, its robustness at t = 0 (NULL when
infinite), whether it holds and when it is decided (s)."""


class DoneRuns:
    """The stored ``(config, idx)`` pairs of a campaign, one bit per index and configuration.

    A million-field campaign's pairs take 125 kB per configuration here, not a set
    of tuples; ``(config, idx) in done`` is what the task generator asks.
    """

    def __init__(self) -> None:
        self._bits: dict[str, bytearray] = {}
        self._count = 0

    def add_many(self, config: str, indices) -> None:
        """Mark ``(config, i)`` stored for every ``i`` of ``indices`` (integers >= 0)."""
        idx = np.asarray(indices, dtype=np.int64).ravel()
        if not idx.size:
            return
        old = np.unpackbits(np.frombuffer(self._bits.get(config, b""), dtype=np.uint8), bitorder="little")
        flags = np.zeros(max(int(idx.max()) + 1, old.size), dtype=np.uint8)
        flags[: old.size] = old
        flags[idx] = 1
        self._count += int(flags.sum()) - int(old.sum())
        self._bits[config] = bytearray(np.packbits(flags, bitorder="little").tobytes())

    def add(self, config: str, idx: int) -> None:
        """Mark ``(config, idx)`` stored."""
        bits = self._bits.setdefault(config, bytearray())
        byte, bit = divmod(int(idx), 8)
        if byte >= len(bits):
            bits.extend(bytes(max(byte + 1 - len(bits), len(bits))))  # grow geometrically
        if not bits[byte] >> bit & 1:
            bits[byte] |= 1 << bit
            self._count += 1

    def __contains__(self, pair) -> bool:
        config, idx = pair
        bits = self._bits.get(config)
        if bits is None or idx < 0:
            return False
        byte, bit = divmod(int(idx), 8)
        return byte < len(bits) and bool(bits[byte] >> bit & 1)

    def __len__(self) -> int:
        return self._count

    def __bool__(self) -> bool:
        return self._count > 0

    def mask(self, config: str, indices) -> np.ndarray:
        """Whether each ``(config, i)`` of ``indices`` (integers >= 0) is stored, as a boolean array."""
        idx = np.asarray(indices, dtype=np.int64).ravel()
        bits = self._bits.get(config)
        if bits is None or not idx.size:
            return np.zeros(idx.size, dtype=bool)
        flags = np.unpackbits(np.frombuffer(bytes(bits), dtype=np.uint8), bitorder="little").astype(bool)
        inside = (idx >= 0) & (idx < flags.size)
        out = np.zeros(idx.size, dtype=bool)
        out[inside] = flags[idx[inside]]
        return out

    def count(self, configs, runs: int) -> int:
        """Stored pairs of ``configs`` with ``idx < runs``."""
        full, rest = divmod(int(runs), 8)
        total = 0
        for config in configs:
            bits = self._bits.get(config, b"")
            total += int.from_bytes(bits[:full], "little").bit_count()
            if rest and full < len(bits):
                total += (bits[full] & ((1 << rest) - 1)).bit_count()
        return total


def read_done(db: sqlite3.Connection) -> DoneRuns:
    """The stored ``(config, idx)`` pairs of the ``runs`` table of ``db`` (SQLite reads them from the
    (config, idx) index, not the rows)."""
    done = DoneRuns()
    for (config,) in db.execute("SELECT DISTINCT config FROM runs").fetchall():
        # one text of the indices per configuration, parsed by numpy: 2M pairs in about a second,
        # where a Python tuple per row takes 6 s
        text = db.execute("SELECT group_concat(idx) FROM runs WHERE config = ?", (config,)).fetchone()[0]
        done.add_many(config, np.fromstring(text, sep=",", dtype=np.int64) if text else [])
    return done


class RunStore:
    """The SQLite file of a campaign.

    Parameters
    ----------
    path : path-like
        The database file (created with its folder when missing).
    commit_rows : int
        Commit at least every this many added rows (1: each row is its own transaction).
    commit_s : float
        ... and when this many seconds have passed since the last commit (0: at once).
    """

    def __init__(self, path, *, commit_rows: int = 1, commit_s: float = 0.0) -> None:
        if isinstance(commit_rows, bool) or not isinstance(commit_rows, int) or commit_rows < 1:
            raise ValueError(f"commit_rows={commit_rows!r} must be an integer >= 1")
        if not commit_s >= 0:
            raise ValueError(f"commit_s={commit_s!r} must be >= 0")
        self.commit_rows = commit_rows
        self.commit_s = float(commit_s)
        self._pending = 0
        self._last_commit = float("-inf")
        self._open = False
        self._stl_ready = False
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        try:
            self._db = sqlite3.connect(self.path, isolation_level=None, timeout=30.0)
        except sqlite3.Error as exc:
            raise InputError(f"{self.path}: cannot open the campaign database: {exc}") from None
        self._db.execute("PRAGMA journal_mode=WAL")
        self._db.execute("PRAGMA synchronous=FULL")
        columns = ",\n  ".join(f"{n} {t}" for n, t in COLUMNS)
        self._db.execute(f"CREATE TABLE IF NOT EXISTS runs (\n  {columns},\n  UNIQUE (config, idx)\n)")
        self._db.execute("CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL)")
        have = {row[1] for row in self._db.execute("PRAGMA table_info(runs)")}
        missing = [n for n, _ in COLUMNS if n not in have]
        if missing:
            self._db.close()
            why = (": its min_clearance_m is the hull sphere's alone, not the whole vehicle's"
                   if missing[0] == "min_hull_clearance_m" else "")
            raise InputError(
                f"{self.path}: written by an earlier odin-cosim (no column {missing[0]}{why}); run the campaign "
                "into a new --out or --db"
            )

    # ------------------------------------------------------------ meta
    def meta(self, key: str):
        """A stored meta value (JSON-decoded) or None."""
        row = self._db.execute("SELECT value FROM meta WHERE key = ?", (key,)).fetchone()
        return None if row is None else json.loads(row[0])

    def set_meta(self, key: str, value) -> None:
        """Store a meta value (JSON-encoded)."""
        self._db.execute("INSERT OR REPLACE INTO meta (key, value) VALUES (?, ?)", (key, json.dumps(value)))

    # ------------------------------------------------------------ rows
    def done(self) -> set[tuple[str, int]]:
        """The stored ``(config, idx)`` pairs (:func:`read_done` keeps a campaign's million of them in bits)."""
        return {(c, int(i)) for c, i in self._db.execute("SELECT config, idx FROM runs")}

    def count(self) -> int:
        """Number of stored rows."""
        return int(self._db.execute("SELECT COUNT(*) FROM runs").fetchone()[0])

    def add(self, row: dict) -> bool:
        """Insert one run (and its ``stl`` results, if any); False when ``(config, idx)`` was stored already.

        The run and its ``stl`` rows go in together or not at all (a savepoint); the transaction is
        committed when ``commit_rows`` rows are pending or ``commit_s`` seconds have passed since the
        last commit (with the defaults: at once).
        """
        stl = row.get("stl") or {}
        unknown = set(row) - set(_NAMES) - {"stl"}
        if unknown:
            raise ValueError(f"row has unknown columns {sorted(unknown)}")
        names = [n for n in _NAMES if n in row]
        values = [_sql(row[n]) for n in names]
        insert = (f"INSERT INTO runs ({', '.join(names)}) VALUES ({', '.join('?' * len(names))}) "
                  "ON CONFLICT (config, idx) DO NOTHING")
        if stl:
            self.ensure_stl_table()
        if not self._open:
            self._db.execute("BEGIN IMMEDIATE")
            self._open = True
        self._db.execute("SAVEPOINT run")
        try:
            added = self._db.execute(insert, values).rowcount == 1
            if added and stl:
                self._db.executemany(
                    f"INSERT INTO {STL_TABLE} VALUES (?, ?, ?, ?, ?, ?) ON CONFLICT (config, idx, name) DO NOTHING",
                    [(row["config"], row["idx"], name, _sql(e.get("robustness")), int(bool(e.get("holds"))),
                      _sql(e.get("decided_at_s"))) for name, e in stl.items()],
                )
            self._db.execute("RELEASE run")
        except BaseException:
            self._db.execute("ROLLBACK TO run")
            self._db.execute("RELEASE run")
            raise
        self._pending += added
        if self._pending >= self.commit_rows or time.monotonic() - self._last_commit >= self.commit_s:
            self.flush()
        return added

    def flush(self) -> None:
        """Commit the rows added since the last commit (nothing to do when there are none)."""
        if self._open:
            self._db.execute("COMMIT")
            self._open = False
            self._pending = 0
            self._last_commit = time.monotonic()

    def ensure_stl_table(self) -> None:
        """Make the ``stl`` table (a campaign with STL formulas makes it when it opens the file)."""
        if self._stl_ready:
            return
        columns = ", ".join(f"{n} {t}" for n, t in STL_COLUMNS)
        self._db.execute(f"CREATE TABLE IF NOT EXISTS {STL_TABLE} ({columns}, UNIQUE (config, idx, name))")
        self._stl_ready = True

    def has_stl(self) -> bool:
        """Whether the file has the ``stl`` table."""
        found = self._db.execute("SELECT 1 FROM sqlite_master WHERE type='table' AND name=?", (STL_TABLE,))
        return found.fetchone() is not None

    def _stl_results(self) -> dict[tuple[str, int], dict]:
        if not self.has_stl():
            return {}
        out: dict[tuple[str, int], dict] = {}
        query = f"SELECT config, idx, name, robustness, holds, decided_at_s FROM {STL_TABLE} ORDER BY rowid"
        for config, idx, name, robustness, holds, decided in self._db.execute(query):
            out.setdefault((config, int(idx)), {})[name] = {
                "robustness": robustness, "holds": bool(holds), "decided_at_s": decided,
            }
        return out

    def rows(self, *, runs: int | None = None, configs=None) -> list[dict]:
        """Stored rows ordered by (config, idx), optionally limited to ``idx < runs`` and some configs.

        A run with STL results has ``stl``: ``{name: {robustness, holds, decided_at_s}}``.
        """
        query = f"SELECT {', '.join(_NAMES)} FROM runs"
        args: list = []
        where = []
        if runs is not None:
            where.append("idx < ?")
            args.append(int(runs))
        if configs is not None:
            configs = list(configs)
            where.append(f"config IN ({', '.join('?' * len(configs))})")
            args.extend(configs)
        if where:
            query += " WHERE " + " AND ".join(where)
        query += " ORDER BY config, idx"
        rows = [dict(zip(_NAMES, r)) for r in self._db.execute(query, args)]
        stl = self._stl_results()
        for row in rows if stl else ():
            found = stl.get((row["config"], row["idx"]))
            if found:
                row["stl"] = found
        return rows

    @property
    def connection(self) -> sqlite3.Connection:
        """The open connection (for the streaming reads of :mod:`odin_cosim.verify.campaign.columns`)."""
        return self._db

    def close(self) -> None:
        """Commit what is pending and close the connection (idempotent)."""
        if self._db is not None:
            try:
                self.flush()
            finally:
                self._db.close()
                self._db = None

    def __enter__(self) -> "RunStore":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def connect_existing(path) -> sqlite3.Connection:
    """A connection to the existing store at ``path`` for reading (never creates the file).

    Raises
    ------
    InputError
        When the file cannot be opened.
    """
    try:
        return sqlite3.connect(f"{Path(path).resolve().as_uri()}?mode=rw", uri=True, timeout=30.0)
    except sqlite3.Error as exc:
        raise InputError(f"{path}: cannot open the campaign database: {exc}") from None


def _has_table(db: sqlite3.Connection, name: str) -> bool:
    return db.execute("SELECT 1 FROM sqlite_master WHERE type='table' AND name=?", (name,)).fetchone() is not None


def stream_rows(db: sqlite3.Connection, config: str, *, runs: int | None = None, indices=None,
                batch: int = READ_BATCH) -> Iterator[dict]:
    """The stored rows of ``config`` in ``idx`` order, read ``batch`` at a time, as :meth:`RunStore.rows` gives them.

    Parameters
    ----------
    db : sqlite3.Connection
    config : str
    runs : int, optional
        Only ``idx < runs``.
    indices : sequence of int, optional
        Only these indices (ascending; the missing ones are skipped).
    batch : int
        Rows held at a time (each with its ``stl`` results).
    """
    select = f"SELECT {', '.join(_NAMES)} FROM runs WHERE config = ?"
    stl = _has_table(db, STL_TABLE)
    if indices is None:
        cursor = db.execute(select + (" AND idx < ?" if runs is not None else "") + " ORDER BY idx",
                            (config, int(runs)) if runs is not None else (config,))
        chunks = iter(lambda: cursor.fetchmany(batch), [])
    else:
        indices = [int(i) for i in indices if runs is None or i < runs]

        def chunks_of_indices():
            for start in range(0, len(indices), batch):
                part = indices[start:start + batch]
                yield db.execute(f"{select} AND idx IN ({', '.join('?' * len(part))}) ORDER BY idx",
                                 (config, *part)).fetchall()

        chunks = chunks_of_indices()
    for chunk in chunks:
        rows = [dict(zip(_NAMES, r)) for r in chunk]
        if stl and rows:
            _attach_stl(db, config, rows, listed=indices is not None)
        yield from rows


def _attach_stl(db: sqlite3.Connection, config: str, rows: list[dict], *, listed: bool) -> None:
    """Give each of ``rows`` (one configuration's, ascending idx) its ``stl`` results, in the order they were stored.

    ``listed``: the rows are scattered indices (asked for by name), not a run of consecutive stored ones.
    """
    by_idx = {r["idx"]: r for r in rows}
    found: dict[int, dict] = {}
    select = f"SELECT idx, name, robustness, holds, decided_at_s FROM {STL_TABLE} WHERE config = ? AND "
    if listed:
        query, args = select + f"idx IN ({', '.join('?' * len(rows))}) ORDER BY idx, rowid", (config, *by_idx)
    else:
        query, args = select + "idx BETWEEN ? AND ? ORDER BY idx, rowid", (config, rows[0]["idx"], rows[-1]["idx"])
    for idx, name, robustness, holds, decided in db.execute(query, args):
        if idx in by_idx:
            found.setdefault(idx, {})[name] = {"robustness": robustness, "holds": bool(holds), "decided_at_s": decided}
    for idx, results in found.items():
        by_idx[idx]["stl"] = results


def _sql(value):
    if isinstance(value, bool):
        return int(value)
    if hasattr(value, "item"):  # numpy scalars
        return value.item()
    if isinstance(value, float) and value != value:  # NaN: unknown
        return None
    return value
