"""A campaign's stored runs as a few numeric columns: what its verdicts, figures and failing runs need.

The end of a campaign must not hold every stored row (a million-field campaign stores gigabytes,
each row with its scenario's text).  :func:`read_columns` reads the store once (a scan of the
``runs`` table and one of ``stl``) into numpy arrays of the columns that decide the outcome of each
run, about 40 bytes per run: a million fields x 2 configurations take about 80 MB.  The failure
kinds are those of :func:`outcome_flags`, computed in SQL with
the same meaning (a NULL count is 0, a NULL ``goal_reached`` a missed goal).
:func:`columns_from_rows` makes the same columns from rows held in memory.
"""

from __future__ import annotations

import sqlite3
from collections.abc import Iterable
from dataclasses import dataclass, field

import numpy as np

from odin_cosim.verify.campaign.executor import INVALID_SCENARIO
from odin_cosim.verify.campaign.store import STL_TABLE

__all__ = ["StlColumns", "ConfigColumns", "RunColumns", "outcome_flags", "read_columns", "columns_from_rows", "INVALID_PREFIX"]

INVALID_PREFIX = f"{INVALID_SCENARIO}:"
"""How the ``error`` of a run whose scenario failed validation begins."""
_FETCH = 20_000
"""Rows fetched from SQLite at a time."""


@dataclass(frozen=True)
class StlColumns:
    """One STL formula's results over a configuration's runs (aligned with :attr:`ConfigColumns.idx`)."""

    judged: np.ndarray
    """Whether the run has a result for the formula."""
    holds: np.ndarray
    """Whether it holds (False where not judged)."""
    robustness: np.ndarray
    """Its robustness (NaN: NULL, i.e. infinite, or not judged)."""


@dataclass(frozen=True)
class ConfigColumns:
    """One configuration's stored runs, ascending ``idx``; every array has one entry per run."""

    idx: np.ndarray
    """Scenario indices (int64)."""
    ok: np.ndarray
    """``status = 'ok'``."""
    invalid: np.ndarray
    """A failed run whose scenario failed validation (its error begins with :data:`INVALID_PREFIX`)."""
    collision: np.ndarray
    """``collisions > 0``."""
    violation: np.ndarray
    """``safety_violations > 0``."""
    goal_missed: np.ndarray
    """Not ``goal_reached``."""
    clearance: np.ndarray
    """``min_clearance_m`` (NaN: NULL, a field without obstacles)."""
    n_obstacles: np.ndarray
    """Obstacles in the field (int32, -1: NULL)."""
    overhead_ms: np.ndarray
    """``overhead_ms`` (NaN: NULL)."""
    worker: np.ndarray
    """The worker's position in :attr:`RunColumns.workers` (int32, -1: NULL)."""
    stl_violated: np.ndarray
    """Some STL result of the run (any formula's) does not hold."""
    stl: dict = field(default_factory=dict)
    """:class:`StlColumns` by formula name (the campaign's formulas)."""

    @property
    def stored(self) -> int:
        """Stored runs."""
        return int(self.idx.size)

    def failing(self) -> np.ndarray:
        """Whether each run fails: it failed, or completed with a failure kind of
        :func:`outcome_flags`."""
        return ~self.ok | self.collision | self.violation | self.goal_missed | self.stl_violated

    def first_of_each_kind(self) -> list[int]:
        """The first index of each failure kind (failed, invalid scenario, collision, violation, goal missed,
        each formula violated), ascending and without repeats."""
        failed, ok = ~self.ok, self.ok
        kinds = [failed & ~self.invalid, failed & self.invalid, ok & self.collision, ok & self.violation, ok & self.goal_missed]
        kinds += [s.judged & ~s.holds & self.ok for s in self.stl.values()]
        firsts = {int(self.idx[np.argmax(k)]) for k in kinds if k.any()}
        return sorted(firsts)

    @classmethod
    def empty(cls, formulas=()) -> "ConfigColumns":
        """A configuration with no stored run."""
        return _build(0, formulas)


@dataclass(frozen=True)
class RunColumns:
    """Every configuration's :class:`ConfigColumns`, and the workers' names."""

    configs: dict
    """:class:`ConfigColumns` by configuration name (each asked-for configuration, stored runs or not)."""
    workers: tuple = ()
    """The names :attr:`ConfigColumns.worker` points into."""

    def __getitem__(self, config: str) -> ConfigColumns:
        return self.configs[config]


