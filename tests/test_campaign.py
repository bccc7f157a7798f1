"""Campaigns: pure scenario draws, identical tables on any executor, kill/resume, worker death, a real
Dask scheduler, exact intervals, the acceptance gate and bad campaign files."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import sqlite3
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
from scipy.stats import binomtest

from odin_cosim.cli import main
from odin_cosim.model.parameters import preset
from odin_cosim.cli.campaign import run_and_write_campaign
from odin_cosim.verify.campaign.fields import RandomFieldSettings, random_field
from odin_cosim.verify.campaign.spec import load_campaign
from odin_cosim.verify.campaign.store import COLUMNS, WALL_CLOCK_COLUMNS
from odin_cosim.verify.campaign.verdicts import campaign_verdicts, clopper_pearson
from odin_cosim.verify.currents import current_bound
from campaign_helpers import HOLD, TINY_FIELDS, write_holding

REPO = Path(__file__).resolve().parent.parent
PYTHON = sys.executable
COMPARED = [c for c, _ in COLUMNS if c not in WALL_CLOCK_COLUMNS]

# tiny fields, short runs: 3 fields x 2 configurations, one plant preset (fewer solver variants)
TINY = """
name = "tiny"
seed = 11
runs = 3
""" + TINY_FIELDS + """[requirements]
min_clearance_m = 0.2
{acceptance}
[[configs]]
name = "ours"
[[configs]]
name = "paper"
mode = "paper"
"""


def _write_campaign(folder: Path, acceptance: str = "", name: str = "tiny.toml") -> Path:
    path = folder / name
    path.write_text(TINY.format(acceptance=acceptance), encoding="utf-8")
    return path


def _table(db: Path) -> list[tuple]:
    with sqlite3.connect(db) as con:
        return con.execute(f"SELECT {', '.join(COMPARED)} FROM runs ORDER BY config, idx").fetchall()


def _env() -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(REPO) + os.pathsep + env.get("PYTHONPATH", "")
    return env


@pytest.fixture(scope="module")
def reference(tmp_path_factory, fmu_path):
    """The tiny campaign run serially in this process: the table every other executor must reproduce."""
    folder = tmp_path_factory.mktemp("reference")
    campaign = _write_campaign(folder)
    doc = run_and_write_campaign(load_campaign(campaign), out=folder / "out", workers=1)
    return {"folder": folder, "campaign": campaign, "db": folder / "out" / "campaign.db", "doc": doc,
            "table": _table(folder / "out" / "campaign.db")}


# ---------------------------------------------------------------- scenarios as a pure function of (seed, i)
def test_random_field_is_a_pure_function_of_seed_and_index():
    settings = RandomFieldSettings(max_obstacles=6)
    forward = [random_field(5, i, settings) for i in range(6)]
    backward = [random_field(5, i, settings) for i in reversed(range(6))][::-1]
    assert forward == backward
    assert len({json.dumps(f, sort_keys=True) for f in forward}) == 6  # different indices, different fields
    assert random_field(6, 0, settings) != forward[0]
    assert all(len(f["obstacles"]) <= 6 for f in forward)
    assert {f["vehicle"] for f in (random_field(1, i) for i in range(40))} == {"paper", "hydro"}


def test_random_fields_cover_the_widened_space():
    fields = [random_field(2, i) for i in range(200)]
    assert max(len(f["obstacles"]) for f in fields) >= 7
    assert any(max(abs(c) for c in f["path"]["waypoints"][0]) > 1.0 for f in fields)  # starts away from the origin
    speeds = [sum(v * v for v in f["current"]["velocity"]) ** 0.5 for f in fields]
    assert max(speeds) > 0.7  # currents up to what the thrusters hold at the path speed (0.73-0.93 m/s)
    bounds = {(f["vehicle"], f["path"]["speed"]): current_bound(preset(f["vehicle"]), path_speed=f["path"]["speed"]) for f in fields}
    assert all(s <= bounds[(f["vehicle"], f["path"]["speed"])] + 1e-3 for f, s in zip(fields, speeds))


# ---------------------------------------------------------------- the same table on every executor
@pytest.mark.slow
def test_serial_and_two_workers_give_identical_tables(reference, tmp_path):
    assert reference["doc"]["executed_runs"] == 6
    assert len(reference["table"]) == 6
    doc = run_and_write_campaign(load_campaign(reference["campaign"]), out=tmp_path / "out", workers=2)
    assert doc["workers"] == 2
    assert _table(tmp_path / "out" / "campaign.db") == reference["table"]
    with sqlite3.connect(tmp_path / "out" / "campaign.db") as con:
        workers = {w for (w,) in con.execute("SELECT worker FROM runs")}
    assert not any(w.endswith(f":{os.getpid()}") for w in workers)  # ran in the worker processes


@pytest.mark.slow  # a campaign killed and resumed
def test_kill_minus_nine_then_resume_gives_the_uninterrupted_table(reference, tmp_path):
    # the tiny campaign with a third configuration whose second run holds until the kill (scenario-major
    # order: ours/paper/holding of field 0, ours/paper of field 1, then holding's second run): the campaign
    # cannot end before the kill however slow the machine, and the resumed one runs without the hold
    campaign = tmp_path / "tiny.toml"
    campaign.write_text(reference["campaign"].read_text() + '[[configs]]\nname = "holding"\npython = "holding:factory"\n')
    write_holding(tmp_path)
    held = tmp_path / "held"
    out = tmp_path / "out"
    db = out / "campaign.db"
    cmd = [PYTHON, "-m", "odin_cosim.cli", "campaign", str(campaign), "--workers", "1", "--out", str(out), "--no-progress"]
    proc = subprocess.Popen(cmd, env={**_env(), HOLD: str(held)}, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    stored = 0
    try:
        deadline = time.monotonic() + 300
        while time.monotonic() < deadline and proc.poll() is None:
            if held.exists() and db.exists():
                try:
                    with sqlite3.connect(db, timeout=1) as con:
                        stored = con.execute("SELECT COUNT(*) FROM runs").fetchone()[0]
                except sqlite3.OperationalError:
                    stored = 0
                if stored >= 5:
                    break
            time.sleep(0.05)
        assert proc.poll() is None, "the campaign ended before it could be killed"
        os.killpg(proc.pid, signal.SIGKILL)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
    assert proc.returncode == -signal.SIGKILL
    killed_at = len(_table(db))
    assert killed_at == 5  # every run before the held one
    resumed = subprocess.run(cmd + ["--resume"], env=_env(), capture_output=True, text=True, timeout=300)
    assert resumed.returncode in (0, 1), resumed.stderr
    assert f"{9 - killed_at} run now ({killed_at} resumed)" in resumed.stdout
    assert [row for row in _table(db) if row[COMPARED.index("config")] != "holding"] == reference["table"]
    with sqlite3.connect(db) as con:
        assert con.execute("SELECT COUNT(*), COUNT(DISTINCT config || '/' || idx) FROM runs").fetchone() == (9, 9)


@contextlib.contextmanager
def _pickled_by_value():
    """Ship this module's task functions to the workers by value: they cannot import a test module."""
    import cloudpickle

    cloudpickle.register_pickle_by_value(sys.modules[__name__])
    try:
        yield
    finally:
        cloudpickle.unregister_pickle_by_value(sys.modules[__name__])


