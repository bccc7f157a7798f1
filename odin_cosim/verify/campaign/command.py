"""``odin-cosim campaign FILE [--workers N | --scheduler ADDRESS] [--runs N] [--out DIR] [--db FILE] [--resume]``.

Order of work: validate the campaign file, the options and every scenario
(exit 2 with one message, nothing written), open the store (refusing a file
of another campaign, or a filled one without ``--resume``), run what is not
stored yet (rows committed as they arrive), then compute the verdicts and
write ``campaign.json``, ``campaign.html`` and each failing run's scenario
file into DIR.  Exit code 0 when accepted, 1 when an ``[acceptance]`` bound is
exceeded or runs failed (or are missing), 2 on bad input.
"""

from __future__ import annotations

import datetime as _dt
import json
import os
import platform
import sys
import time
from pathlib import Path

from odin_cosim.errors import InputError
from odin_cosim.report.provenance import git_revision, package_versions
from odin_cosim.verify.campaign.executor import RunTask, run_dask, run_serial
from odin_cosim.verify.campaign.spec import CampaignSpec, load_campaign
from odin_cosim.verify.campaign.store import RunStore
from odin_cosim.verify.campaign.verdicts import campaign_verdicts, fmt_rate, outcome_flags

__all__ = ["campaign_command", "run_campaign", "build_tasks", "git_revision", "versions", "VERSION_PACKAGES"]

VERSION_PACKAGES = ("casadi", "fmpy", "numpy", "scipy", "dask", "distributed")
"""Distributions whose versions campaign.json and the report list."""

_FAILING_DIR = "failing"


def _scenario_text(scenario, spec: CampaignSpec, config: str, idx: int) -> str:
    if hasattr(scenario, "requirements"):  # scenario files carry [requirements] (master branch)
        scenario = scenario.replace(requirements=spec.requirements)
    header = (
        f"# Campaign {spec.name!r} (seed {spec.seed}), configuration {config!r}, scenario {idx}.\n"
        f"# Judged against [requirements] {json.dumps(spec.requirements.to_dict())}\n"
    )
    return header + scenario.to_toml()


def build_tasks(spec: CampaignSpec, skip: set[tuple[str, int]] = frozenset()) -> list[RunTask]:
    """The tasks of ``spec`` not in ``skip``, scenario-major (every configuration of scenario 0 first).

    Every scenario is built and validated here, in the client, before anything runs.
    """
    tasks = []
    for idx in range(spec.runs):
        if all((c.name, idx) in skip for c in spec.configs):
            continue
        for name, scenario in spec.scenarios_at(idx).items():
            if (name, idx) in skip:
                continue
            tasks.append(RunTask(name, idx, _scenario_text(scenario, spec, name, idx)))
    return tasks


def _check_outputs(out: Path, db: Path) -> None:
    for path, what in ((out, "--out"), (db.parent, "--db's folder")):
        probe = path
        while not probe.exists() and probe != probe.parent:
            probe = probe.parent
        if probe.exists() and not probe.is_dir():
            raise InputError(f"{what} {str(path)!r}: {str(probe)!r} is a file, not a folder")
    if db.exists() and db.is_dir():
        raise InputError(f"--db {str(db)!r} is a folder; give a file name")


def _inspect_store(db: Path, spec: CampaignSpec, resume: bool) -> set[tuple[str, int]]:
    """The stored ``(config, idx)`` pairs, read-only; refuses another campaign's file or a filled one without --resume."""
    if not db.exists():
        return set()
    import sqlite3

    try:
        probe = sqlite3.connect(f"file:{db}?mode=ro", uri=True)
        try:
            tables = {r[0] for r in probe.execute("SELECT name FROM sqlite_master WHERE type='table'")}
            done = {(c, int(i)) for c, i in probe.execute("SELECT config, idx FROM runs")} if "runs" in tables else set()
            fp = probe.execute("SELECT value FROM meta WHERE key='fingerprint'").fetchone() if "meta" in tables else None
        finally:
            probe.close()
    except sqlite3.DatabaseError as exc:
        raise InputError(f"--db {db}: not a campaign database ({exc})") from None
    if fp is not None and json.loads(fp[0]) != spec.fingerprint():
        raise InputError(
            f"{db}: holds another campaign (its name, seed, scenario source, configurations or requirements "
            f"differ from {spec.source}); choose another --out/--db"
        )
    if done and not resume:
        raise InputError(f"{db}: holds {len(done)} runs of this campaign already; pass --resume to continue it, "
                         "or choose another --out/--db")
    return done


