"""Running a whole campaign: :func:`run_campaign` returns a :class:`CampaignResult`.

Order of work: validate the options (an
:class:`~odin_cosim.errors.InputError`, nothing written), open the store
(refusing a file of another campaign, or a filled one without ``resume``), run
what is not stored yet (rows committed to the SQLite store as they arrive),
then compute the verdicts.  The tasks are made one at a time as the executor
takes them (:func:`iter_tasks`), and each scenario is made by the task itself
where it runs, so the first row is stored seconds after the start whatever the
campaign's size.  The end is bounded in memory too: the verdicts are computed
from a few numeric columns of the store (:mod:`~odin_cosim.verify.campaign.columns`,
about 40 bytes per run), never from its rows.  The result carries the
``campaign.json`` document, those columns, and the rows and the failing runs
with why they fail as sequences read from the store on demand
(:mod:`~odin_cosim.verify.campaign.rows`); ``odin-cosim campaign``
(:mod:`odin_cosim.cli.campaign`) writes ``campaign.json``, ``campaign.html`` and
each failing run's scenario file.
"""

from __future__ import annotations

import datetime as _dt
import json
import os
import platform
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from odin_cosim.errors import InputError
from odin_cosim.provenance import git_revision, package_versions
from odin_cosim.verify.campaign.executor import RunTask, run_dask, run_serial
from odin_cosim.verify.campaign.spec import CampaignSpec
from odin_cosim.verify.campaign.columns import RunColumns, read_columns
from odin_cosim.verify.campaign.rows import FailingRuns, StoredRows, failing_entry
from odin_cosim.verify.campaign.store import (
    CAMPAIGN_COMMIT_ROWS, CAMPAIGN_COMMIT_S, COLUMNS as STORE_COLUMNS, DoneRuns, RunStore, read_done,
)
from odin_cosim.verify.campaign.verdicts import columns_campaign_verdicts

__all__ = ["CampaignResult", "FAILING_DIR", "run_campaign", "iter_tasks", "build_tasks", "failing_runs", "git_revision", "versions", "VERSION_PACKAGES",
           "blasfeo_kernel"]

VERSION_PACKAGES = ("casadi", "fmpy", "numpy", "scipy", "dask", "distributed")
"""Distributions whose versions campaign.json and the report list."""
FAILING_DIR = "failing"
"""The folder (in the output folder) of the failing runs' scenario files."""

def iter_tasks(spec: CampaignSpec, skip=frozenset()) -> Iterator[RunTask]:
    """The tasks of ``spec`` not in ``skip``, scenario-major (every configuration of scenario 0 first), one at a time.

    A task names its run and carries the campaign (:meth:`CampaignSpec.parcel`, packed once); its scenario is
    made where it runs (:func:`~odin_cosim.verify.campaign.executor.task_scenario`), not here.  ``skip`` is any
    container of ``(config, idx)`` pairs (a set, or the store's :class:`~odin_cosim.verify.campaign.store.DoneRuns`).
    """
    parcel = spec.parcel()
    names = [c.name for c in spec.configs]
    for idx in range(spec.runs):
        todo = [name for name in names if (name, idx) not in skip]
        if not todo:
            continue
        if spec.kind == "folder":
            path = spec.folder.files[idx]
            base_toml, base_source = path.read_text(encoding="utf-8"), str(path)
        else:
            base_toml = base_source = None
        for name in todo:
            yield RunTask(name, idx, parcel, base_toml, base_source)


def build_tasks(spec: CampaignSpec, skip=frozenset()) -> list[RunTask]:
    """:func:`iter_tasks` as a list (each task is small: no scenario is made here)."""
    return list(iter_tasks(spec, skip))


def _check_outputs(out: Path, db: Path) -> None:
    for path, what in ((out, "--out"), (db.parent, "--db's folder")):
        probe = path
        while not probe.exists() and probe != probe.parent:
            probe = probe.parent
        if probe.exists() and not probe.is_dir():
            raise InputError(f"{what} {str(path)!r}: {str(probe)!r} is a file, not a folder")
    if db.exists() and db.is_dir():
        raise InputError(f"--db {str(db)!r} is a folder; give a file name")


