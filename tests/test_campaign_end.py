"""The end of a campaign from the store's columns: the same verdicts, failing runs and files as from its rows.

The reference is the list-based code the campaign used before (copied here as it was: every row held
in memory); the new code reads a few numeric columns (``columns.py``) and the rows on demand
(``rows.py``).  Compared on synthetic stores with failed, invalid, failing, STL, resumed and
out-of-range rows and several configurations, on a store of a finished campaign's shape, and on a
real small campaign.
"""

from __future__ import annotations

import datetime
import itertools
import json
import os
import random
import signal
import sqlite3
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from scipy.stats import binomtest

from odin_cosim.cli import main
from odin_cosim.cli.campaign import junit_failing, run_and_write_campaign
from odin_cosim.report.campaign_report import MAX_FIGURE_RUNS, render_campaign_report
from odin_cosim.report.junit import campaign_junit
from odin_cosim.verify.campaign import runner as runner_module
from odin_cosim.verify.campaign import store as store_module
from odin_cosim.verify.campaign.columns import INVALID_PREFIX, columns_from_rows, read_columns
from odin_cosim.verify.campaign.rows import FailingRuns, StoredRows
from odin_cosim.verify.campaign.spec import load_campaign
from odin_cosim.verify.campaign.store import DoneRuns, RunStore
from odin_cosim.verify.campaign.synthetic import fill_store
from odin_cosim.verify.campaign.verdicts import clopper_pearson, columns_campaign_verdicts, outcome_flags
from campaign_helpers import TINY_FIELDS

REPO = Path(__file__).resolve().parent.parent


# ---------------------------------------------------------------- the list-based reference (the code of before)
def _ref_rate(k, n):
    return k / n if n else None


def _ref_stl_verdict(done, name):
    judged = [r["stl"][name] for r in done if name in (r.get("stl") or {})]
    idx = [r["idx"] for r in done if name in (r.get("stl") or {})]
    k = sum(not e.get("holds") for e in judged)
    finite = [(e["robustness"], i) for e, i in zip(judged, idx) if e.get("robustness") is not None]
    worst = min(finite) if finite else None
    return {"evaluated": len(judged), "violations": k, "violation_rate": _ref_rate(k, len(judged)),
            "violation_rate_ci": clopper_pearson(k, len(judged)), "min_robustness": worst[0] if worst else None,
            "worst_idx": worst[1] if worst else None}


def _ref_config_verdict(rows, planned, formulas=()):
    done = [r for r in rows if r["status"] == "ok"]
    failed = [r for r in rows if r["status"] != "ok"]
    n = len(done)
    flags = [outcome_flags(r) for r in done]
    counts = {k: sum(f[k] for f in flags) for k in ("collision", "violation", "goal_missed")}
    clearances = np.array([r["min_clearance_m"] for r in done if r.get("min_clearance_m") is not None], dtype=float)
    quantiles = {f"p{round(q * 100):g}": float(np.quantile(clearances, q)) for q in (0.0, 0.01, 0.05, 0.25, 0.5)} if clearances.size else {}
    stl = {"stl": {name: _ref_stl_verdict(done, name) for name in formulas}} if formulas else {}
    return {
        "runs": planned, "stored": len(rows), "completed": n, "failed": len(failed),
        "failed_rate": _ref_rate(len(failed), len(rows)), "failed_ci": clopper_pearson(len(failed), len(rows)),
        "collisions": counts["collision"], "collision_rate": _ref_rate(counts["collision"], n),
        "collision_rate_ci": clopper_pearson(counts["collision"], n),
        "violations": counts["violation"], "violation_rate": _ref_rate(counts["violation"], n),
        "violation_rate_ci": clopper_pearson(counts["violation"], n),
        "goal_missed": counts["goal_missed"], "goal_missed_rate": _ref_rate(counts["goal_missed"], n),
        "goal_missed_ci": clopper_pearson(counts["goal_missed"], n),
        "min_clearance_m": float(clearances.min()) if clearances.size else None,
        "clearance_quantiles": quantiles, "runs_with_obstacles": int(clearances.size), **stl,
    }


