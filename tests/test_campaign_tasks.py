"""Campaign tasks: scenarios made where and when they run, a bounded window of tasks, resume from the stored pairs.

A task names (campaign, configuration, index); the worker makes the scenario, so the client makes none
before its first row whatever the campaign's size, and a field that fails validation is a failed row
of its own.  The rows are those of scenarios made in the client (as before tasks were lazy).
"""

from __future__ import annotations

import contextlib
import pickle
import sqlite3
import sys
from pathlib import Path

import pytest

from odin_cosim.cli import main
from odin_cosim.verify.campaign import spec as spec_module
from odin_cosim.verify.campaign import store as store_module
from odin_cosim.verify.campaign.executor import (
    INVALID_SCENARIO, RunTask, _WorkerState, failed_row, run_dask, run_serial, task_scenario,
)
from odin_cosim.verify.campaign.runner import iter_tasks, run_campaign
from odin_cosim.verify.campaign.spec import load_campaign
from odin_cosim.verify.campaign.store import COLUMNS, WALL_CLOCK_COLUMNS, DoneRuns, RunStore, read_done
from campaign_helpers import TINY_FIELDS

COMPARED = [c for c, _ in COLUMNS if c not in WALL_CLOCK_COLUMNS]

# 2 short fields x 2 configurations; "wide" keeps 0.6 m from obstacles, and field 1 of seed 13 starts
# within 0.6 m of one: that run's scenario fails validation (field 0 is valid, so the file loads)
SMALL = """
name = "small"
seed = 13
runs = 2
""" + TINY_FIELDS + """[requirements]
min_clearance_m = 0.2
[[configs]]
name = "ours"
[[configs]]
name = "wide"
d_safe = 0.6
"""


def _table(db: Path) -> list[tuple]:
    with sqlite3.connect(db) as con:
        return con.execute(f"SELECT {', '.join(COMPARED)} FROM runs ORDER BY config, idx").fetchall()


@pytest.fixture(scope="module")
def small(tmp_path_factory, fmu_path):
    """The small campaign run serially: its file, its table and its rows."""
    folder = tmp_path_factory.mktemp("small")
    path = folder / "small.toml"
    path.write_text(SMALL, encoding="utf-8")
    out = folder / "out"
    rc = main(["campaign", str(path), "--workers", "1", "--out", str(out), "--no-progress"])
    return {"file": path, "out": out, "db": out / "campaign.db", "rc": rc, "table": _table(out / "campaign.db")}


@contextlib.contextmanager
def _counted_makings():
    """Count, in this process, the random fields drawn and the scenarios made."""
    counts = {"fields": 0, "scenarios": 0}
    draw, make = spec_module.random_field, spec_module.CampaignSpec.scenario

    def counted_draw(*args, **kwargs):
        counts["fields"] += 1
        return draw(*args, **kwargs)

    def counted_make(self, *args, **kwargs):
        counts["scenarios"] += 1
        return make(self, *args, **kwargs)

    spec_module.random_field = counted_draw
    spec_module.CampaignSpec.scenario = counted_make
    try:
        yield counts
    finally:
        spec_module.random_field = draw
        spec_module.CampaignSpec.scenario = make


class _StopAfter(KeyboardInterrupt):
    """Raised by the store after some rows, as a Ctrl-C between two rows would be."""


@contextlib.contextmanager
def _interrupt_after(rows: int, seen: list):
    """Make RunStore.add interrupt the campaign once ``rows`` rows are stored; ``seen`` gets what was made by each."""
    add = store_module.RunStore.add

    def add_then_stop(self, row):
        stored = add(self, row)
        seen.append(row)
        if len(seen) >= rows:
            raise _StopAfter
        return stored

    store_module.RunStore.add = add_then_stop
    try:
        yield
    finally:
        store_module.RunStore.add = add


# ---------------------------------------------------------------- what a task carries
def test_tasks_carry_the_campaign_not_a_scenario(small):
    spec = load_campaign(small["file"]).with_runs(1_000_000)
    with _counted_makings() as counts:
        tasks = iter_tasks(spec)
        first = [next(tasks) for _ in range(6)]
    assert counts == {"fields": 0, "scenarios": 0}
    assert [(t.config, t.idx) for t in first] == [("ours", 0), ("wide", 0), ("ours", 1), ("wide", 1), ("ours", 2), ("wide", 2)]
    assert len({id(t.campaign) for t in first}) == 1  # one parcel, packed once
    assert len(pickle.dumps(first[0])) < 8_000
    assert "[path]" not in pickle.dumps(first[0]).decode("latin-1")
    skip = DoneRuns()
    skip.add("ours", 0)
    skip.add("wide", 0)
    skip.add("ours", 1)
    assert [(t.config, t.idx) for t in list(iter_tasks(spec.with_runs(2), skip))] == [("wide", 1)]