def _build(n: int, formulas=()) -> ConfigColumns:
    falses = lambda: np.zeros(n, dtype=bool)  # noqa: E731 - a fresh array each
    return ConfigColumns(
        idx=np.zeros(n, dtype=np.int64), ok=falses(), invalid=falses(), collision=falses(), violation=falses(),
        goal_missed=falses(), clearance=np.full(n, np.nan), n_obstacles=np.full(n, -1, dtype=np.int32),
        overhead_ms=np.full(n, np.nan), worker=np.full(n, -1, dtype=np.int32), stl_violated=falses(),
        stl={name: StlColumns(falses(), falses(), np.full(n, np.nan)) for name in formulas},
    )


def _case(column: str, names: list[str]) -> tuple[str, list[str]]:
    """``CASE column WHEN ? THEN 0 ... ELSE -1 END`` and its arguments: a name's position in ``names``."""
    if not names:
        return "-1", []
    return f"CASE {column} " + " ".join(f"WHEN ? THEN {j}" for j in range(len(names))) + " ELSE -1 END", list(names)


def outcome_flags(row: dict) -> dict[str, bool]:
    """The failure kinds of one completed row (``stl.NAME`` for each STL formula it was judged by)."""
    flags = {
        "collision": (row.get("collisions") or 0) > 0,
        "violation": (row.get("safety_violations") or 0) > 0,
        "goal_missed": not bool(row.get("goal_reached")),
    }
    for name, entry in (row.get("stl") or {}).items():
        flags[f"stl.{name}"] = not entry.get("holds")
    return flags


def read_columns(db: sqlite3.Connection, configs, runs: int | None, formulas=()) -> RunColumns:
    """The columns of ``configs``'s stored runs with ``idx < runs`` (all when None), read from the store ``db``.

    One scan of ``runs`` (without its index: the file is read in order) and one of ``stl``; each
    configuration's arrays are allocated once, at their size (counted from the ``(config, idx)`` index).
    The reads are one transaction: a snapshot of the store.
    """
    opened = not db.in_transaction
    if opened:
        db.execute("BEGIN")
    try:
        return _read_columns(db, list(configs), runs, list(formulas))
    finally:
        if opened:
            db.execute("COMMIT")


def _read_columns(db: sqlite3.Connection, configs: list, runs: int | None, formulas: list) -> RunColumns:
    """:func:`read_columns` inside its transaction."""
    where = f"config IN ({', '.join('?' * len(configs))})" + (" AND idx < ?" if runs is not None else "")
    args = [*configs, *([int(runs)] if runs is not None else [])]
    sizes = dict(db.execute(f"SELECT config, COUNT(*) FROM runs WHERE {where} GROUP BY config", args).fetchall())
    out = {c: _build(int(sizes.get(c, 0)), formulas) for c in configs}
    case, case_args = _case("config", configs)
    query = (f"SELECT worker, {case}, idx, status = 'ok', substr(COALESCE(error, ''), 1, ?) = ?, "
             "COALESCE(collisions, 0) > 0, COALESCE(safety_violations, 0) > 0, NOT COALESCE(goal_reached, 0), "
             f"min_clearance_m, n_obstacles, overhead_ms FROM runs NOT INDEXED WHERE {where}")
    cursor = db.execute(query, [*case_args, len(INVALID_PREFIX), INVALID_PREFIX, *args])
    filled = dict.fromkeys(configs, 0)
    workers: dict[str, int] = {}
    for chunk in iter(lambda: cursor.fetchmany(_FETCH), []):
        codes = np.array([-1 if r[0] is None else workers.setdefault(r[0], len(workers)) for r in chunk], dtype=np.int32)
        values = np.array([r[1:] for r in chunk], dtype=float)
        for j, name in enumerate(configs):
            mine = values[:, 0] == j
            if not mine.any():
                continue
            c, at = out[name], filled[name]
            part = values[mine]
            span = slice(at, at + part.shape[0])
            c.idx[span] = part[:, 1]
            for k, array in enumerate((c.ok, c.invalid, c.collision, c.violation, c.goal_missed)):
                array[span] = part[:, 2 + k] != 0
            c.clearance[span] = part[:, 7]
            c.n_obstacles[span] = np.where(np.isnan(part[:, 8]), -1, np.nan_to_num(part[:, 8]))
            c.overhead_ms[span] = part[:, 9]
            c.worker[span] = codes[mine]
            filled[name] = at + part.shape[0]
    out = {name: _sorted(c) for name, c in out.items()}
    if _has_stl(db):
        _read_stl(db, out, configs, formulas, where, args)
    return RunColumns(out, tuple(workers))


