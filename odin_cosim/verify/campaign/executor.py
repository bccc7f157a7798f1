"""Running a campaign's tasks: serially in this process, or on Dask distributed.

A task (:class:`RunTask`) carries its configuration's name, its scenario's
index and the campaign (a :class:`~odin_cosim.verify.campaign.spec.CampaignParcel`,
unpacked once per process), so the worker makes the scenario itself
(:func:`task_scenario`), where and when it runs, and needs neither the campaign
file nor its folder; a scenario that fails validation there is a failed row
whose error starts with ``ScenarioError:``.  A user's controller is named in
its configuration by its file's absolute path: workers on this machine (serial,
a LocalCluster) read the file there; workers of a remote scheduler get the
files as bytes (:class:`UserFilesPlugin`).  The client keeps a bounded window
of tasks in flight (:data:`TASKS_IN_FLIGHT_PER_WORKER`), so it holds neither a
future nor a scenario per run of the campaign.  The plant FMU reaches
Dask workers as bytes through :class:`FMUPlugin` (no shared file system); each
worker process writes it once into its local directory and keeps one open
:class:`~odin_cosim.fmu.plant.Plant` across tasks (reset per run, reopened
after a run that failed).  The NMPC's compiled solver is built (or found in
the worker's own code cache) by the worker itself on its first task and
kept, with the rest of the controller set-up, in the process-wide caches of
:mod:`odin_cosim.control.controller`.

:func:`execute_task` never raises for a run: an exception becomes a row with
``status = "failed"`` and its message.  A task whose worker process dies is
reported by Dask as ``KilledWorker`` and stored as failed the same way; the
campaign goes on.
"""

from __future__ import annotations

import hashlib
import logging
import math
import multiprocessing
import os
import socket
import sys
import tempfile
import time
import tomllib
import warnings
from collections import OrderedDict
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from odin_cosim.files import atomic_write_bytes

if TYPE_CHECKING:
    from odin_cosim.verify.campaign.spec import CampaignParcel

__all__ = [
    "RunTask",
    "FMUPlugin",
    "task_scenario",
    "UserFilesPlugin",
    "execute_task",
    "failed_row",
    "run_serial",
    "run_dask",
    "DASK_CONFIG",
    "LOCAL_START_METHOD",
    "WORKER_START_ENV",
    "local_start_method",
    "SingleThreadPlugin",
    "BlasfeoPlugin",
    "BLASFEO_MISMATCH",
    "SLOW_WORKER_ENVIRON",
    "TASKS_IN_FLIGHT_PER_WORKER",
    "INVALID_SCENARIO",
]

LOG = logging.getLogger(__name__)

SLOW_WORKER_ENVIRON = ("MALLOC_TRIM_THRESHOLD_",)
"""Variables of Dask's ``distributed.nanny.pre-spawn-environ`` the LocalCluster's workers do without.

Dask's nanny sets ``MALLOC_TRIM_THRESHOLD_=65536`` by default, which makes
glibc hand freed memory back to the system at every turn: a closed-loop run,
which allocates small arrays at every step, then takes 1.1-1.2x as long
(measured serially: 30 paper-mode runs 151 s with it, 124 s without).  The
workers keep the rest of that setting (one BLAS/OpenMP thread) and glibc's
adaptive threshold.
"""


def _worker_environ() -> dict:
    """Dask's pre-spawn environment of worker processes, without :data:`SLOW_WORKER_ENVIRON`."""
    import dask

    environ = dask.config.get("distributed.nanny.pre-spawn-environ", default={}) or {}
    return {k: v for k, v in environ.items() if k not in SLOW_WORKER_ENVIRON}