def _ref_paired_table(rows_a, rows_b, formulas=()):
    kinds = ("collision", "violation", "goal_missed") + tuple(f"stl.{name}" for name in formulas)
    a = {r["idx"]: outcome_flags(r) for r in rows_a if r["status"] == "ok"}
    b = {r["idx"]: outcome_flags(r) for r in rows_b if r["status"] == "ok"}
    common = sorted(i for i in set(a) & set(b) if all(k in a[i] and k in b[i] for k in kinds))
    out = {"fields": len(common), "outcomes": {}}
    for kind in kinds:
        only_a = [i for i in common if a[i][kind] and not b[i][kind]]
        only_b = [i for i in common if b[i][kind] and not a[i][kind]]
        both = sum(1 for i in common if a[i][kind] and b[i][kind])
        discordant = len(only_a) + len(only_b)
        p = float(binomtest(len(only_a), discordant, 0.5).pvalue) if discordant else None
        out["outcomes"][kind] = {"only_a": len(only_a), "only_b": len(only_b), "both": both,
                                 "neither": len(common) - both - discordant, "mcnemar_p": p,
                                 "only_a_idx": only_a, "only_b_idx": only_b}
    return out


_REF_LIMIT_OF = {"max_collision_rate": "collision_rate_ci", "max_violation_rate": "violation_rate_ci",
                 "max_goal_missed_rate": "goal_missed_ci", "max_failed_rate": "failed_ci"}


def _ref_campaign_verdicts(rows, configs, planned, limits, formulas=()):
    by_config = {c: [r for r in rows if r["config"] == c] for c in configs}
    verdicts = {c: _ref_config_verdict(by_config[c], planned, formulas) for c in configs}
    reasons = []
    for c, v in verdicts.items():
        if v["failed"]:
            reasons.append(f"{c}: {v['failed']} run(s) failed")
        if v["stored"] < planned:
            reasons.append(f"{c}: {planned - v['stored']} of {planned} runs missing")
        rate_limits = {key: limit for key, limit in limits.items() if key in _REF_LIMIT_OF}
        for key, limit in rate_limits.items():
            ci = v[_REF_LIMIT_OF[key]]
            if ci is None:
                reasons.append(f"{c}: no completed run to bound {key.removeprefix('max_')}")
            elif ci[1] > limit:
                reasons.append(f"{c}: {key.removeprefix('max_')} upper bound {ci[1]:.4g} > {key} = {limit:g}")
        v["gate"] = {key: (v[_REF_LIMIT_OF[key]] is not None and v[_REF_LIMIT_OF[key]][1] <= limit) for key, limit in rate_limits.items()}
        if "max_stl_violation_rate" in limits:
            limit, within = limits["max_stl_violation_rate"], True
            for name, s in v.get("stl", {}).items():
                ci = s["violation_rate_ci"]
                s["gate"] = ci is not None and ci[1] <= limit
                if ci is None:
                    reasons.append(f"{c}: no completed run to bound the violation rate of stl.{name}")
                elif ci[1] > limit:
                    reasons.append(f"{c}: stl.{name} violation rate upper bound {ci[1]:.4g} > max_stl_violation_rate = {limit:g}")
                within = within and s["gate"]
            v["gate"]["max_stl_violation_rate"] = within
    paired = []
    for ca, cb in itertools.combinations(configs, 2):
        table = _ref_paired_table(by_config[ca], by_config[cb], formulas)
        if table["fields"]:
            paired.append({"a": ca, "b": cb, **table})
    if reasons:
        verdict, accepted = "rejected", False
    elif limits:
        verdict, accepted = "accepted", True
    else:
        verdict, accepted = "no acceptance gate set", None
    return {"configs": verdicts, "paired": paired, "accepted": accepted, "verdict": verdict, "reasons": reasons}


def _ref_failing_runs(rows, folder):
    out = []
    for r in rows:
        if r["status"] != "ok":
            why = ["invalid scenario"] if (r.get("error") or "").startswith("ScenarioError:") else ["failed"]
        else:
            why = [k for k, v in outcome_flags(r).items() if v]
            if not why:
                continue
        out.append({**r, "why": why, "file": str(folder / f"{r['config']}-{r['idx']:05d}.toml")})
    return out