def _sorted(c: ConfigColumns) -> ConfigColumns:
    """``c`` in ascending ``idx`` (the file's order is the order the runs completed)."""
    order = np.argsort(c.idx, kind="stable")
    if np.array_equal(order, np.arange(order.size)):
        return c
    arrays = {name: getattr(c, name)[order] for name in ("idx", "ok", "invalid", "collision", "violation", "goal_missed",
                                                          "clearance", "n_obstacles", "overhead_ms", "worker", "stl_violated")}
    stl = {name: StlColumns(s.judged[order], s.holds[order], s.robustness[order]) for name, s in c.stl.items()}
    return ConfigColumns(**arrays, stl=stl)


def _has_stl(db: sqlite3.Connection) -> bool:
    return db.execute("SELECT 1 FROM sqlite_master WHERE type='table' AND name=?", (STL_TABLE,)).fetchone() is not None


def _read_stl(db, out: dict, configs: list, formulas: list, where: str, args: list) -> None:
    config_case, config_args = _case("config", configs)
    name_case, name_args = _case("name", formulas)
    cursor = db.execute(f"SELECT {config_case}, idx, {name_case}, holds, robustness FROM {STL_TABLE} WHERE {where}",
                        [*config_args, *name_args, *args])
    for chunk in iter(lambda: cursor.fetchmany(_FETCH), []):
        values = np.array(chunk, dtype=float)
        for j, name in enumerate(configs):
            part = values[values[:, 0] == j]
            c = out[name]
            if not part.size or not c.stored:
                continue
            pos = np.searchsorted(c.idx, part[:, 1].astype(np.int64))
            known = (pos < c.stored) & (c.idx[np.minimum(pos, c.stored - 1)] == part[:, 1])
            part, pos = part[known], pos[known]  # (a result without its run is no run's)
            holds = part[:, 3] != 0
            c.stl_violated[pos[~holds]] = True
            for k, formula in enumerate(formulas):
                mine = part[:, 2] == k
                s = c.stl[formula]
                s.judged[pos[mine]] = True
                s.holds[pos[mine]] = holds[mine]
                s.robustness[pos[mine]] = part[mine, 4]


def columns_from_rows(rows: Iterable[dict], configs, runs: int | None = None, formulas=()) -> RunColumns:
    """The columns of rows held in memory (as :meth:`RunStore.rows` gives them), as :func:`read_columns` reads them."""

    configs, formulas, rows = list(configs), list(formulas), list(rows)
    mine = {c: sorted((r for r in rows if r["config"] == c and (runs is None or r["idx"] < runs)), key=lambda r: r["idx"])
            for c in configs}
    workers: dict[str, int] = {}
    out = {}
    for name in configs:
        rs = mine[name]
        c = _build(len(rs), formulas)
        for k, r in enumerate(rs):
            flags = outcome_flags(r)
            c.idx[k] = r["idx"]
            c.ok[k] = r["status"] == "ok"
            c.invalid[k] = (r.get("error") or "").startswith(INVALID_PREFIX)
            c.collision[k], c.violation[k], c.goal_missed[k] = flags["collision"], flags["violation"], flags["goal_missed"]
            c.clearance[k] = np.nan if r.get("min_clearance_m") is None else r["min_clearance_m"]
            c.n_obstacles[k] = -1 if r.get("n_obstacles") is None else r["n_obstacles"]
            c.overhead_ms[k] = np.nan if r.get("overhead_ms") is None else r["overhead_ms"]
            c.worker[k] = -1 if r.get("worker") is None else workers.setdefault(r["worker"], len(workers))
            c.stl_violated[k] = any(v for key, v in flags.items() if key.startswith("stl."))
            for formula, entry in (r.get("stl") or {}).items():
                if formula in c.stl:
                    s = c.stl[formula]
                    s.judged[k], s.holds[k] = True, bool(entry.get("holds"))
                    s.robustness[k] = np.nan if entry.get("robustness") is None else entry["robustness"]
        out[name] = c
    return RunColumns(out, tuple(workers))