def _inspect_store(db: Path, spec: CampaignSpec, resume: bool) -> DoneRuns:
    """The stored ``(config, idx)`` pairs, read-only; refuses another campaign's file or a filled one without --resume."""
    if not db.exists():
        return DoneRuns()
    import sqlite3

    try:
        probe = sqlite3.connect(f"file:{db}?mode=ro", uri=True)
        try:
            tables = {r[0] for r in probe.execute("SELECT name FROM sqlite_master WHERE type='table'")}
            done = read_done(probe) if "runs" in tables else DoneRuns()
            fp = probe.execute("SELECT value FROM meta WHERE key='fingerprint'").fetchone() if "meta" in tables else None
            kernel = probe.execute("SELECT value FROM meta WHERE key='blasfeo'").fetchone() if "meta" in tables else None
            have = {r[1] for r in probe.execute("PRAGMA table_info(runs)")} if "runs" in tables else None
        finally:
            probe.close()
    except sqlite3.DatabaseError as exc:
        raise InputError(f"--db {db}: not a campaign database ({exc})") from None
    missing = [] if have is None else [n for n, _ in STORE_COLUMNS if n not in have]
    if missing:
        raise InputError(
            f"{db}: written by an earlier odin-cosim (no column {missing[0]}: its min_clearance_m is the hull "
            "sphere's alone, not the whole vehicle's); run the campaign into a new --out or --db"
        )
    if fp is not None and json.loads(fp[0]) != spec.fingerprint():
        raise InputError(
            f"{db}: holds another campaign (its name, seed, scenario source, configurations or requirements "
            f"differ from {spec.source}); choose another --out/--db"
        )
    if done and kernel is not None and json.loads(kernel[0]) != blasfeo_kernel():
        raise InputError(
            f"{db}: its runs ran on BLASFEO {json.loads(kernel[0])}, this machine's fast solver would run on "
            f"{blasfeo_kernel()} (they round differently, so the rows would not be one campaign's); resume with "
            f"ODIN_COSIM_BLASFEO set to match, or choose another --out/--db"
        )
    if done and spec.requirements.stl and "stl" not in tables:
        raise InputError(f"{db}: holds {len(done)} runs of this campaign but no table of STL results "
                         "(stl); run the campaign into a new --out or --db")
    if done and not resume:
        raise InputError(f"{db}: holds {len(done)} runs of this campaign already; pass --resume to continue it, "
                         "or choose another --out/--db")
    return done


def blasfeo_kernel() -> str:
    """The BLASFEO kernels this machine's fast solver runs on (:mod:`odin_cosim.control.blasfeo`): a local cluster's
    workers choose as the client does; the store and ``campaign.json`` name it, and a resume on others is refused."""
    from odin_cosim.control.blasfeo import blasfeo_choice

    return blasfeo_choice().kernel


def versions() -> dict[str, str]:
    """Versions of odin-cosim, Python and :data:`VERSION_PACKAGES` (see :mod:`odin_cosim.provenance`)."""
    return dict(package_versions(VERSION_PACKAGES))


def _cores() -> int:
    """Cores this process may run on (one worker each)."""
    try:
        return max(len(os.sched_getaffinity(0)), 1)
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def failing_runs(rows, folder: Path) -> list[dict]:
    """The rows (held in memory) of runs that failed or fail a requirement.

    Each gets ``why`` (the failure kinds, ``["failed"]``, or ``["invalid scenario"]`` for a scenario that
    failed validation where it ran) and ``file``: its
    scenario file in ``folder``, ``CONFIG-IDX.toml``.  A campaign's own are :class:`FailingRuns`, read
    from its store on demand.
    """
    return [e for e in (failing_entry(r, folder) for r in rows) if e is not None]