def _kill_on_ours_1(task):
    """A task function that kills its worker process on one run and runs the others normally."""
    if task.config == "ours" and task.idx == 1:
        os._exit(7)
    from odin_cosim.verify.campaign.executor import execute_task

    return execute_task(task)


@pytest.mark.slow
def test_a_task_that_kills_its_worker_is_stored_failed_and_the_campaign_completes(reference, tmp_path):
    with _pickled_by_value():
        doc = run_and_write_campaign(load_campaign(reference["campaign"]), out=tmp_path / "out", workers=2,
                           task_function=_kill_on_ours_1)
    with sqlite3.connect(tmp_path / "out" / "campaign.db") as con:
        con.row_factory = sqlite3.Row
        rows = {(r["config"], r["idx"]): dict(r) for r in con.execute("SELECT * FROM runs")}
    assert len(rows) == 6
    assert rows[("ours", 1)]["status"] == "failed"
    assert "KilledWorker" in rows[("ours", 1)]["error"]
    # a run whose worker died with the killer (its result still in that worker's memory) may be
    # stored failed beside it, but only as a KilledWorker; every other run completes as without it
    others = {k: r for k, r in rows.items() if k != ("ours", 1)}
    bystanders = {k for k, r in others.items() if r["status"] != "ok"}
    assert all("KilledWorker" in (others[k]["error"] or "") for k in bystanders)
    assert len(bystanders) <= 1
    assert doc["configs"]["ours"]["failed"] >= 1 and doc["accepted"] is False
    ref = {(r[0], r[1]): r for r in reference["table"]}
    now = {(r[0], r[1]): r for r in _table(tmp_path / "out" / "campaign.db")}
    assert all(now[k] == ref[k] for k in ref if k != ("ours", 1) and k not in bystanders)
    assert (tmp_path / "out" / "failing" / "ours-00001.toml").is_file()


