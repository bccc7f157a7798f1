"""Rows of the shape a campaign stores, made without running anything: the campaign benchmarks' data.

The benchmarks of the end of a campaign (``tests/bench_campaign_end.py``) and of the rates a
cluster is bounded by (:mod:`odin_cosim.verify.campaign.throughput`) need rows as the workers
return them: every column of the ``runs`` table, a resolved scenario's text, STL results for a
campaign with formulas, and some failed and failing runs.  Here they are drawn from a seeded
generator: the scenario texts are real (:meth:`CampaignSpec.scenario_text` of a few fields,
renamed per run and optionally padded to a size), the metrics are plausible numbers (clearances
around 0.2-0.5 m, a few collisions, missed goals and failed runs; configurations after the first
do worse), so verdicts, failing files and report figures all have something to show.  Nothing
here is a result of the controller.
"""

from __future__ import annotations

import sqlite3
import zlib
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from odin_cosim.verify.campaign.store import COLUMNS, STL_COLUMNS, STL_TABLE, RunStore

__all__ = ["SyntheticRows", "fill_store", "echo_task", "TEMPLATE_FIELDS"]

TEMPLATE_FIELDS = 4
"""Real scenario texts made per configuration; run ``idx`` takes text ``idx % TEMPLATE_FIELDS``, renamed."""
_FAILED_ERROR = "FMU error: fmi2DoStep failed at t = 12.30 s (non-finite state x[3])"
_NAMES = tuple(n for n, _ in COLUMNS)


@dataclass(frozen=True)
class _Outcomes:
    """How one configuration's synthetic runs come out."""

    clearance_mean_m: float
    """Mean of the minimum clearance (normal)."""
    clearance_sd_m: float
    """Its standard deviation."""
    goal_missed: float
    """Share of completed runs that miss the goal."""
    failed: float
    """Share of runs that fail (status failed)."""
    stl_violated: float
    """Share of completed runs that violate each STL formula."""


def _outcomes(position: int) -> _Outcomes:
    """Configuration ``position`` (0: the first): each later one a little worse."""
    return _Outcomes(clearance_mean_m=0.5 - 0.1 * position, clearance_sd_m=0.15 + 0.05 * position,
                     goal_missed=0.01 + 0.04 * position, failed=0.001, stl_violated=0.01 + 0.01 * position)


class SyntheticRows:
    """Rows of a campaign ``spec`` for fields ``idx``, deterministic in ``(spec.seed, config, idx)``.

    Parameters
    ----------
    spec : CampaignSpec
        The campaign (its configurations, requirements, STL formulas and a few real scenario texts).
    toml_bytes : int, optional
        Pad each scenario text with comment lines to about this many bytes (None: the real texts).
    """

    def __init__(self, spec, *, toml_bytes: int | None = None) -> None:
        self.spec = spec
        self.configs = [c.name for c in spec.configs]
        self.formulas = [name for name, _ in spec.requirements.stl]
        self._texts = {c: [_padded(spec.scenario_text(c, i), toml_bytes) for i in range(TEMPLATE_FIELDS)]
                       for c in self.configs}
        self._tags = {c: [f"{spec.name}-{c}-{i:05d}" for i in range(TEMPLATE_FIELDS)] for c in self.configs}

    def text(self, config: str, idx: int) -> str:
        """The scenario text of run ``(config, idx)``: a real one, renamed to this run."""
        k = idx % TEMPLATE_FIELDS
        return self._texts[config][k].replace(self._tags[config][k], f"{self.spec.name}-{config}-{idx:05d}")

    def rows(self, config: str, start: int, stop: int) -> list[dict]:
        """The rows of ``config`` for fields ``start .. stop-1`` (an STL run has ``stl``, as a worker's row)."""
        j = self.configs.index(config)
        o = _outcomes(j)
        n = stop - start
        rng = np.random.default_rng([self.spec.seed, zlib.crc32(config.encode()), start, stop])
        failed = rng.random(n) < o.failed
        n_obstacles = rng.integers(0, 11, n)
        clearance = rng.normal(o.clearance_mean_m, o.clearance_sd_m, n)
        hull = clearance + rng.uniform(0.0, 0.1, n)
        need = self.spec.requirements.min_clearance_m
        collisions = np.where(hull < 0, rng.integers(1, 40, n), 0)
        violations = np.where(clearance < need, rng.integers(1, 300, n), 0)
        missed = rng.random(n) < o.goal_missed
        final_error = np.where(missed, rng.uniform(0.31, 3.0, n), rng.uniform(0.0, 0.29, n))
        solve_median = rng.uniform(0.5, 1.2, n)
        wall = rng.uniform(0.5, 0.9, n)
        loop = wall * rng.uniform(0.85, 0.95, n)
        robustness = rng.normal(3.0, 1.5, (n, len(self.formulas)))
        robustness[rng.random((n, len(self.formulas))) < o.stl_violated] *= -1.0
        out = []
        for k in range(n):
            idx = start + k
            row = {"config": config, "idx": idx, "scenario_toml": self.text(config, idx),
                   "worker": f"synthetic:{1000 + idx % 2}", "vehicle": ("hydro", "paper")[idx % 2],
                   "n_obstacles": int(n_obstacles[k]), "wall_s": float(wall[k])}
            if failed[k]:
                out.append({**row, "status": "failed", "error": _FAILED_ERROR})
                continue
            obstacles = n_obstacles[k] > 0
            row.update({
                "status": "ok", "error": None,
                "min_clearance_m": float(clearance[k]) if obstacles else None,
                "min_hull_clearance_m": float(hull[k]) if obstacles else None,
                "collisions": int(collisions[k]) if obstacles else 0,
                "safety_violations": int(violations[k]) if obstacles else 0,
                "final_error_m": float(final_error[k]), "goal_reached": not missed[k],
                "solver_failures": int(rng.random() < 0.02), "solve_ms_median": float(solve_median[k]),
                "solve_ms_max": float(solve_median[k] * 8.0), "tracking_rmse_m": float(final_error[k] * 0.3 + 0.02),
                "time_to_goal_s": None if missed[k] else 55.0 + idx % 13, "simulated_s": 69.0, "control_updates": 690,
                "loop_s": float(loop[k]), "overhead_ms": float((wall[k] - loop[k]) * 1e3),
            })
            if self.formulas:
                row["stl"] = {name: {"robustness": float(r), "holds": bool(r >= 0), "decided_at_s": 0.0}
                              for name, r in zip(self.formulas, robustness[k])}
            out.append(row)
        return out

    def scenario_major(self, fields: int, *, chunk: int = 10_000) -> Iterator[list[dict]]:
        """Every row of fields ``0 .. fields-1``, a chunk at a time, in the order a campaign stores them
        (every configuration of field 0, then of field 1, ...)."""
        for start in range(0, fields, chunk):
            stop = min(start + chunk, fields)
            per_config = [self.rows(c, start, stop) for c in self.configs]
            yield [rows[k] for k in range(stop - start) for rows in per_config]