@dataclass(frozen=True)
class CampaignResult:
    """What :func:`run_campaign` found: the ``campaign.json`` document, every stored row, the failing runs."""

    doc: dict
    """The ``campaign.json`` document (non-finite numbers as they are; :meth:`json_document` makes them null)."""
    rows: Sequence
    """Every stored row of the campaign's configurations and scenarios, ordered by (config, idx): a
    :class:`~odin_cosim.verify.campaign.rows.StoredRows` that reads them from the store when asked."""
    failing: Sequence
    """The rows of the failing runs, each with ``why`` and ``file`` (:func:`failing_runs`): a
    :class:`~odin_cosim.verify.campaign.rows.FailingRuns` that reads them from the store when asked."""
    out: Path
    """The output folder."""
    columns: RunColumns | None = None
    """The stored runs' outcome columns the verdicts were computed from (the report's figures draw them)."""

    @property
    def accepted(self) -> bool | None:
        """True when accepted, False when rejected, None when no ``[acceptance]`` gate is set and no run failed."""
        return self.doc["accepted"]

    @property
    def verdict(self) -> str:
        """``"accepted"``, ``"rejected"`` or ``"no acceptance gate set"``."""
        return self.doc["verdict"]

    def json_document(self) -> dict:
        """``doc`` with every non-finite number as None: what ``campaign.json`` holds."""
        return _json_safe(self.doc)


def _check_executor(workers, scheduler) -> None:
    if workers is not None and scheduler is not None:
        raise InputError("give --workers or --scheduler, not both")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise InputError(f"--workers {workers!r} must be an integer >= 1")
    if scheduler is not None and (not isinstance(scheduler, str) or not scheduler.strip()):
        raise InputError(f"--scheduler {scheduler!r} must be an address such as tcp://host:8786")


@dataclass
class _Session:
    """The run of this call: what it executed, on how many workers, when and for how long."""

    executed: int
    """Runs this session executed."""
    skip: DoneRuns
    """``(config, idx)`` pairs stored before it (resumed)."""
    columns: RunColumns
    """The stored runs' outcome columns afterwards."""
    started: _dt.datetime
    """When the runs started."""
    wall_s: float
    """How long they took (s)."""
    workers: int
    """Workers seen (1: serial)."""


def _execute(spec: CampaignSpec, skip: DoneRuns, db: Path, *, n_workers, scheduler, security, progress, task_function) -> tuple:
    """Run the campaign's runs not in ``skip`` into the store at ``db``; returns ``(executed, columns, started, wall_s,
    workers seen)``: the store's outcome columns afterwards."""
    from odin_cosim.fmu.build import ensure_fmu

    fmu_path = ensure_fmu()
    holder: list[RunStore] = []

    def store() -> RunStore:  # opened with the first row: a scheduler that cannot be reached leaves no file
        if not holder:
            holder.append(RunStore(db, commit_rows=CAMPAIGN_COMMIT_ROWS, commit_s=CAMPAIGN_COMMIT_S))
            holder[0].set_meta("fingerprint", spec.fingerprint())
            holder[0].set_meta("campaign", spec.summary())
            holder[0].set_meta("blasfeo", blasfeo_kernel())
            if spec.requirements.stl:
                holder[0].ensure_stl_table()
        return holder[0]

    def on_row(row: dict) -> None:
        store().add(row)

    names = [c.name for c in spec.configs]
    total = spec.runs * len(names) - skip.count(names, spec.runs)
    try:
        extra = {"total": total} if task_function is None else {"total": total, "task_function": task_function}
        started = _dt.datetime.now().astimezone()
        t0 = time.perf_counter()
        seen_workers = 1
        tasks = iter_tasks(spec, skip)
        if total:
            if scheduler is None and n_workers == 1:
                run_serial(tasks, on_row, fmu_path=fmu_path, progress=progress, desc=spec.name, **extra)
            else:
                seen_workers = run_dask(
                    tasks,
                    on_row,
                    fmu_bytes=fmu_path.read_bytes(),
                    workers=None if scheduler is not None else n_workers,
                    scheduler=scheduler,
                    security=security,
                    progress=progress,
                    desc=spec.name,
                    user_files=spec.user_files() if scheduler is not None else None,
                    **extra,
                )
        run_wall = time.perf_counter() - t0
        store().flush()
        columns = read_columns(store().connection, names, spec.runs, [name for name, _ in spec.requirements.stl])
    finally:
        if holder:
            holder[0].close()  # commits what is pending, however the runs ended
    return total, columns, started, run_wall, seen_workers