def _malloc_trim_of_worker(task):
    """A task function that reports its worker's MALLOC_TRIM_THRESHOLD_ in the row's error field."""
    from odin_cosim.verify.campaign.executor import failed_row

    return failed_row(task, "MALLOC_TRIM_THRESHOLD_=" + os.environ.get("MALLOC_TRIM_THRESHOLD_", "unset"))


@pytest.mark.slow
def test_local_cluster_workers_run_without_dask_malloc_trim_threshold(reference, fmu_path):
    """Dask's nanny sets MALLOC_TRIM_THRESHOLD_=65536 by default, which slows every run; ours does not."""
    from odin_cosim.verify.campaign.runner import build_tasks
    from odin_cosim.verify.campaign.executor import run_dask

    tasks = build_tasks(load_campaign(reference["campaign"]))[:2]
    rows = []
    with _pickled_by_value():
        run_dask(tasks, rows.append, fmu_bytes=Path(fmu_path).read_bytes(), workers=2, progress=False,
                 task_function=_malloc_trim_of_worker)
    assert [r["error"] for r in rows] == ["MALLOC_TRIM_THRESHOLD_=unset"] * 2


def _wait_for(path: Path, timeout: float) -> None:
    deadline = time.monotonic() + timeout
    while not path.exists():
        if time.monotonic() > deadline:
            raise TimeoutError(f"{path} did not appear within {timeout} s")
        time.sleep(0.1)


@pytest.mark.slow
def test_a_real_scheduler_and_two_workers_run_the_campaign(reference, tmp_path, capsys, monkeypatch):
    """Two `dask worker`s, one of them started on the other BLASFEO: the workers follow the client's kernel, so
    the rows are the serial ones bit for bit; a client whose kernel the workers cannot load is refused (exit 2)."""
    from odin_cosim.control import blasfeo

    dask = str(Path(PYTHON).parent / "dask")
    env = _env()
    env["DASK_DISTRIBUTED__SCHEDULER__ALLOWED_FAILURES"] = "0"
    env["DASK_DISTRIBUTED__SCHEDULER__WORKER_SATURATION"] = "1.0"
    sched_file = tmp_path / "scheduler.json"
    procs = []
    try:
        procs.append(subprocess.Popen(
            [dask, "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard", "--scheduler-file", str(sched_file)],
            env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True))
        _wait_for(sched_file, 60)
        time.sleep(0.2)
        address = json.loads(sched_file.read_text())["address"]
        for k in range(2):
            local = tmp_path / f"worker-{k}"
            local.mkdir()
            other = "generic" if reference["doc"]["blasfeo"] != "generic" else "auto"  # worker 0 on the other kernel
            procs.append(subprocess.Popen(
                [dask, "worker", address, "--nthreads", "1", "--no-dashboard", "--local-directory", str(local)],
                env={**env, blasfeo.BLASFEO_ENV: other} if k == 0 else env, cwd=local,
                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True))
        out = tmp_path / "out"
        rc = main(["campaign", str(reference["campaign"]), "--scheduler", address, "--out", str(out), "--no-progress"])
        assert rc in (0, 1)
        assert _table(out / "campaign.db") == reference["table"]
        doc = json.loads((out / "campaign.json").read_text())
        assert doc["scheduler"] == address and doc["workers"] >= 1
        shipped = [p for k in range(2) for p in (tmp_path / f"worker-{k}").rglob("ODIN.fmu")]
        assert shipped, "the FMU did not reach the workers' local directories"
        # a BLASFEO the workers do not have (they loaded theirs in the campaign above): refused before any run
        absent = blasfeo.BlasfeoChoice(blasfeo.NAMED, str(tmp_path / "absent.so"), "0" * 64, "a test's library")
        monkeypatch.setattr(blasfeo, "blasfeo_choice", lambda: absent)
        capsys.readouterr()
        rc = main(["campaign", str(reference["campaign"]), "--scheduler", address, "--out", str(tmp_path / "refused"),
                   "--no-progress"])
        assert rc == 2
        err = capsys.readouterr().err
        assert f"--scheduler {address}: 2 worker(s) cannot run this campaign's BLASFEO" in err
        assert "the campaign's rows are BLASFEO named (SHA-256 000000000000)'s" in err and "Traceback" not in err
        assert not (tmp_path / "refused" / "campaign.db").exists()
    finally:
        for p in reversed(procs):
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGTERM)
        for p in procs:
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait(timeout=10)