def test_the_rows_are_those_of_scenarios_made_in_the_client(small):
    """The worker's scenario text is the one the client made before tasks were lazy (spec.scenarios_at's)."""
    spec = load_campaign(small["file"])
    with sqlite3.connect(small["db"]) as con:
        stored = dict(((c, i), t) for c, i, t in con.execute("SELECT config, idx, scenario_toml FROM runs WHERE status = 'ok'"))
    assert len(stored) == 3
    for (config, idx), text in stored.items():
        scenario = spec.scenario(spec.config_named(config), idx).replace(requirements=spec.requirements)
        assert text.split("\n", 2)[2] == scenario.to_toml()
    assert RunTask("ours", 1, spec.parcel()).scenario_toml == stored[("ours", 1)]


def test_the_client_makes_no_scenario_before_its_first_row_of_a_million_field_campaign(small, tmp_path):
    spec = load_campaign(small["file"]).with_runs(1_000_000)
    _WorkerState.base_tables.clear()  # nothing drawn before
    seen: list = []
    with _counted_makings() as counts, _interrupt_after(1, seen), pytest.raises(_StopAfter):
        run_campaign(spec, out=tmp_path / "out", workers=1)
    # serially the client is the worker: it made the first run's scenario, and no other
    assert counts == {"fields": 1, "scenarios": 1}
    assert [(r["config"], r["idx"], r["status"]) for r in seen] == [("ours", 0, "ok")]
    with sqlite3.connect(tmp_path / "out" / "campaign.db") as con:
        assert con.execute("SELECT COUNT(*) FROM runs").fetchone()[0] == 1


# ---------------------------------------------------------------- a field that fails validation where it runs
def test_a_field_that_fails_validation_is_a_failed_row_not_a_crash(small, tmp_path, capsys):
    assert small["rc"] == 1  # a failed run rejects the campaign; nothing exited 2
    with sqlite3.connect(small["db"]) as con:
        con.row_factory = sqlite3.Row
        rows = {(r["config"], r["idx"]): dict(r) for r in con.execute("SELECT * FROM runs")}
    assert sorted(rows) == [("ours", 0), ("ours", 1), ("wide", 0), ("wide", 1)]
    invalid = rows[("wide", 1)]
    assert invalid["status"] == "failed"
    assert invalid["error"].startswith(f"{INVALID_SCENARIO}: {small['file']}: configs[1].start.position")
    assert "within controller.d_safe = 0.6" in invalid["error"]
    drawn = load_campaign(small["file"]).base_table(1)
    assert (invalid["vehicle"], invalid["n_obstacles"]) == ("hydro", len(drawn["obstacles"]))
    assert all(rows[k]["status"] == "ok" for k in rows if k != ("wide", 1))
    # the failing file is the field drawn with the configuration: replaying it repeats the message (exit 2)
    failing = small["out"] / "failing" / "wide-00001.toml"
    assert "# Invalid: " in failing.read_text()
    rc = main(["run", str(failing), "--out", str(tmp_path / "replay")])
    err = capsys.readouterr().err
    assert rc == 2 and "within controller.d_safe = 0.6" in err and "Traceback" not in err
    html = (small["out"] / "campaign.html").read_text()
    assert "invalid scenario" in html


# ---------------------------------------------------------------- resume
def test_an_interrupted_campaign_resumes_to_the_same_rows(small, tmp_path):
    out = tmp_path / "out"
    seen: list = []
    with _interrupt_after(2, seen), pytest.raises(_StopAfter):
        run_campaign(load_campaign(small["file"]), out=out, workers=1)
    assert len(_table(out / "campaign.db")) == 2
    spec = load_campaign(small["file"])
    _WorkerState.base_tables.clear()
    with _counted_makings() as counts:
        result = run_campaign(spec, out=out, workers=1, resume=True)
    assert (result.doc["executed_runs"], result.doc["resumed_runs"]) == (2, 2)
    assert counts["scenarios"] == 2  # the stored runs' scenarios are not made again
    assert _table(out / "campaign.db") == small["table"]