def _padded(text: str, size: int | None) -> str:
    if size is None or len(text) >= size:
        return text
    line = "# (benchmark padding: a longer resolved scenario, e.g. a user controller's tables)\n"
    return text + line * ((size - len(text)) // len(line) + 1)


def fill_store(db, spec, fields: int, *, toml_bytes: int | None = None, progress=None) -> int:
    """Write the rows of ``fields`` fields of ``spec`` into a new store at ``db`` (as a finished campaign).

    The file is made by :class:`RunStore` with the meta a campaign writes (so ``odin-cosim campaign
    --resume`` takes it as this campaign's), then filled in large transactions without syncing (a
    benchmark's data, not a campaign's).  ``progress(rows_written)`` is called after each chunk.

    Returns
    -------
    int
        Rows written.
    """
    with RunStore(db) as store:
        store.set_meta("fingerprint", spec.fingerprint())
        store.set_meta("campaign", spec.summary())
        if spec.requirements.stl:
            store.ensure_stl_table()
    maker = SyntheticRows(spec, toml_bytes=toml_bytes)
    insert = f"INSERT INTO runs ({', '.join(_NAMES)}) VALUES ({', '.join('?' * len(_NAMES))})"
    insert_stl = f"INSERT INTO {STL_TABLE} VALUES ({', '.join('?' * len(STL_COLUMNS))})"
    written = 0
    con = sqlite3.connect(Path(db), isolation_level=None)
    try:
        con.execute("PRAGMA synchronous=OFF")
        for rows in maker.scenario_major(fields):
            con.execute("BEGIN")
            con.executemany(insert, ([_value(r.get(n)) for n in _NAMES] for r in rows))
            con.executemany(insert_stl, ((r["config"], r["idx"], name, e["robustness"], int(e["holds"]), e["decided_at_s"])
                                         for r in rows for name, e in (r.get("stl") or {}).items()))
            con.execute("COMMIT")
            written += len(rows)
            if progress is not None:
                progress(written)
        con.execute("PRAGMA wal_checkpoint(TRUNCATE)")
    finally:
        con.close()
    return written


def _value(value):
    return int(value) if isinstance(value, (bool, np.bool_)) else value


_ECHO_ROWS: dict[str, SyntheticRows] = {}
"""This process's row makers, by campaign key (:func:`echo_task`)."""


def echo_task(task) -> dict:
    """A task function that runs nothing: the row of ``task`` as :class:`SyntheticRows` makes it.

    For the scheduler's task rate (:func:`~odin_cosim.verify.campaign.throughput.scheduler_task_rate`):
    the worker unpacks the campaign and makes its few real scenario texts once per process, then
    returns a real-shaped row per task at once.
    """
    key = task.campaign.key
    maker = _ECHO_ROWS.get(key)
    if maker is None:
        maker = _ECHO_ROWS[key] = SyntheticRows(task.campaign.spec())
    return maker.rows(task.config, task.idx, task.idx + 1)[0]