DASK_CONFIG = {
    "distributed.scheduler.allowed-failures": 0,
    "distributed.scheduler.worker-saturation": 1.0,
    # what every process of the cluster does beside the runs, each wake-up taking the GIL from a run
    "distributed.worker.profile.enabled": False,
    "distributed.admin.tick.interval": "1s",
    "distributed.admin.system-monitor.interval": "5s",
    "distributed.worker.memory.monitor-interval": "1s",
}
"""Scheduler and process settings of the campaign's own LocalCluster.

The last four quiet what the worker, nanny and scheduler processes do between
tasks: Dask's statistical profiler samples the running task every 10 ms, the
event loop ticks every 20 ms, the system monitor runs every 0.5 s and the
memory monitor every 0.1 s, each taking the GIL from the run.  Together they
made a run 1.05-1.08x slower on two workers (the first 60 default fields of our
controller, ``make campaign-throughput-bench``: 165 runs/min with Dask's
defaults, 174-179 without them); the runs' numbers do not depend on them.

No retry of a task whose worker died (it is stored as failed), and one task
per single-threaded worker at a time, so a worker's death takes only its own
task.  The local cluster's workers also start without :data:`SLOW_WORKER_ENVIRON`.
For ``--scheduler``, start ``dask scheduler`` with the same settings
(``DASK_DISTRIBUTED__SCHEDULER__ALLOWED_FAILURES=0``,
``DASK_DISTRIBUTED__SCHEDULER__WORKER_SATURATION=1.0``): with Dask's defaults
a task that kills its worker is retried three times first, and a task queued
behind it on the same worker may be marked failed with it.  Start
``dask worker`` with ``--no-nanny`` (or a nanny whose ``pre-spawn-environ``
omits ``MALLOC_TRIM_THRESHOLD_``) and with the four process settings
(``DASK_DISTRIBUTED__WORKER__PROFILE__ENABLED=False``,
``DASK_DISTRIBUTED__ADMIN__TICK__INTERVAL=1s``,
``DASK_DISTRIBUTED__ADMIN__SYSTEM_MONITOR__INTERVAL=5s``,
``DASK_DISTRIBUTED__WORKER__MEMORY__MONITOR_INTERVAL=1s``) for the same speed per run.
"""


LOCAL_START_METHOD = "fork" if "fork" in multiprocessing.get_all_start_methods() and sys.platform == "linux" else "spawn"
"""How the LocalCluster's nannies start their worker processes (Dask's ``distributed.worker.multiprocessing-method``).

On Linux the workers are forked from the campaign's own process, which has
imported Python, NumPy, Dask and most of odin-cosim already; spawned, each
worker imports them again before its first task.  Measured on this project's
2-core machine (``tests/bench_campaign_throughput.py``, 40 default fields, 2
workers, three starts each): the cluster was up in 0.16-0.17 s instead of
1.9-2.7 s, and what a campaign costs beyond its runs' own time went from
3.2-4.6 s to 1.0-1.5 s; the rows are the same.  Forked workers inherit the
libraries' thread pools as configured in this process, so each one limits
them to one thread itself (:class:`SingleThreadPlugin`).  Elsewhere (macOS,
Windows), where forking a process with threads is not safe or not possible,
the workers are spawned.  Workers of a ``--scheduler`` cluster are whatever
``dask worker`` starts.  ``$ODIN_COSIM_WORKER_START`` (:data:`WORKER_START_ENV`)
chooses otherwise (:func:`local_start_method`).
"""
WORKER_START_ENV = "ODIN_COSIM_WORKER_START"
"""Environment variable naming how the local cluster starts its workers: ``fork``, ``spawn`` or ``forkserver``.

``spawn`` is for a campaign whose process holds what a forked child cannot use: a user's controller
module that started threads or initialized a GPU when the campaign imported it to check it."""


def local_start_method() -> str:
    """How the local cluster starts its workers: ``$ODIN_COSIM_WORKER_START``, else :data:`LOCAL_START_METHOD`.

    Raises
    ------
    InputError
        The variable names a method this platform does not have (exit 2, before the cluster starts).
    """
    from odin_cosim.errors import InputError

    named = os.environ.get(WORKER_START_ENV, "").strip().lower()
    if not named:
        return LOCAL_START_METHOD
    methods = multiprocessing.get_all_start_methods()
    if named not in methods:
        raise InputError(f"{WORKER_START_ENV}={named}: must be one of {', '.join(methods)} (or unset: {LOCAL_START_METHOD})")
    return named