def _ref_session(rows, skip):
    ran = [r for r in rows if (r["config"], r["idx"]) not in skip]
    overheads = sorted(r["overhead_ms"] for r in ran if r.get("overhead_ms") is not None)
    return (overheads[len(overheads) // 2] if overheads else None), len({r["worker"] for r in ran if r.get("worker")})


# ---------------------------------------------------------------- synthetic stores
def _row(rng: random.Random, config: str, idx: int, formulas, bad: float) -> dict:
    """A row with every kind of value the store holds: failed and invalid runs, NULL metrics, ties, -0.0,
    infinite robustness (NULL), fields without obstacles, results of a formula the campaign does not name."""
    row = {"config": config, "idx": idx, "scenario_toml": f"# {config} {idx}\n" + "x = 1\n" * rng.randint(1, 30),
           "worker": rng.choice(["w:1", "w:2", "", None]), "wall_s": rng.random(), "n_obstacles": rng.choice([0, 1, 4, None])}
    roll = rng.random()
    if roll < bad / 3:
        return {**row, "status": "failed", "error": rng.choice([f"{INVALID_PREFIX} obstacle overlaps the start",
                                                                "FMU error: x", "ScenarioErrorish", None])}
    clearance = rng.choice([None, rng.uniform(-0.2, 0.6), 0.25, 0.25, -0.0, 0.0])
    row.update(status="ok", min_clearance_m=clearance, collisions=rng.choice([0, 0, 0, 2, None]),
               safety_violations=rng.choice([0, 0, 5, None]), goal_reached=rng.choice([True, True, False, None]),
               final_error_m=rng.random(), overhead_ms=rng.choice([None, rng.uniform(10, 90), 40.0]))
    stl = {}
    for name in (*formulas, "other"):
        if rng.random() < 0.9:
            robustness = rng.choice([None, rng.uniform(-1, 3), 0.5, -0.0, 0.0, -0.25])
            stl[name] = {"robustness": robustness, "holds": robustness is None or robustness >= 0 and rng.random() > bad,
                         "decided_at_s": rng.choice([None, 0.0, 1.5])}
    if stl:
        row["stl"] = stl
    return row


def _synthetic_store(db: Path, seed: int, configs, planned: int, formulas, *, bad: float = 0.3) -> None:
    """Rows of ``configs`` in a random order, some missing, some beyond ``planned`` (a campaign resumed with
    fewer runs), written by :meth:`RunStore.add` (batched as a campaign does)."""
    rng = random.Random(seed)
    pairs = [(c, i) for i in range(planned + 3) for c in configs if rng.random() < 0.85]
    rng.shuffle(pairs)
    with RunStore(db, commit_rows=7, commit_s=60.0) as store:
        if formulas:
            store.ensure_stl_table()
        for config, idx in pairs:
            store.add(_row(rng, config, idx, formulas, bad))


def _compare(db: Path, configs, planned: int, limits: dict, formulas, skip: DoneRuns, tmp: Path) -> dict:
    """Assert that the columns give what the rows gave; returns the new verdicts."""
    with RunStore(db) as store:
        rows = store.rows(runs=planned, configs=configs)
        columns = read_columns(store.connection, configs, planned, formulas)
    old = _ref_campaign_verdicts(rows, configs, planned, limits, formulas)
    new = columns_campaign_verdicts(columns, configs, planned, limits, formulas)
    assert json.dumps(new) == json.dumps(old)  # the same numbers, the same types (numpy's would not dump), in order
    held = columns_campaign_verdicts(columns_from_rows(rows, configs, planned, formulas), configs, planned, limits, formulas)
    assert json.dumps(held) == json.dumps(old)

    folder = tmp / "failing"
    failing = FailingRuns.of(db, columns, folder)
    expected = _ref_failing_runs(rows, folder)
    assert list(failing) == expected and len(failing) == len(expected)
    assert [failing[i] for i in range(-len(failing), 0)] == expected and failing[1:4] == expected[1:4]
    assert all(failing.count(c) == sum(r["config"] == c for r in expected) for c in configs)
    stored = StoredRows.of(db, columns)
    assert list(stored) == rows and len(stored) == len(rows) and stored[-1:] == rows[-1:]

    median, workers = runner_module._this_session(columns, skip)
    ref_median, ref_workers = _ref_session(rows, skip)
    assert (float(median[median.size // 2]) if median.size else None) == ref_median and workers == ref_workers

    worst = [(c, s["worst_idx"]) for c, v in new["configs"].items() for s in (v.get("stl") or {}).values()
             if s["worst_idx"] is not None]
    doc = {"name": "t", "seed": 1, "wall_s": 1.0, "configs": new["configs"],
           "campaign": {"acceptance": limits, "requirements": {}}}
    stamp = datetime.datetime(2025, 1, 1)
    assert campaign_junit(doc, failing.representatives(worst), timestamp=stamp) == campaign_junit(doc, expected, timestamp=stamp)
    return new


@pytest.mark.parametrize("seed", range(6))
def test_verdicts_from_columns_equal_the_verdicts_from_rows(tmp_path, seed):
    configs = ["ours", "paper", "wide"][: 1 + seed % 3]
    formulas = [[], ["keep_clear"], ["keep_clear", "reach"]][seed % 3]
    planned = 40 + 7 * seed
    limits = [{}, {"max_collision_rate": 0.5, "max_failed_rate": 0.2},
              {"max_stl_violation_rate": 0.4, "max_goal_missed_rate": 0.9}][(seed // 2) % 3]
    db = tmp_path / "c.db"
    _synthetic_store(db, seed, configs, planned, formulas, bad=0.05 + 0.1 * seed)
    skip = DoneRuns()
    skip.add_many(configs[0], range(0, planned, 3))  # resumed rows: not this session's
    new = _compare(db, configs, planned, limits, formulas, skip, tmp_path)
    assert any(v["failed"] for v in new["configs"].values()) or seed == 0
    if formulas:
        assert all("stl" in v for v in new["configs"].values())


def test_a_configuration_without_stored_runs_and_an_empty_store(tmp_path):
    db = tmp_path / "c.db"
    _synthetic_store(db, 9, ["ours"], 12, ["f"])
    _compare(db, ["ours", "never"], 12, {"max_collision_rate": 0.1, "max_stl_violation_rate": 0.1}, ["f"], DoneRuns(), tmp_path)
    RunStore(tmp_path / "empty.db").close()
    _compare(tmp_path / "empty.db", ["a", "b"], 5, {}, [], DoneRuns(), tmp_path)


def test_the_stored_pairs_as_a_mask():
    done = DoneRuns()
    done.add_many("a", [0, 3, 9])
    assert done.mask("a", [0, 1, 3, 9, 10, 10_000]).tolist() == [True, False, True, True, False, False]
    assert done.mask("b", [0, 1]).tolist() == [False, False] and done.mask("a", []).size == 0


# ---------------------------------------------------------------- batched commits
def test_batched_commits_keep_every_row_however_the_store_is_left(tmp_path):
    db = tmp_path / "c.db"
    store = RunStore(db, commit_rows=3, commit_s=3600.0)
    seen = lambda: sqlite3.connect(db).execute("SELECT COUNT(*) FROM runs").fetchone()[0]  # noqa: E731
    row = {"config": "a", "status": "ok", "scenario_toml": "x"}
    store.add({**row, "idx": 0})
    assert seen() == 1  # the first row is committed at once: a campaign's first row shows without waiting
    store.add({**row, "idx": 1})
    assert seen() == 1
    with pytest.raises(sqlite3.IntegrityError):
        store.add({**row, "idx": 2, "status": "maybe"})  # refused alone; the pending row stays
    assert store.add({**row, "idx": 1}) is False  # stored already (pending in this transaction)
    store.add({**row, "idx": 3, "stl": {"f": {"robustness": 1.0, "holds": True}}})
    store.add({**row, "idx": 4})
    assert seen() == 4  # three pending rows: committed
    store.add({**row, "idx": 5})
    store.close()
    assert seen() == 5 and sqlite3.connect(db).execute("SELECT COUNT(*) FROM stl").fetchone()[0] == 1


def test_a_killed_batching_client_loses_only_its_uncommitted_rows(tmp_path):
    db = tmp_path / "c.db"
    code = textwrap.dedent(f"""
        import os, signal
        from odin_cosim.verify.campaign.store import RunStore
        store = RunStore({str(db)!r}, commit_rows=10, commit_s=3600.0)
        for i in range(26):
            store.add({{"config": "a", "idx": i, "status": "ok", "scenario_toml": "x"}})
        os.kill(os.getpid(), signal.SIGKILL)
    """)
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    proc = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, timeout=120)
    assert proc.returncode == -signal.SIGKILL, proc.stderr
    with sqlite3.connect(db) as con:
        assert con.execute("PRAGMA integrity_check").fetchone() == ("ok",)
        # row 0 at once, then every 10: rows 0-20 committed, 21-25 lost (a resume runs them again)
        assert [i for (i,) in con.execute("SELECT idx FROM runs ORDER BY idx")] == list(range(21))
    assert 21 == len(store_module.read_done(sqlite3.connect(db)))


# ---------------------------------------------------------------- the end of a campaign of a finished store
CAMPAIGN = """
name = "ended"
seed = 3
runs = {runs}
""" + TINY_FIELDS + """[requirements]
min_clearance_m = 0.2
[requirements.stl]
bounded = "always (max_thrust <= 20)"
[acceptance]
max_collision_rate = 0.01
max_stl_violation_rate = 0.05
[[configs]]
name = "ours"
[[configs]]
name = "paper"
mode = "paper"
"""


def test_the_end_of_a_finished_campaign_never_holds_its_rows(tmp_path, monkeypatch, fmu_path):
    """``--resume`` of a finished campaign: nothing runs; the verdicts, files and report come from the columns
    and the failing runs read on demand (RunStore.rows, which holds every row, is never called)."""
    campaign = tmp_path / "ended.toml"
    campaign.write_text(CAMPAIGN.format(runs=1500), encoding="utf-8")
    spec = load_campaign(campaign)
    out = tmp_path / "out"
    fill_store(out / "campaign.db", spec, 1500)
    with RunStore(out / "campaign.db") as store:
        rows = store.rows(runs=1500, configs=["ours", "paper"])
    expected = _ref_campaign_verdicts(rows, ["ours", "paper"], 1500, spec.acceptance.limits(), ["bounded"])
    failing = _ref_failing_runs(rows, out / "failing")
    del rows

    def refused(*args, **kwargs):
        raise AssertionError("the end of a campaign read every row")

    monkeypatch.setattr(store_module.RunStore, "rows", refused)
    junit = tmp_path / "c.xml"
    doc = run_and_write_campaign(spec, out=out, resume=True, workers=2, junit=junit)
    assert doc["executed_runs"] == 0 and doc["resumed_runs"] == 3000
    assert json.dumps({k: doc[k] for k in expected}) == json.dumps(expected)
    files = sorted(p.name for p in (out / "failing").iterdir())
    assert files == sorted(Path(r["file"]).name for r in failing) and len(files) > 100
    first = failing[0]
    assert (out / "failing" / Path(first["file"]).name).read_text().endswith(first["scenario_toml"])
    html = (out / "campaign.html").read_text()
    hidden = sum(max(sum(r["config"] == c for r in failing) - 200, 0) for c in ("ours", "paper"))
    assert hidden and f"{hidden} more failing runs are not listed here" in html
    assert "stl.bounded" in html and junit.read_text().count("<testcase") == 2 * 3


def _report_doc(name: str, runs: int, verdicts: dict, summary: dict) -> dict:
    """A campaign.json document of ``verdicts`` (what the report reads besides them: placeholders)."""
    return {"name": name, "seed": 1, "runs": runs, **verdicts, "campaign": summary, "executed_runs": 0, "resumed_runs": 0,
            "workers": None, "scheduler": None, "workers_seen": 0, "db": "c.db", "git_revision": "-", "host": "-",
            "versions": {}, "started": "-", "wall_s": 0.0, "runs_per_min": None, "overhead_ms_median": None}


def test_a_large_campaign_report_bins_and_subsamples_and_says_so(tmp_path):
    campaign = tmp_path / "big.toml"
    runs = int(MAX_FIGURE_RUNS * 1.15)  # one field in 11 has no obstacle: > MAX_FIGURE_RUNS runs to draw
    campaign.write_text(CAMPAIGN.format(runs=runs), encoding="utf-8")
    spec = load_campaign(campaign)
    db = tmp_path / "c.db"
    fill_store(db, spec, runs)
    with RunStore(db) as store:
        columns = read_columns(store.connection, ["ours", "paper"], runs, ["bounded"])
    verdicts = columns_campaign_verdicts(columns, ["ours", "paper"], runs, {}, ["bounded"])
    doc = _report_doc("big", runs, verdicts, spec.summary())
    failing = FailingRuns.of(db, columns, tmp_path / "failing")
    html = render_campaign_report(doc, columns, failing)
    assert "the clearance histogram counts every run in 40 bins" in html and "multiple of 2" in html
    assert len(html) < 6_000_000  # not every run's numbers
    assert f"{len(failing) - 2 * 200} more failing runs are not listed here" in html


def test_a_small_report_draws_every_run_from_columns_as_from_rows(tmp_path):
    db = tmp_path / "c.db"
    _synthetic_store(db, 4, ["ours", "paper"], 30, ["keep_clear"])
    with RunStore(db) as store:
        rows = store.rows(runs=30, configs=["ours", "paper"])
        columns = read_columns(store.connection, ["ours", "paper"], 30, ["keep_clear"])
    verdicts = columns_campaign_verdicts(columns, ["ours", "paper"], 30, {}, ["keep_clear"])
    summary = {"requirements": {"min_clearance_m": 0.2, "goal_tolerance_m": 0.3, "stl": {}}, "acceptance": {},
               "source": {"kind": "fields"}, "configs": {}, "file": "c.toml"}
    doc = _report_doc("small", 30, verdicts, summary)
    failing = FailingRuns.of(db, columns, tmp_path / "failing")
    by_columns = render_campaign_report(doc, columns, failing)
    by_rows = render_campaign_report(doc, columns_from_rows(rows, ["ours", "paper"]), _ref_failing_runs(rows, tmp_path / "failing"))
    strip = lambda html: "\n".join(line for line in html.splitlines() if "Generated by" not in line)  # noqa: E731
    assert strip(by_columns) == strip(by_rows) and "bins of equal width" not in by_columns


# ---------------------------------------------------------------- a real small campaign
REAL = """
name = "real-end"
seed = 5
runs = 2
""" + TINY_FIELDS + """[requirements]
min_clearance_m = 0.2
[requirements.stl]
bounded = "always (max_thrust <= 1000)"
quick = "eventually[0:1] (goal_distance <= 0.01)"
[[configs]]
name = "ours"
[[configs]]
name = "paper"
mode = "paper"
"""


@pytest.mark.slow  # 4 closed loops of 3 s
def test_a_real_campaign_ends_as_from_its_rows(tmp_path, fmu_path, capsys):
    campaign = tmp_path / "real.toml"
    campaign.write_text(REAL, encoding="utf-8")
    out = tmp_path / "out"
    assert main(["campaign", str(campaign), "--workers", "1", "--out", str(out), "--no-progress"]) in (0, 1)
    capsys.readouterr()
    doc = json.loads((out / "campaign.json").read_text())
    new = _compare(out / "campaign.db", ["ours", "paper"], 2, {}, ["bounded", "quick"], DoneRuns(), tmp_path)
    assert json.loads(json.dumps(runner_module._json_safe(new)))["configs"] == doc["configs"]
    with RunStore(out / "campaign.db") as store:
        rows = store.rows(runs=2, configs=["ours", "paper"])
    failing = _ref_failing_runs(rows, out / "failing")
    assert sorted(p.name for p in (out / "failing").iterdir()) == sorted(Path(r["file"]).name for r in failing)
    assert doc["overhead_ms_median"] == _ref_session(rows, set())[0] and doc["workers_seen"] == 1


# ---------------------------------------------------------------- the rates that bound a campaign
def test_the_store_write_rate_stores_every_row_it_counts(tmp_path):
    from odin_cosim.verify.campaign.throughput import store_write_rate

    per_row = store_write_rate(seconds=0.2, folder=tmp_path)
    batched = store_write_rate(seconds=0.2, commit_rows=500, commit_s=0.2, folder=tmp_path)
    for r in (per_row, batched):
        assert r["rows"] > 0 and r["rows_per_s"] > 0 and 1000 < r["bytes_per_row"] < 10_000
    assert list(tmp_path.iterdir()) == []  # the measurement's store is removed


@pytest.mark.slow  # starts a LocalCluster of 2 workers
def test_the_scheduler_task_rate_stores_every_task_it_completes(fmu_path):
    from odin_cosim.verify.campaign.throughput import scheduler_task_rate

    r = scheduler_task_rate(seconds=0.5)
    assert r["tasks"] == r["stored"] > 20 and r["tasks_per_s"] > 0 and r["workers"] == 2