def versions() -> dict[str, str]:
    """Versions of odin-cosim, Python and :data:`VERSION_PACKAGES` (see :mod:`odin_cosim.report.provenance`)."""
    return dict(package_versions(VERSION_PACKAGES))


def _cores() -> int:
    """Cores this process may run on (one worker each)."""
    try:
        return max(len(os.sched_getaffinity(0)), 1)
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def _write_atomic(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(text, encoding="utf-8")
    tmp.replace(path)


def _failing(rows: list[dict]) -> list[dict]:
    out = []
    for r in rows:
        if r["status"] != "ok":
            out.append({**r, "why": ["failed"]})
            continue
        why = [k for k, v in outcome_flags(r).items() if v]
        if why:
            out.append({**r, "why": why})
    return out


def run_campaign(
    spec: CampaignSpec,
    *,
    out: Path,
    db: Path | None = None,
    workers: int | None = None,
    scheduler: str | None = None,
    resume: bool = False,
    progress: bool = False,
    task_function=None,
) -> dict:
    """Run (or resume) a campaign and write its outputs; returns the campaign.json document.

    Parameters
    ----------
    spec : CampaignSpec
    out : Path
        Output folder.
    db : Path, optional
        SQLite file (default ``out / "campaign.db"``).
    workers : int, optional
        Local workers (default: one per core); 1 runs serially in this process.
    scheduler : str, optional
        Address of a running Dask scheduler (instead of ``workers``).
    resume : bool
        Continue a stored campaign (stored rows are skipped).
    progress : bool
        Show a progress bar.
    task_function : callable, optional
        What runs one task (default :func:`~odin_cosim.verify.campaign.executor.execute_task`; tests inject faults).
    """
    if workers is not None and scheduler is not None:
        raise InputError("give --workers or --scheduler, not both")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise InputError(f"--workers {workers!r} must be an integer >= 1")
    if scheduler is not None and (not isinstance(scheduler, str) or not scheduler.strip()):
        raise InputError(f"--scheduler {scheduler!r} must be an address such as tcp://host:8786")
    out = Path(out)
    db = Path(db) if db is not None else out / "campaign.db"
    _check_outputs(out, db)
    n_workers = workers if workers is not None else _cores() if scheduler is None else None

    # everything that can be refused is checked before the first file is written
    skip = _inspect_store(db, spec, resume)
    tasks = build_tasks(spec, skip)
    from odin_cosim.fmu.build import ensure_fmu

    fmu_path = ensure_fmu()
    holder: list[RunStore] = []

    def store() -> RunStore:  # opened with the first row: a scheduler that cannot be reached leaves no file
        if not holder:
            holder.append(RunStore(db))
            holder[0].set_meta("fingerprint", spec.fingerprint())
            holder[0].set_meta("campaign", spec.summary())
        return holder[0]

    def on_row(row: dict) -> None:
        store().add(row)

    try:
        extra = {} if task_function is None else {"task_function": task_function}
        started = _dt.datetime.now().astimezone()
        t0 = time.perf_counter()
        seen_workers = 1
        if tasks:
            if scheduler is None and n_workers == 1:
                run_serial(tasks, on_row, fmu_path=fmu_path, progress=progress, desc=spec.name, **extra)
            else:
                seen_workers = run_dask(
                    tasks,
                    on_row,
                    fmu_bytes=fmu_path.read_bytes(),
                    workers=None if scheduler is not None else n_workers,
                    scheduler=scheduler,
                    progress=progress,
                    desc=spec.name,
                    **extra,
                )
        run_wall = time.perf_counter() - t0
        names = [c.name for c in spec.configs]
        rows = store().rows(runs=spec.runs, configs=names)
    finally:
        if holder:
            holder[0].close()

    verdicts = campaign_verdicts(rows, names, spec.runs, spec.acceptance.limits())
    session = [r for r in rows if (r["config"], r["idx"]) not in skip]
    overheads = sorted(r["overhead_ms"] for r in session if r.get("overhead_ms") is not None)
    doc = {
        "name": spec.name,
        "seed": spec.seed,
        "runs": spec.runs,
        "configs": verdicts["configs"],
        "paired": verdicts["paired"],
        "accepted": verdicts["accepted"],
        "reasons": verdicts["reasons"],
        "workers": seen_workers if tasks else None,
        "scheduler": scheduler,
        "workers_seen": len({r["worker"] for r in session if r.get("worker")}),
        "executed_runs": len(tasks),
        "resumed_runs": sum(1 for c, i in skip if c in names and i < spec.runs),
        "wall_s": run_wall,
        "runs_per_min": (len(tasks) / run_wall * 60.0) if tasks and run_wall > 0 else None,
        "overhead_ms_median": overheads[len(overheads) // 2] if overheads else None,
        "started": started.isoformat(timespec="seconds"),
        "campaign": spec.summary(),
        "git_revision": git_revision(),
        "versions": versions(),
        "host": platform.node(),
        "db": str(db),
    }
    _write_outputs(out, spec, rows, doc)
    return doc


def _write_outputs(out: Path, spec: CampaignSpec, rows: list[dict], doc: dict) -> dict[str, Path]:
    from odin_cosim.report.campaign_report import render_campaign_report

    out.mkdir(parents=True, exist_ok=True)
    failing = _failing(rows)
    folder = out / _FAILING_DIR
    if failing:
        folder.mkdir(exist_ok=True)
    for r in failing:
        path = folder / f"{r['config']}-{r['idx']:05d}.toml"
        r["file"] = str(path)
        why = ", ".join(r["why"]) + (f" ({r['error']})" if r.get("error") else "")
        header = f"# Failing run of campaign {spec.name!r}: {why}\n# Replay: odin-cosim run {path}\n"
        _write_atomic(path, header + r["scenario_toml"])
    _write_atomic(out / "campaign.json", json.dumps(_json_safe(doc), indent=2) + "\n")
    _write_atomic(out / "campaign.html", render_campaign_report(doc, rows, failing))
    return {"json": out / "campaign.json", "html": out / "campaign.html"}


def _json_safe(value):
    import math

    if isinstance(value, dict):
        return {str(k): _json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_safe(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def _summary_lines(doc: dict) -> list[str]:
    lines = [f"{'config':<12} {'done':>6} {'failed':>6}  {'collision rate [95% CI]':<28} {'violation rate [95% CI]':<28} {'goal missed [95% CI]':<28} {'min clear':>9}"]
    for name, v in doc["configs"].items():
        mc = "-" if v["min_clearance_m"] is None else f"{v['min_clearance_m']:.3f}"
        lines.append(
            f"{name:<12} {v['completed']:>6} {v['failed']:>6}  {fmt_rate(v['collision_rate'], v['collision_rate_ci']):<28} "
            f"{fmt_rate(v['violation_rate'], v['violation_rate_ci']):<28} {fmt_rate(v['goal_missed_rate'], v['goal_missed_ci']):<28} {mc:>9}"
        )
    return lines


def campaign_command(args) -> int:
    """The ``odin-cosim campaign`` subcommand; returns the exit code."""
    spec = load_campaign(args.file)
    if args.runs is not None:
        spec = spec.with_runs(args.runs)
    out = args.out if args.out is not None else Path("reports") / spec.name
    progress = not args.no_progress and sys.stderr.isatty()
    doc = run_campaign(
        spec, out=out, db=args.db, workers=args.workers, scheduler=args.scheduler, resume=args.resume, progress=progress
    )
    print(f"campaign {spec.name}: {spec.runs} scenarios x {len(spec.configs)} configurations, "
          f"{doc['executed_runs']} run now ({doc['resumed_runs']} resumed), {doc['wall_s']:.1f} s"
          + (f", {doc['runs_per_min']:.1f} runs/min" if doc["runs_per_min"] else "")
          + (f", median {doc['overhead_ms_median']:.0f} ms per run outside the closed loop" if doc["overhead_ms_median"] is not None else ""))
    print("\n".join(_summary_lines(doc)))
    for p in doc["paired"]:
        o = p["outcomes"]
        print(f"paired {p['a']} vs {p['b']} on {p['fields']} fields: collision only {p['a']} {o['collision']['only_a']}, "
              f"only {p['b']} {o['collision']['only_b']}; violation only {p['a']} {o['violation']['only_a']}, "
              f"only {p['b']} {o['violation']['only_b']}")
    print(f"wrote {out / 'campaign.json'}, {out / 'campaign.html'}, {doc['db']}")
    if doc["accepted"]:
        print("accepted")
        return 0
    for reason in doc["reasons"]:
        print(f"not accepted: {reason}", file=sys.stderr)
    return 1