TASKS_IN_FLIGHT_PER_WORKER = 4
"""Tasks submitted ahead per worker: enough that no worker waits for the client, few enough that the
client holds a handful of futures whatever the campaign's size."""
INVALID_SCENARIO = "ScenarioError"
"""How the ``error`` of a run whose scenario failed validation on the worker begins."""
BLASFEO_MISMATCH = "BlasfeoMismatch"
"""How the ``error`` of a run begins that a worker refused because its BLASFEO is not the campaign's."""
_WORKER_RECOUNT_EVERY = 50
"""Rows between two counts of a ``--scheduler`` cluster's workers (workers may join while it runs)."""
_BASE_TABLES_KEPT = 8
"""Scenario tables a process keeps (the configurations of one index share one draw)."""


@dataclass(frozen=True)
class RunTask:
    """One run of a campaign: what it takes to make its scenario, not the scenario."""

    config: str
    """Configuration name."""
    idx: int
    """Scenario index."""
    campaign: CampaignParcel
    """The campaign (:class:`~odin_cosim.verify.campaign.spec.CampaignParcel`), unpacked once per process."""
    base_toml: str | None = None
    """A folder campaign's scenario file as text (the worker may not see the client's files); None otherwise."""
    base_source: str | None = None
    """That file's name, for messages; None otherwise."""

    @property
    def scenario_toml(self) -> str:
        """The resolved scenario (what ``odin-cosim run`` replays), with the campaign's ``[requirements]``,
        made now (:func:`task_scenario`); for a scenario that fails validation, what was drawn."""
        return task_scenario(self)[0]


# ---------------------------------------------------------------- the worker process
class _WorkerState:
    """What one process keeps across tasks: the FMU file, an open plant and the last scenario tables drawn."""

    fmu_path: Path | None = None
    plant = None
    base_tables: OrderedDict = OrderedDict()
    blasfeo: tuple[str, str | None] | None = None  # the campaign's (kernel, SHA-256), set by BlasfeoPlugin

    @classmethod
    def use_fmu(cls, path: Path) -> None:
        if cls.fmu_path != path:
            cls.drop_plant()
            cls.fmu_path = path

    @classmethod
    def get_plant(cls):
        if cls.plant is None:
            from odin_cosim.fmu.plant import Plant

            if cls.fmu_path is None:
                from odin_cosim.fmu.build import ensure_fmu

                cls.fmu_path = ensure_fmu()
            cls.plant = Plant(cls.fmu_path)
        return cls.plant

    @classmethod
    def base_table(cls, task: RunTask, spec) -> dict:
        """Scenario ``task.idx``'s table before a configuration, drawn once for the configurations of an
        index that reach this process (the caller copies it before changing it)."""
        key = (task.campaign.key, task.idx)
        table = cls.base_tables.get(key)
        if table is None:
            table = tomllib.loads(task.base_toml) if task.base_toml is not None else spec.base_table(task.idx)
            cls.base_tables[key] = table
            while len(cls.base_tables) > _BASE_TABLES_KEPT:
                cls.base_tables.popitem(last=False)
        return table

    @classmethod
    def drop_plant(cls) -> None:
        if cls.plant is not None:
            try:
                cls.plant.close()
            finally:
                cls.plant = None


try:  # the plugin base class; the serial executor does not need distributed
    from distributed.diagnostics.plugin import WorkerPlugin as _WorkerPluginBase
except ImportError:  # pragma: no cover - distributed is a dependency
    _WorkerPluginBase = object