def test_the_stored_pairs_are_read_as_bits(tmp_path):
    with RunStore(tmp_path / "c.db") as db:
        for config, idx in [("a", 0), ("a", 9), ("b", 3), ("a", 70_000)]:
            db.add({"config": config, "idx": idx, "status": "failed", "scenario_toml": ""})
    with contextlib.closing(sqlite3.connect(tmp_path / "c.db")) as con:
        done = read_done(con)
    assert len(done) == 4 and done
    assert ("a", 9) in done and ("a", 70_000) in done and ("b", 3) in done
    assert ("a", 3) not in done and ("b", 9) not in done and ("c", 0) not in done and ("a", 10**7) not in done
    assert done.count(["a", "b"], 10) == 3 and done.count(["a"], 70_001) == 3 and done.count(["b"], 3) == 0
    done.add("b", 3)
    assert len(done) == 4


# ---------------------------------------------------------------- a bounded window of tasks in flight
def _quick_row(task):
    """A task function that runs nothing: the row of a failed run, made without the scenario."""
    return failed_row(task, "not run", scenario_toml="# not run\n")


def _counting(tasks, pulled: list):
    for task in tasks:
        pulled.append(task)
        yield task


def test_the_serial_executor_takes_one_task_at_a_time(small):
    spec = load_campaign(small["file"]).with_runs(1_000)
    pulled, ahead = [], []

    def on_row(row):
        ahead.append(len(pulled) - len(ahead) - 1)

    run_serial(_counting(iter_tasks(spec), pulled), on_row, task_function=_quick_row, total=2_000)
    assert len(ahead) == 2_000 and max(ahead) == 0


@pytest.mark.slow  # a local cluster
def test_dask_keeps_a_few_tasks_per_worker_in_flight(small, fmu_path):
    import cloudpickle

    spec = load_campaign(small["file"]).with_runs(100)
    pulled, ahead = [], []

    def on_row(row):
        ahead.append(len(pulled) - len(ahead) - 1)

    cloudpickle.register_pickle_by_value(sys.modules[__name__])
    try:
        run_dask(_counting(iter_tasks(spec), pulled), on_row, fmu_bytes=Path(fmu_path).read_bytes(), workers=2,
                 task_function=_quick_row, total=200)
    finally:
        cloudpickle.unregister_pickle_by_value(sys.modules[__name__])
    assert len(ahead) == 200 and len(pulled) == 200
    assert max(ahead) <= 4 * 2  # TASKS_IN_FLIGHT_PER_WORKER x workers submitted ahead, never the whole campaign


_SENTINEL = "odin_cosim_test_worker_start_sentinel"
"""A module made in the test process only: a forked worker has it, a spawned one imports everything anew."""


def _with_sentinel(monkeypatch) -> None:
    import types

    monkeypatch.setitem(sys.modules, _SENTINEL, types.ModuleType(_SENTINEL))


def _process_row(task):
    """A task function that runs nothing and reports its worker process: the start and the BLAS threads."""
    from threadpoolctl import threadpool_info

    row = failed_row(task, "not run", scenario_toml="# not run\n")
    row["inherited"] = _SENTINEL in sys.modules  # put there by the test process just before the cluster started
    row["blas_threads"] = sorted({pool["num_threads"] for pool in threadpool_info()})
    return row


@pytest.mark.slow  # a local cluster
def test_local_workers_are_forked_with_one_blas_thread(small, fmu_path, monkeypatch):
    """Issue 29: the LocalCluster's workers are forked from the campaign's process on Linux (no second import of
    NumPy, Dask and odin-cosim before the first task) and limit the pools they inherit to one thread each."""
    import cloudpickle
    from odin_cosim.verify.campaign.executor import LOCAL_START_METHOD

    spec = load_campaign(small["file"])
    rows = []
    _with_sentinel(monkeypatch)
    cloudpickle.register_pickle_by_value(sys.modules[__name__])
    try:
        run_dask(iter_tasks(spec), rows.append, fmu_bytes=Path(fmu_path).read_bytes(), workers=2,
                 task_function=_process_row, total=4)
    finally:
        cloudpickle.unregister_pickle_by_value(sys.modules[__name__])
    assert len(rows) == 4
    assert all(row["blas_threads"] == [1] for row in rows), [row["blas_threads"] for row in rows]
    assert all(row["inherited"] == (LOCAL_START_METHOD == "fork") for row in rows)
    if sys.platform == "linux":
        assert LOCAL_START_METHOD == "fork"