# ---------------------------------------------------------------- verdicts and the gate
@pytest.mark.parametrize(("k", "n"), [(0, 1), (0, 10), (3, 10), (10, 10), (7, 1000), (0, 10000)])
def test_clopper_pearson_equals_scipy(k, n):
    ci = binomtest(k, n).proportion_ci(confidence_level=0.95, method="exact")
    assert clopper_pearson(k, n) == [ci.low, ci.high]
    if k == 0:  # the closed form of the exact upper bound with no event
        assert clopper_pearson(k, n)[1] == pytest.approx(1 - 0.025 ** (1 / n), rel=1e-9)


def test_verdicts_count_rates_and_pairs_from_rows():
    def row(config, idx, collisions=0, violations=0, goal=True, status="ok", clearance=0.5):
        return {"config": config, "idx": idx, "status": status, "collisions": collisions, "safety_violations": violations,
                "goal_reached": goal, "min_clearance_m": clearance}

    rows = [row("a", i) for i in range(8)] + [row("a", 8, collisions=3, violations=9, clearance=-0.1), row("a", 9, status="failed")]
    rows += [row("b", i, collisions=1, violations=1, clearance=-0.05) for i in range(5)] + [row("b", i) for i in range(5, 10)]
    v = campaign_verdicts(rows, ["a", "b"], 10, {"max_collision_rate": 0.9})
    a, b = v["configs"]["a"], v["configs"]["b"]
    assert (a["completed"], a["failed"], a["collisions"], a["violations"]) == (9, 1, 1, 1)
    assert a["collision_rate_ci"] == clopper_pearson(1, 9) and a["failed_ci"] == clopper_pearson(1, 10)
    assert b["collision_rate"] == 0.5 and a["min_clearance_m"] == -0.1
    collision = v["paired"][0]["outcomes"]["collision"]
    assert v["paired"][0]["fields"] == 9
    assert (collision["only_a"], collision["only_b"], collision["both"]) == (1, 5, 0)
    assert collision["only_b_idx"] == [0, 1, 2, 3, 4]
    assert v["accepted"] is False and any("failed" in r for r in v["reasons"])


def test_acceptance_gate_exit_codes(reference, tmp_path, capsys):
    # the stored table is reused: [acceptance] is not part of the campaign's fingerprint
    goal_missed = reference["doc"]["configs"]["ours"]["goal_missed_ci"]
    cases = [
        ("[acceptance]\nmax_collision_rate = 1.0\nmax_violation_rate = 1.0\nmax_goal_missed_rate = 1.0", 0),
        (f"[acceptance]\nmax_goal_missed_rate = {goal_missed[1] / 2:.6g}", 1),
        ("", 0),
    ]
    for j, (acceptance, expected) in enumerate(cases):
        out = tmp_path / f"out{j}"
        out.mkdir()
        (out / "campaign.db").write_bytes(reference["db"].read_bytes())
        campaign = _write_campaign(tmp_path, acceptance, name=f"gate{j}.toml")
        rc = main(["campaign", str(campaign), "--out", str(out), "--resume", "--workers", "1", "--no-progress"])
        captured = capsys.readouterr()
        assert rc == expected, captured
        assert "0 run now (6 resumed)" in captured.out
        doc = json.loads((out / "campaign.json").read_text())
        if acceptance:
            assert doc["accepted"] is (expected == 0)
            assert doc["verdict"] == ("accepted" if expected == 0 else "rejected")
            assert ("accepted" in captured.out.splitlines()) is (expected == 0)
        else:  # no gate: never "accepted", whatever the rates
            assert doc["accepted"] is None and doc["verdict"] == "no acceptance gate set"
            assert "no acceptance gate set" in captured.out and "accepted" not in captured.out.splitlines()
            html = (out / "campaign.html").read_text()
            assert "No acceptance gate set" in html and ">accepted<" not in html