class FMUPlugin(_WorkerPluginBase):
    """Ships the plant FMU to every Dask worker as bytes and points the worker's plant at it.

    Parameters
    ----------
    fmu_bytes : bytes
        The ``.fmu`` archive.
    """

    def __init__(self, fmu_bytes: bytes) -> None:
        if not isinstance(fmu_bytes, bytes) or not fmu_bytes:
            raise TypeError("fmu_bytes must be the non-empty bytes of an .fmu archive")
        self.fmu_bytes = fmu_bytes
        self.digest = hashlib.sha256(fmu_bytes).hexdigest()
        self.name = f"odin-cosim-fmu-{self.digest[:16]}"

    def setup(self, worker=None) -> None:
        """Write the FMU into the worker's local directory (once per content) and use it."""
        root = Path(getattr(worker, "local_directory", None) or tempfile.gettempdir())
        folder = root / f"odin-fmu-{self.digest[:16]}"
        folder.mkdir(parents=True, exist_ok=True)
        target = folder / "ODIN.fmu"
        if not target.is_file() or hashlib.sha256(target.read_bytes()).hexdigest() != self.digest:
            atomic_write_bytes(target, self.fmu_bytes)
        _WorkerState.use_fmu(target)

    def teardown(self, worker=None) -> None:
        """Close the worker's plant."""
        _WorkerState.drop_plant()


class SingleThreadPlugin(_WorkerPluginBase):
    """Limits the BLAS and OpenMP thread pools of every Dask worker process to one thread.

    A worker runs one task at a time and the campaign has a worker per core,
    so a library's pool of threads only competes with the other workers.
    Dask's nanny asks for one thread through the environment it spawns a
    worker with (``OMP_NUM_THREADS`` and the like), which a library reads when
    it is loaded; a forked worker (:data:`LOCAL_START_METHOD`) inherits
    libraries loaded already (NumPy's OpenBLAS started a thread per core), so
    the limit is set again here, with threadpoolctl, in each worker process.
    """

    name = "odin-cosim-single-thread"

    def setup(self, worker=None) -> None:
        """Set every loaded BLAS and OpenMP library to one thread (for the rest of the process)."""
        from threadpoolctl import threadpool_limits

        threadpool_limits(limits=1)


def _kernel_of(kernel: str, sha256: str | None) -> str:
    return kernel if sha256 is None else f"{kernel} (SHA-256 {sha256[:12]})"


class BlasfeoPlugin(_WorkerPluginBase):
    """Runs every worker's fast solver on the campaign's BLASFEO, the one the client chose.

    The builds round differently (:mod:`odin_cosim.control.blasfeo`), so the
    rows of one campaign come from one kernel: the one its store and
    ``campaign.json`` name.  A worker whose process has not loaded a BLASFEO
    yet decides again as the client did (``generic``; the Haswell build where
    its CPU and installation allow; the library the client's
    ``$ODIN_COSIM_BLASFEO`` names).  A worker that ends up on another kernel
    (no AVX2, no installed library, one loaded before) runs no task: each of
    its rows is failed with an error that starts with :data:`BLASFEO_MISMATCH`,
    and :func:`run_dask` refuses a ``--scheduler`` cluster whose workers at the
    start are on another kernel.

    Parameters
    ----------
    choice : odin_cosim.control.blasfeo.BlasfeoChoice
        The client's choice.
    """

    name = "odin-cosim-blasfeo"

    def __init__(self, choice) -> None:
        self.choice = choice

    def setup(self, worker=None) -> None:
        """Decide this worker's BLASFEO as the client did, unless its fast solver has loaded one already."""
        from odin_cosim.control import blasfeo

        solver = sys.modules.get("odin_cosim.control.fast_solver")
        if solver is None or solver.loaded_blasfeo() is None:
            os.environ[blasfeo.BLASFEO_ENV] = self.choice.setting
            blasfeo.blasfeo_choice.cache_clear()
        _WorkerState.blasfeo = (self.choice.kernel, self.choice.sha256)


def blasfeo_mismatch() -> str | None:
    """Why this process may not run the campaign's tasks (its BLASFEO is another), or None."""
    if _WorkerState.blasfeo is None:
        return None
    from odin_cosim.control.blasfeo import blasfeo_choice

    solver = sys.modules.get("odin_cosim.control.fast_solver")
    loaded = solver.loaded_blasfeo() if solver is not None else None
    mine = loaded if loaded is not None else blasfeo_choice()
    if (mine.kernel, mine.sha256) == _WorkerState.blasfeo:
        return None
    return (f"this worker's fast solver runs BLASFEO {_kernel_of(mine.kernel, mine.sha256)} ({mine.reason}), "
            f"the campaign's rows are BLASFEO {_kernel_of(*_WorkerState.blasfeo)}'s (the builds round differently)")