@pytest.mark.slow  # a local cluster
def test_the_workers_can_be_spawned_instead_and_a_bad_method_is_refused(small, fmu_path, monkeypatch, tmp_path,
                                                                      capsys):
    """ODIN_COSIM_WORKER_START=spawn starts workers that import everything themselves (a user's module that
    started threads in the campaign's process); a method the platform lacks exits 2 before the cluster starts."""
    import cloudpickle
    from odin_cosim.verify.campaign.executor import WORKER_START_ENV

    monkeypatch.setenv(WORKER_START_ENV, "spawn")
    rows = []
    _with_sentinel(monkeypatch)
    cloudpickle.register_pickle_by_value(sys.modules[__name__])
    try:
        run_dask(iter_tasks(load_campaign(small["file"])), rows.append, fmu_bytes=Path(fmu_path).read_bytes(),
                 workers=2, task_function=_process_row, total=4)
    finally:
        cloudpickle.unregister_pickle_by_value(sys.modules[__name__])
    assert len(rows) == 4 and not any(row["inherited"] for row in rows)
    assert all(row["blas_threads"] == [1] for row in rows)
    monkeypatch.setenv(WORKER_START_ENV, "clone")
    out = tmp_path / "out"
    assert main(["campaign", str(small["file"]), "--workers", "2", "--out", str(out), "--no-progress"]) == 2
    assert f"{WORKER_START_ENV}=clone: must be one of " in capsys.readouterr().err
    assert not (out / "campaign.db").exists()


def test_a_worker_on_another_blasfeo_runs_no_task(small, monkeypatch):
    """A worker that joins a --scheduler cluster on another BLASFEO than the campaign's (one loaded before, no AVX2)
    stores each of its runs failed, saying why, and runs none: its rows would round differently."""
    from odin_cosim.verify.campaign.executor import BLASFEO_MISMATCH, execute_task

    monkeypatch.setattr(_WorkerState, "blasfeo", ("named", "f" * 64))
    task = next(iter(iter_tasks(load_campaign(small["file"]))))
    row = execute_task(task)
    assert row["status"] == "failed" and row["error"].startswith(f"{BLASFEO_MISMATCH}: this worker's fast solver runs BLASFEO ")
    assert "the campaign's rows are BLASFEO named (SHA-256 ffffffffffff)'s" in row["error"]
    assert row["scenario_toml"] == task.scenario_toml  # the run can be replayed elsewhere from its row


def test_grid_and_folder_tasks_make_the_scenarios_the_client_would(tmp_path):
    """A grid task carries the grid; a folder task its file's text and name, and its parcel no file list."""
    grid = tmp_path / "grid.toml"
    grid.write_text('name = "grid"\n[grid]\nbase = "paper-xy"\n"controller.d_safe" = [0.1, 0.2, 0.3]\n'
                    '"current.velocity" = [[0.0, 0.0, 0.0], [-0.1, 0.0, 0.0]]\n[[configs]]\nname = "ours"\n', encoding="utf-8")
    spec = load_campaign(grid)
    folder = tmp_path / "scenarios"
    folder.mkdir()
    for k in range(3):
        (folder / f"s{k}.toml").write_text(spec.scenario(spec.configs[0], 5 - k).to_toml(), encoding="utf-8")
    (tmp_path / "folder.toml").write_text('name = "folder"\nscenarios = "scenarios/"\n[[configs]]\nname = "paper"\nmode = "paper"\n')
    for path in (grid, tmp_path / "folder.toml"):
        spec = load_campaign(path)
        tasks = list(iter_tasks(spec))
        assert [t.idx for t in tasks] == list(range(spec.runs))
        for task in tasks:
            text, problem = task_scenario(task)
            assert problem is None
            expected = spec.scenario(spec.configs[0], task.idx).replace(requirements=spec.requirements).to_toml()
            assert text.endswith(expected)
    unpacked = tasks[0].campaign.spec()
    assert unpacked.folder.files == () and tasks[1].base_source == str(folder / "s1.toml")
    assert tasks[1].base_toml == (folder / "s1.toml").read_text()