def test_a_filled_database_needs_resume(reference, tmp_path, capsys):
    out = tmp_path / "out"
    out.mkdir()
    (out / "campaign.db").write_bytes(reference["db"].read_bytes())
    rc = main(["campaign", str(reference["campaign"]), "--out", str(out), "--workers", "1"])
    assert rc == 2
    assert "--resume" in capsys.readouterr().err
    assert sorted(p.name for p in out.iterdir() if not p.name.endswith(("-wal", "-shm"))) == ["campaign.db"]
    assert _table(out / "campaign.db") == reference["table"]



def test_a_resume_on_the_other_blasfeo_is_refused(reference, tmp_path, capsys, monkeypatch):
    """The store names the BLASFEO its runs ran on (they round differently): a resume that would run on the other
    kernel exits 2 before any run, and campaign.json names the kernel."""
    from odin_cosim.verify.campaign import runner

    stored = reference["doc"]["blasfeo"]
    assert stored in ("generic", "haswell", "named")
    out = tmp_path / "out"
    out.mkdir()
    (out / "campaign.db").write_bytes(reference["db"].read_bytes())
    other = "generic" if stored != "generic" else "haswell"
    monkeypatch.setattr(runner, "blasfeo_kernel", lambda: other)
    rc = main(["campaign", str(reference["campaign"]), "--out", str(out), "--workers", "1", "--resume"])
    assert rc == 2
    err = capsys.readouterr().err
    assert f"ran on BLASFEO {stored}" in err and other in err
    assert _table(out / "campaign.db") == reference["table"]


# ---------------------------------------------------------------- bad campaign files
_BAD = [
    ("runs = 0", "runs = 3", "runs"),
    ("max_obstacles = 3", "max_obstacles = -1", "fields.max_obstacles"),
    ("max_obstacles = 3", "max_obstacels = 3", "fields.max_obstacels"),
    ('vehicles = ["hydro"]', 'vehicles = ["submarine"]', "fields.vehicles"),
    ("min_clearance_m = 0.2", "min_clearance_m = -0.2", "requirements.min_clearance_m"),
    ('mode = "paper"', 'mode = "magic"', "configs[1].mode"),
    ('mode = "paper"', 'horizon = "long"', "configs[1].horizon"),
    ('name = "paper"', 'name = "ours"', "configs[1].name"),
    ('name = "tiny"', 'name = "tiny campaign"', "name"),
    ("[acceptance]", "[acceptance]\nmax_collision_rate = 2", "acceptance.max_collision_rate"),
    ("[acceptance]", "[acceptance]\nmax_crash_rate = 0.1", "acceptance.max_crash_rate"),
    ("[fields]", '[fields]\n[grid]\nbase = "paper-3d"', "fields and grid"),
    ("seed = 11", "seed = 11\nbogus = 1", "bogus"),
    ("runs = 3", "runs = [3", "not valid TOML"),
]


@pytest.mark.parametrize(("old", "new", "field"), _BAD, ids=[b[2] for b in _BAD])
def test_bad_campaign_files_exit_2_naming_file_and_field(tmp_path, capsys, old, new, field):
    text = TINY.format(acceptance="[acceptance]")
    if old == "runs = 0":
        text = text.replace("runs = 3", "runs = 0")
    else:
        assert old in text
        text = text.replace(old, new, 1)
    path = tmp_path / "bad.toml"
    path.write_text(text, encoding="utf-8")
    out = tmp_path / "out"
    rc = main(["campaign", str(path), "--out", str(out), "--workers", "1"])
    err = capsys.readouterr().err
    assert rc == 2
    assert str(path) in err and field in err, err
    assert "Traceback" not in err
    assert not out.exists()