class UserFilesPlugin(_WorkerPluginBase):
    """Ships the files of the users' controllers (Python modules, controller FMUs) to workers of a remote scheduler.

    Each worker writes every file into its local directory (once per content)
    and notes it with :func:`odin_cosim.files.register_shipped_file`: a task's
    scenario names the file by the client's absolute path, and the worker
    imports or opens its own copy.  A module that imports its neighbours or its
    package needs them installed on the workers; a LocalCluster (the same
    machine) reads the files from their paths and needs no plugin.

    Parameters
    ----------
    files : dict of str to bytes
        The client's absolute path of each file, and its bytes.
    """

    def __init__(self, files: dict[str, bytes]) -> None:
        if not isinstance(files, dict) or not all(isinstance(v, bytes) for v in files.values()):
            raise TypeError("files must map absolute paths to the bytes of each file")
        self.files = dict(files)
        digest = hashlib.sha256()
        for path in sorted(self.files):
            digest.update(path.encode() + b"\0" + hashlib.sha256(self.files[path]).digest())
        self.digest = digest.hexdigest()
        self.name = f"odin-cosim-user-files-{self.digest[:16]}"

    def setup(self, worker=None) -> None:
        """Write each file into the worker's local directory (under a folder of its content) and register the copy."""
        from odin_cosim.files import register_shipped_file

        root = Path(getattr(worker, "local_directory", None) or tempfile.gettempdir())
        for original, data in self.files.items():
            folder = root / f"odin-user-{hashlib.sha256(data).hexdigest()[:16]}"
            folder.mkdir(parents=True, exist_ok=True)
            target = folder / Path(original).name
            if not target.is_file() or target.read_bytes() != data:
                atomic_write_bytes(target, data)
            register_shipped_file(original, target)


def _worker_id() -> str:
    return f"{socket.gethostname()}:{os.getpid()}"


def task_scenario(task: RunTask) -> tuple[str, str | None]:
    """Make the task's scenario here: ``(its TOML text, None)``, or ``(what was drawn, the message)``
    when it fails validation.

    Scenario ``task.idx`` of the campaign is a pure function of the campaign and the index (for random
    fields, of ``(seed, idx)``): the same text on every worker, in any order.
    """
    from odin_cosim.errors import ScenarioError

    spec = task.campaign.spec()
    try:
        base = _WorkerState.base_table(task, spec)
    except ScenarioError as exc:
        return spec.invalid_text(task.config, task.idx, None, str(exc)), str(exc)
    try:
        return spec.scenario_text(task.config, task.idx, base=base, where=task.base_source), None
    except ScenarioError as exc:
        return spec.invalid_text(task.config, task.idx, base, str(exc)), str(exc)


def _scenario_or_note(task: RunTask) -> str:
    """The task's scenario text, or a comment saying why it could not be made (never raises)."""
    try:
        return task_scenario(task)[0]
    except Exception as exc:  # noqa: BLE001 - a fault boundary: the row of a failed run is stored whatever happened
        return f"# Campaign run {task.config}/{task.idx}: its scenario could not be made: {type(exc).__name__}: {exc}\n"


def failed_row(
    task: RunTask, message: str, *, worker: str | None = None, wall_s: float | None = None, scenario_toml: str | None = None,
) -> dict:
    """The row of a run that did not complete (its vehicle and obstacle count read from its scenario).

    ``scenario_toml`` is the scenario's text when the caller has it; otherwise it is made here.
    """
    if scenario_toml is None:
        scenario_toml = _scenario_or_note(task)
    try:
        table = tomllib.loads(scenario_toml)
        vehicle, n_obstacles = table.get("vehicle"), len(table.get("obstacles", []))
    except (tomllib.TOMLDecodeError, TypeError, AttributeError):
        vehicle = n_obstacles = None
    return {
        "config": task.config,
        "idx": task.idx,
        "status": "failed",
        "scenario_toml": scenario_toml,
        "error": message,
        "worker": worker,
        "wall_s": wall_s,
        "vehicle": vehicle,
        "n_obstacles": n_obstacles,
    }


