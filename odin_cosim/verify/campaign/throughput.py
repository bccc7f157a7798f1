"""The two rates that bound a campaign whatever its runs cost: the store's writes and the scheduler's tasks.

A campaign's client stores every row it gets (``on_row`` -> :meth:`RunStore.add`, as
:mod:`odin_cosim.verify.campaign.runner` does) and its scheduler hands out one task per run.  However
many machines run the closed loops, the whole command cannot go faster than the slower of the two:

- :func:`store_write_rate`: rows per second the client's store path sustains with real-shaped rows
  (:class:`~odin_cosim.verify.campaign.synthetic.SyntheticRows`), each row its own transaction and with
  a campaign's batched commits;
- :func:`scheduler_task_rate`: tasks per second :func:`~odin_cosim.verify.campaign.executor.run_dask`
  completes end to end on a LocalCluster (127.0.0.1) with a task that runs nothing and returns a
  real-shaped row (:func:`~odin_cosim.verify.campaign.synthetic.echo_task`), the client storing each one.

``odin-cosim bench --campaign-rates`` prints both (:func:`campaign_rates`).  Each measurement lasts a few
seconds (bounded in time, not in count).
"""

from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path

__all__ = ["store_write_rate", "scheduler_task_rate", "campaign_rates", "RATE_CAMPAIGN", "WRITE_SECONDS",
           "SCHEDULER_SECONDS", "RATE_WORKERS"]

WRITE_SECONDS = 2.0
"""How long each store write measurement lasts (s)."""
SCHEDULER_SECONDS = 6.0
"""How long the scheduler measurement submits tasks (s; the cluster's start is not counted)."""
RATE_WORKERS = 2
"""Workers of the scheduler measurement's LocalCluster."""
RATE_CAMPAIGN = {
    "name": "rates", "seed": 7, "runs": 10_000_000, "fields": {},
    "requirements": {"min_clearance_m": 0.2, "stl": {"bounded": "always (max_thrust <= 20)"}},
    "configs": [{"name": "ours"}, {"name": "paper", "mode": "paper"}],
}
"""The campaign whose rows are measured: the default fields, ours vs paper mode, one STL formula."""


def _spec():
    from odin_cosim.verify.campaign.spec import campaign_from_dict

    return campaign_from_dict(RATE_CAMPAIGN, "<campaign rates>")


def store_write_rate(*, seconds: float = WRITE_SECONDS, commit_rows: int = 1, commit_s: float = 0.0,
                     folder: Path | None = None) -> dict:
    """Rows per second :meth:`RunStore.add` stores for ``seconds``, called as the campaign's ``on_row`` is.

    The rows (with their STL results) are made before the clock starts; the store is a new file in
    ``folder`` (default: a temporary folder), with the campaign's pragmas (WAL, ``synchronous = FULL``).
    """
    from odin_cosim.verify.campaign.store import RunStore
    from odin_cosim.verify.campaign.synthetic import SyntheticRows

    spec = _spec()
    maker = SyntheticRows(spec)
    pool = [r for rows in maker.scenario_major(2_000, chunk=2_000) for r in rows]
    with tempfile.TemporaryDirectory(prefix="odin-rates-", dir=folder) as tmp:
        store = RunStore(Path(tmp) / "campaign.db", commit_rows=commit_rows, commit_s=commit_s)
        store.ensure_stl_table()

        def on_row(row: dict) -> None:
            store.add(row)

        n, t0 = 0, time.perf_counter()
        try:
            while time.perf_counter() - t0 < seconds:
                row = pool[n % len(pool)]
                on_row({**row, "idx": row["idx"] + (n // len(pool)) * 2_000})
                n += 1
        finally:
            store.close()
        wall = time.perf_counter() - t0
        size = (Path(tmp) / "campaign.db").stat().st_size
    return {"rows": n, "wall_s": wall, "rows_per_s": n / wall, "commit_rows": commit_rows, "commit_s": commit_s,
            "bytes_per_row": size / max(n, 1)}


def scheduler_task_rate(*, seconds: float = SCHEDULER_SECONDS, workers: int = RATE_WORKERS) -> dict:
    """Tasks per second :func:`run_dask` completes on a LocalCluster of ``workers`` with a task that runs nothing.

    Tasks are submitted for ``seconds`` after the first row arrives (the cluster's start and each worker's
    first task, which unpacks the campaign, are not in the rate); the client stores every row as a
    campaign does (batched commits).
    """
    from odin_cosim.fmu.build import ensure_fmu
    from odin_cosim.verify.campaign.executor import run_dask
    from odin_cosim.verify.campaign.runner import iter_tasks
    from odin_cosim.verify.campaign.store import CAMPAIGN_COMMIT_ROWS, CAMPAIGN_COMMIT_S, RunStore
    from odin_cosim.verify.campaign.synthetic import echo_task

    spec = _spec()
    fmu_bytes = ensure_fmu().read_bytes()
    arrivals: list[float] = []
    with tempfile.TemporaryDirectory(prefix="odin-rates-") as tmp:
        store = RunStore(Path(tmp) / "campaign.db", commit_rows=CAMPAIGN_COMMIT_ROWS, commit_s=CAMPAIGN_COMMIT_S)
        store.ensure_stl_table()

        def on_row(row: dict) -> None:
            store.add(row)
            arrivals.append(time.perf_counter())

        def tasks():
            for task in iter_tasks(spec):
                if arrivals and arrivals[-1] - arrivals[0] > seconds:
                    return
                yield task

        t0 = time.perf_counter()
        try:
            run_dask(tasks(), on_row, fmu_bytes=fmu_bytes, workers=workers, task_function=echo_task,
                     total=spec.runs * len(spec.configs))
        finally:
            store.close()
        stored = store_count(Path(tmp) / "campaign.db")
    warm = min(len(arrivals) - 1, max(10 * workers, len(arrivals) // 10))  # each worker's first tasks: set-up
    steady = (len(arrivals) - 1 - warm) / (arrivals[-1] - arrivals[warm]) if len(arrivals) > warm + 1 else None
    return {"tasks": len(arrivals), "stored": stored, "workers": workers, "start_s": arrivals[0] - t0 if arrivals else None,
            "wall_s": time.perf_counter() - t0, "tasks_per_s": steady}


def store_count(db: Path) -> int:
    """Rows in the store at ``db``."""
    import sqlite3

    with sqlite3.connect(db) as con:
        return int(con.execute("SELECT COUNT(*) FROM runs").fetchone()[0])


def campaign_rates(*, write_seconds: float = WRITE_SECONDS, scheduler_seconds: float = SCHEDULER_SECONDS) -> dict:
    """The store's write rates (each row committed, and a campaign's batches) and the scheduler's task rate,
    with the ceiling of the whole command they give, in runs per minute."""
    from odin_cosim.verify.campaign.store import CAMPAIGN_COMMIT_ROWS, CAMPAIGN_COMMIT_S

    per_row = store_write_rate(seconds=write_seconds)
    batched = store_write_rate(seconds=write_seconds, commit_rows=CAMPAIGN_COMMIT_ROWS, commit_s=CAMPAIGN_COMMIT_S)
    scheduler = scheduler_task_rate(seconds=scheduler_seconds)
    rates = [r for r in (batched["rows_per_s"], scheduler["tasks_per_s"]) if r]
    return {
        "store_per_row_commit": per_row,
        "store_batched_commit": batched,
        "scheduler": scheduler,
        "ceiling_runs_per_min": min(rates) * 60.0 if rates else None,
        "cores": os.cpu_count(),
        "load_average": list(os.getloadavg()),
    }