def _this_session(columns: RunColumns, skip: DoneRuns) -> tuple:
    """The sorted ``overhead_ms`` of the runs this session ran (not in ``skip``), and how many workers ran them."""
    overheads, workers = [], set()
    for config, c in columns.configs.items():
        ran = ~skip.mask(config, c.idx)
        overheads.append(c.overhead_ms[ran & ~np.isnan(c.overhead_ms)])
        workers.update(int(w) for w in np.unique(c.worker[ran]) if w >= 0)
    named = {columns.workers[w] for w in workers if columns.workers[w]}
    return np.sort(np.concatenate(overheads)) if overheads else np.zeros(0), len(named)


def _document(spec: CampaignSpec, session: _Session, *, scheduler, db: Path) -> dict:
    """The ``campaign.json`` document: the verdicts and what this session ran."""
    names = [c.name for c in spec.configs]
    executed, skip, run_wall = session.executed, session.skip, session.wall_s
    formulas = [name for name, _ in spec.requirements.stl]
    verdicts = columns_campaign_verdicts(session.columns, names, spec.runs, spec.acceptance.limits(), formulas)
    overheads, workers_seen = _this_session(session.columns, skip)
    return {
        "name": spec.name,
        "seed": spec.seed,
        "runs": spec.runs,
        "configs": verdicts["configs"],
        "paired": verdicts["paired"],
        "accepted": verdicts["accepted"],
        "verdict": verdicts["verdict"],
        "reasons": verdicts["reasons"],
        "workers": session.workers if executed else None,
        "scheduler": scheduler,
        "workers_seen": workers_seen,
        "executed_runs": executed,
        "resumed_runs": skip.count(names, spec.runs),
        "wall_s": run_wall,
        "runs_per_min": (executed / run_wall * 60.0) if executed and run_wall > 0 else None,
        "overhead_ms_median": float(overheads[overheads.size // 2]) if overheads.size else None,
        "started": session.started.isoformat(timespec="seconds"),
        "campaign": spec.summary(),
        "git_revision": git_revision(),
        "versions": versions(),
        "blasfeo": blasfeo_kernel(),
        "host": platform.node(),
        "db": str(db),
    }


def run_campaign(
    spec: CampaignSpec, *, out: Path, db: Path | None = None, workers: int | None = None,
    scheduler: str | None = None, security=None, resume: bool = False, progress: bool = False,
    task_function=None,
) -> CampaignResult:
    """Run (or resume) a campaign into its SQLite store and judge it; nothing else is written.

    Parameters
    ----------
    spec : CampaignSpec
    out : Path
        Output folder (checked here; ``odin-cosim campaign`` writes into it).
    db : Path, optional
        SQLite file (default ``out / "campaign.db"``).
    workers : int, optional
        Local workers (default: one per core); 1 runs serially in this process.
    scheduler : str, optional
        Address of a running Dask scheduler (instead of ``workers``).
    security : distributed.security.Security, optional
        TLS security of the scheduler's connection
        (:func:`~odin_cosim.verify.campaign.cluster.cluster_security`); None: plain TCP.
    resume : bool
        Continue a stored campaign (stored rows are skipped).
    progress : bool
        Show a progress bar.
    task_function : callable, optional
        What runs one task (default :func:`~odin_cosim.verify.campaign.executor.execute_task`; tests inject faults).

    Returns
    -------
    CampaignResult
    """
    _check_executor(workers, scheduler)
    out = Path(out)
    db = Path(db) if db is not None else out / "campaign.db"
    _check_outputs(out, db)
    n_workers = workers if workers is not None else _cores() if scheduler is None else None

    # everything that can be refused is checked before the first file is written
    skip = _inspect_store(db, spec, resume)
    executed, columns, started, wall_s, seen = _execute(
        spec, skip, db, n_workers=n_workers, scheduler=scheduler, security=security, progress=progress,
        task_function=task_function,
    )
    session = _Session(executed, skip, columns, started, wall_s, seen)
    doc = _document(spec, session, scheduler=scheduler, db=db)
    return CampaignResult(doc, StoredRows.of(db, columns), FailingRuns.of(db, columns, out / FAILING_DIR), out, columns)


def _json_safe(value):
    import math

    if isinstance(value, dict):
        return {str(k): _json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_safe(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value