def _finite_or_none(value):
    if value is None:
        return None
    value = float(value)
    return value if math.isfinite(value) else None


def _stored_metrics(metrics: dict) -> dict:
    """The run's metrics that the store keeps, as column values (a non-finite number as None)."""
    from odin_cosim.cosim.metric_definitions import METRICS, STORED_KEYS

    row = {}
    for key in STORED_KEYS:
        kind = METRICS[key].kind
        row[key] = _finite_or_none(metrics.get(key)) if kind is float else kind(metrics.get(key))
    return row


def _outcome(result) -> dict:
    """The row's measured columns: the run's own metrics (judged against the scenario's requirements,
    which are the campaign's), its loop time and whether it failed."""
    from odin_cosim.cosim.metrics import columns_of
    from odin_cosim.cosim.results import STATE_COLUMNS

    frame = result.trajectory
    metrics = result.metrics
    scenario = result.scenario
    if frame.empty:
        raise RuntimeError(f"the run recorded no step: {(result.error or {}).get('message', 'no state was measured')}")
    states = columns_of(frame, STATE_COLUMNS)
    n_steps = max(len(frame) - 1, 1)
    # the closed loop: the controller (its warm-up solve before t = 0 included) and the plant steps
    loop_s = (
        float(metrics.get("warm_up_s", 0.0))
        + float(metrics.get("controller_s", 0.0))
        + float(metrics.get("master_overhead_us_per_step", 0.0)) * n_steps * 1e-6
    )
    row = {
        **_stored_metrics(metrics),
        "vehicle": scenario.vehicle,
        "n_obstacles": len(scenario.obstacles),
        "loop_s": loop_s,
    }
    if metrics.get("stl"):  # the [requirements.stl] formulas: the store's stl table
        row["stl"] = {name: dict(entry) for name, entry in metrics["stl"].items()}
    problems = []
    if result.fmu_error:
        problems.append(f"FMU error: {result.fmu_error}")
    if result.error is not None and result.error.get("kind") == "controller_error":
        problems.append(f"controller error: {result.error.get('message')}")
    bad = ~np.all(np.isfinite(states), axis=1)
    if bad.any():
        k = int(np.argmax(bad))
        problems.append(f"non-finite state at t = {float(frame['time'].iloc[k]):.2f} s")
    row["status"] = "failed" if problems else "ok"
    row["error"] = "; ".join(problems) or None
    return row


def execute_task(task: RunTask) -> dict:
    """Run one task in this process and return its row (never raises for a failing run)."""
    from odin_cosim.cosim.master import run_scenario
    from odin_cosim.cosim.loading import scenario_from_dict

    start = time.perf_counter()
    worker = _worker_id()
    text = None
    try:
        refused = blasfeo_mismatch()
        if refused is not None:
            return failed_row(task, f"{BLASFEO_MISMATCH}: {refused}", worker=worker, wall_s=time.perf_counter() - start)
        text, problem = task_scenario(task)
        if problem is not None:
            LOG.warning("campaign run %s/%s: invalid scenario: %s", task.config, task.idx, problem)
            return failed_row(task, f"{INVALID_SCENARIO}: {problem}", worker=worker,
                              wall_s=time.perf_counter() - start, scenario_toml=text)
        # the run reads its scenario back from the text the store keeps, as a replay of it does
        scenario = scenario_from_dict(tomllib.loads(text), source=f"<campaign run {task.config}/{task.idx}>")
        result = run_scenario(scenario, plant=_WorkerState.get_plant())
        row = {"config": task.config, "idx": task.idx, "scenario_toml": text, **_outcome(result)}
        if row["status"] != "ok":
            _WorkerState.drop_plant()  # an FMU in its error state is not reused
    except Exception as exc:  # noqa: BLE001 - a fault boundary: any run error is recorded, the campaign goes on
        _WorkerState.drop_plant()
        LOG.warning("campaign run %s/%s failed: %s", task.config, task.idx, exc)
        return failed_row(task, f"{type(exc).__name__}: {exc}", worker=worker, wall_s=time.perf_counter() - start,
                          scenario_toml=text)
    wall = time.perf_counter() - start
    row["worker"] = worker
    row["wall_s"] = wall
    row["overhead_ms"] = max(wall - row["loop_s"], 0.0) * 1e3
    return row