def test_grid_and_folder_sources(tmp_path, capsys):
    grid = tmp_path / "grid.toml"
    grid.write_text(textwrap.dedent("""
        name = "grid"
        [grid]
        base = "paper-xy"
        "controller.d_safe" = [0.1, 0.2, 0.3]
        "current.velocity" = [[0.0, 0.0, 0.0], [-0.1, 0.0, 0.0]]
        [[configs]]
        name = "ours"
    """), encoding="utf-8")
    spec = load_campaign(grid)
    assert spec.runs == 6
    scenarios = [spec.scenarios_at(i)["ours"] for i in range(6)]
    assert [s.controller.d_safe for s in scenarios] == [0.1, 0.1, 0.2, 0.2, 0.3, 0.3]
    assert [s.current[0] for s in scenarios] == [0.0, -0.1] * 3
    folder = tmp_path / "scenarios"
    folder.mkdir()
    for k, s in enumerate(scenarios[:2]):
        (folder / f"s{k}.toml").write_text(s.to_toml(), encoding="utf-8")
    (tmp_path / "folder.toml").write_text('name = "folder"\nscenarios = "scenarios/"\n[[configs]]\nname = "paper"\nmode = "paper"\n')
    spec = load_campaign(tmp_path / "folder.toml")
    assert spec.runs == 2 and spec.scenarios_at(1)["paper"].current[0] == -0.1
    grid.write_text(grid.read_text().replace('"controller.d_safe" = [0.1, 0.2, 0.3]', '"controller.d_safe" = [0.1, -1.0]'))
    rc = main(["campaign", str(grid), "--out", str(tmp_path / "never")])
    err = capsys.readouterr().err
    assert rc == 2 and "controller.d_safe" in err and str(grid) in err
    assert not (tmp_path / "never").exists()


def test_report_json_and_failing_files(reference):
    out = reference["folder"] / "out"
    doc = json.loads((out / "campaign.json").read_text())
    for key in ("configs", "accepted", "workers", "wall_s", "runs_per_min"):
        assert key in doc
    for name in ("ours", "paper"):
        v = doc["configs"][name]
        for key in ("runs", "completed", "failed", "collisions", "collision_rate", "collision_rate_ci", "violations",
                    "violation_rate_ci", "goal_missed", "goal_missed_ci", "min_clearance_m"):
            assert key in v
        assert v["goal_missed_ci"] == clopper_pearson(v["goal_missed"], v["completed"])
    html = (out / "campaign.html").read_text()
    assert "Campaign tiny" in html and "<script src=" not in html and "Plotly.newPlot" in html
    failing = sorted((out / "failing").glob("*.toml")) if (out / "failing").exists() else []
    expected = sum(doc["configs"][c]["failed"] for c in doc["configs"])
    with sqlite3.connect(reference["db"]) as con:
        flagged = con.execute(
            "SELECT COUNT(*) FROM runs WHERE status != 'ok' OR collisions > 0 OR safety_violations > 0 OR NOT goal_reached"
        ).fetchone()[0]
    assert len(failing) == flagged >= expected
    for path in failing:  # each one is a scenario file `odin-cosim run` accepts
        from odin_cosim.scenario.definition import load_scenario

        assert load_scenario(path).name.startswith("tiny-")
        assert f"odin-cosim run {path}" in html


def test_a_failing_run_replays_from_its_scenario_file(reference):
    from odin_cosim.cosim.master import run_scenario
    from odin_cosim.scenario.definition import load_scenario

    failing = sorted((reference["folder"] / "out" / "failing").glob("ours-*.toml"))
    assert failing, "3 s at <= 0.4 m/s on legs >= 1.5 m end short of the goal: every run is listed as failing"
    path = failing[0]
    idx = int(path.stem.rsplit("-", 1)[1])
    result = run_scenario(load_scenario(path))
    with sqlite3.connect(reference["db"]) as con:
        stored = con.execute("SELECT final_error_m, min_clearance_m FROM runs WHERE config = 'ours' AND idx = ?", (idx,)).fetchone()
    assert result.metrics["final_error_m"] == pytest.approx(stored[0], abs=1e-9)
    assert result.metrics["min_clearance_m"] == pytest.approx(stored[1], abs=1e-9)