# ---------------------------------------------------------------- executors
def _bar(total: int, desc: str, progress: bool):
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit="run", disable=not progress, dynamic_ncols=True, mininterval=0.5)


def run_serial(
    tasks: Iterable[RunTask],
    on_row: Callable[[dict], None],
    *,
    fmu_path: Path | None = None,
    progress: bool = False,
    desc: str = "campaign",
    task_function: Callable[[RunTask], dict] = execute_task,
    total: int | None = None,
) -> None:
    """Run every task in this process, in order, handing each row to ``on_row`` as it completes.

    ``tasks`` is consumed one at a time (a generator makes none ahead); ``total`` sizes the progress
    bar (default ``len(tasks)``).
    """
    if total is None:
        tasks = list(tasks)
        total = len(tasks)
    if fmu_path is not None:
        _WorkerState.use_fmu(Path(fmu_path))
    failed = 0
    with _bar(total, desc, progress) as bar:
        for task in tasks:
            row = task_function(task)
            failed += row.get("status") != "ok"
            on_row(row)
            bar.update(1)
            bar.set_postfix(done=bar.n, failed=failed, refresh=False)


def _row_of(fut, task: RunTask) -> dict:
    """The row of a completed future (released here): the task's own, or a failed one the client makes."""
    from distributed.scheduler import KilledWorker

    if fut.status == "finished":
        row = fut.result()
    else:
        exc = fut.exception()
        if isinstance(exc, KilledWorker):
            message = f"KilledWorker: the worker process died while running this task ({exc})"
        else:
            message = f"{type(exc).__name__}: {exc}"
        row = failed_row(task, message)  # the client makes this run's scenario, for its row and failing/ file
    fut.release()
    return row


def run_dask(
    tasks: Iterable[RunTask],
    on_row: Callable[[dict], None],
    *,
    fmu_bytes: bytes,
    workers: int | None = None,
    scheduler: str | None = None,
    security=None,
    progress: bool = False,
    desc: str = "campaign",
    task_function: Callable[[RunTask], dict] = execute_task,
    connect_timeout_s: float = 30.0,
    total: int | None = None,
    user_files: dict[str, bytes] | None = None,
) -> int:
    """Run the tasks on Dask distributed; returns the number of workers seen.

    At most :data:`TASKS_IN_FLIGHT_PER_WORKER` tasks per worker are submitted ahead (counting the
    workers as they join): ``tasks`` is consumed as runs complete, so a generator makes each task
    just before it is submitted and the client holds a few futures, not one per run.

    Parameters
    ----------
    tasks : iterable of RunTask
    on_row : callable
        Called in this process with each row as it arrives (the store writes it).
    fmu_bytes : bytes
        The plant FMU, shipped to every worker by :class:`FMUPlugin`.
    workers : int, optional
        Size of the LocalCluster to start (process workers, one thread each).
    scheduler : str, optional
        Address of a running scheduler (``tcp://host:port`` or ``tls://host:port``) instead of a LocalCluster.
    security : distributed.security.Security, optional
        The TLS security of the connection to ``scheduler`` (None: plain TCP).
    progress : bool
        Show a progress bar with done/failed counts and ETA.
    task_function : callable
        What a worker runs per task (default :func:`execute_task`).
    connect_timeout_s : float
        How long to wait for the scheduler.
    total : int, optional
        Tasks ``tasks`` yields, for the progress bar (default ``len(tasks)``).
    user_files : dict of str to bytes, optional
        The files of the users' controllers, shipped to the workers of a remote
        ``scheduler`` by :class:`UserFilesPlugin` (a LocalCluster reads them from their paths).
    """
    import dask
    from distributed import Client, LocalCluster, as_completed
    from odin_cosim.control.blasfeo import blasfeo_choice
    from odin_cosim.errors import InputError

    if (workers is None) == (scheduler is None):
        raise ValueError("give exactly one of workers= and scheduler=")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise ValueError(f"workers={workers!r} must be an integer >= 1")
    if total is None:
        tasks = list(tasks)
        total = len(tasks)
    cluster = None
    local = {"distributed.nanny.pre-spawn-environ": _worker_environ()}
    if scheduler is None:
        local["distributed.worker.multiprocessing-method"] = local_start_method()
    with dask.config.set({**DASK_CONFIG, **local}):
        if scheduler is not None:
            try:
                client = Client(scheduler, timeout=connect_timeout_s, security=security)
            except (OSError, TimeoutError, ValueError) as exc:
                raise InputError(f"--scheduler {scheduler}: cannot connect to the Dask scheduler: {exc}") from None
        else:
            with warnings.catch_warnings():
                # no dashboard is asked for; Dask still warns when another process holds its port 8787
                warnings.filterwarnings("ignore", message="Port .* is already in use", category=UserWarning)
                # Python 3.12+ warns at every fork of a process with threads (the client's event loop); the
                # workers are forked before any task, and run single-threaded (LOCAL_START_METHOD)
                warnings.filterwarnings("ignore", message=".*use of fork\\(\\) may lead to deadlocks", category=DeprecationWarning)
                cluster = LocalCluster(
                    n_workers=workers,
                    threads_per_worker=1,
                    processes=True,
                    dashboard_address=None,
                    silence_logs=logging.ERROR,
                )
            client = Client(cluster)
        try:
            client.register_plugin(SingleThreadPlugin())
            client.register_plugin(BlasfeoPlugin(blasfeo_choice()))
            client.register_plugin(FMUPlugin(fmu_bytes))
            if scheduler is not None and user_files:
                client.register_plugin(UserFilesPlugin(user_files))
            if scheduler is not None:
                try:
                    client.wait_for_workers(1, timeout=connect_timeout_s)
                except TimeoutError:
                    raise InputError(f"--scheduler {scheduler}: no worker joined within {connect_timeout_s:g} s") from None
            if scheduler is not None:  # workers of another machine may not have this one's BLASFEO
                refused = {address: why for address, why in client.run(blasfeo_mismatch).items() if why is not None}
                if refused:
                    address, why = sorted(refused.items())[0]
                    raise InputError(
                        f"--scheduler {scheduler}: {len(refused)} worker(s) cannot run this campaign's BLASFEO; "
                        f"worker {address}: {why}. Give every worker the same (e.g. ODIN_COSIM_BLASFEO=generic "
                        "for this command and the workers)"
                    )
            seen = len(client.scheduler_info(n_workers=-1).get("workers", {}))
            token = hashlib.sha256(f"{time.time_ns()}-{os.getpid()}".encode()).hexdigest()[:10]
            pending = iter(tasks)
            by_key: dict[str, RunTask] = {}
            running = as_completed()

            def submit_up_to(window: int) -> None:
                while len(by_key) < window:
                    task = next(pending, None)
                    if task is None:
                        return
                    key = f"odin-run-{token}-{task.config}-{task.idx}"
                    by_key[key] = task
                    running.add(client.submit(task_function, task, key=key, pure=False, retries=0))

            slots = max(seen, workers or 1)
            submit_up_to(TASKS_IN_FLIGHT_PER_WORKER * slots)
            failed = 0
            with _bar(total, desc, progress) as bar:
                for fut in running:
                    row = _row_of(fut, by_key.pop(fut.key))
                    failed += row.get("status") != "ok"
                    on_row(row)
                    bar.update(1)
                    bar.set_postfix(done=bar.n, failed=failed, refresh=False)
                    if scheduler is not None and bar.n % _WORKER_RECOUNT_EVERY == 0:
                        seen = max(seen, len(client.scheduler_info(n_workers=-1).get("workers", {})))
                        slots = max(seen, 1)
                    submit_up_to(TASKS_IN_FLIGHT_PER_WORKER * slots)
            return seen
        finally:
            client.close()
            if cluster is not None:
                cluster.close()

