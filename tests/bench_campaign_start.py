"""How long a huge campaign takes to store its first row, and how much memory its client holds meanwhile.

A benchmark, not a test (``make campaign-start-bench``; pytest does not collect it): it writes a
campaign file of the default random fields with ``--runs`` fields (default 1,000,000) x our
controller and paper mode, starts ``odin-cosim campaign FILE --workers 2`` in a subprocess, and
interrupts it (SIGINT, as Ctrl-C does) once the first row is in the SQLite store; then it does
the same for ``--resume``, which skips the stored rows.  It prints, for each start, the seconds
from the command's start to its first stored row and the client process's peak resident memory
(``VmHWM``: the scheduler of the local cluster runs in it; the worker processes are not counted).

    .venv/bin/python tests/bench_campaign_start.py                    # this checkout
    .venv/bin/python tests/bench_campaign_start.py --code /other/checkout --timeout 120

``--code`` runs another checkout's odin_cosim (PYTHONPATH), e.g. to compare with an older one;
a start that stores no row within ``--timeout`` seconds is reported with the memory it held by then.
``--prefill N`` marks fields 1 to N-1 of both configurations stored (rows of no run, written into
the benchmark's own temporary database) before ``--resume``, so the resume reads and skips them.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sqlite3
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
CAMPAIGN = """# written by tests/bench_campaign_start.py: the default random fields, ours vs paper mode
name = "start-bench"
seed = 7
runs = {runs}
[fields]
[requirements]
min_clearance_m = 0.2
[[configs]]
name = "ours"
[[configs]]
name = "paper"
mode = "paper"
"""
POLL_S = 0.05


def _status_kb(pid: int, field: str) -> int | None:
    """A ``/proc/PID/status`` field in kB (None once the process is gone)."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith(field + ":"):
                return int(line.split()[1])
    except (FileNotFoundError, ProcessLookupError):
        return None
    return None


def _stored(db: Path) -> int:
    if not db.exists():
        return 0
    try:
        with sqlite3.connect(f"file:{db}?mode=ro", uri=True, timeout=1) as con:
            return int(con.execute("SELECT COUNT(*) FROM runs").fetchone()[0])
    except sqlite3.OperationalError:  # not created yet, or locked for a moment
        return 0


def prefill(db: Path, fields: int) -> int:
    """Store placeholder rows of fields 1 .. fields-1 under both configurations (what --resume skips)."""
    with sqlite3.connect(db) as con:
        con.executemany(
            "INSERT OR IGNORE INTO runs (config, idx, status, scenario_toml, error) VALUES (?, ?, 'failed', '', 'bench')",
            ((config, i) for i in range(1, fields) for config in ("ours", "paper")),
        )
        return int(con.execute("SELECT COUNT(*) FROM runs").fetchone()[0])


def start_once(code: Path, campaign: Path, out: Path, *, workers: int, resume: bool, timeout_s: float) -> dict:
    """Start the campaign, wait for a new stored row, interrupt it; the numbers of that start."""
    db = out / "campaign.db"
    before = _stored(db)
    cmd = [sys.executable, "-m", "odin_cosim.cli", "campaign", str(campaign), "--workers", str(workers),
           "--out", str(out), "--no-progress", *(["--resume"] if resume else [])]
    env = {**os.environ, "PYTHONPATH": str(code)}
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, env=env, cwd=out.parent, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, start_new_session=True)
    first_row_s = None
    peak_kb = 0
    try:
        while proc.poll() is None and time.perf_counter() - t0 < timeout_s:
            peak_kb = max(peak_kb, _status_kb(proc.pid, "VmHWM") or 0)
            if _stored(db) > before:
                first_row_s = time.perf_counter() - t0
                break
            time.sleep(POLL_S)
        peak_kb = max(peak_kb, _status_kb(proc.pid, "VmHWM") or 0)
        rss_kb = _status_kb(proc.pid, "VmRSS")
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)  # the client: it stops its cluster and keeps the stored rows
        try:
            _, err = proc.communicate(timeout=120)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            _, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=30)
    return {
        "resume": resume,
        "first_row_s": first_row_s,
        "client_peak_rss_mb": peak_kb / 1024,
        "client_rss_mb_at_stop": None if rss_kb is None else rss_kb / 1024,
        "stored_before": before,
        "stored_after": _stored(db),
        "exit_code": proc.returncode,
        "stderr_tail": err.strip().splitlines()[-3:] if err else [],
    }


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark; prints one line per start and the JSON of both."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=1_000_000, help="random fields of the campaign (default 1,000,000)")
    parser.add_argument("--workers", type=int, default=2, help="local workers (default 2)")
    parser.add_argument("--code", type=Path, default=REPO, help="the checkout whose odin_cosim runs (default this one)")
    parser.add_argument("--timeout", type=float, default=300.0, help="seconds to wait for a first row (default 300)")
    parser.add_argument("--prefill", type=int, default=0, help="fields marked stored before --resume (default 0)")
    parser.add_argument("--json", type=Path, default=None, help="also write the numbers to this file")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="odin-start-bench-") as tmp:
        campaign = Path(tmp) / "start-bench.toml"
        campaign.write_text(CAMPAIGN.format(runs=args.runs), encoding="utf-8")
        out = Path(tmp) / "out"
        results = []
        for resume in (False, True):
            if resume and args.prefill > 1:
                t0 = time.perf_counter()
                stored = prefill(out / "campaign.db", args.prefill)
                print(f"prefilled: {stored:,} rows stored before --resume ({time.perf_counter() - t0:.0f} s)", flush=True)
            r = start_once(args.code.resolve(), campaign, out, workers=args.workers, resume=resume, timeout_s=args.timeout)
            results.append(r)
            when = "no row" if r["first_row_s"] is None else f"first row after {r['first_row_s']:.1f} s"
            print(f"{'--resume' if resume else 'fresh   '}: {args.runs:,} fields x 2 configurations, --workers {args.workers}: "
                  f"{when} (timeout {args.timeout:g} s), client peak RSS {r['client_peak_rss_mb']:.0f} MB, "
                  f"rows stored {r['stored_before']} -> {r['stored_after']}, exit {r['exit_code']}", flush=True)
            if r["first_row_s"] is None:
                break
    doc = {"runs": args.runs, "workers": args.workers, "prefill": args.prefill, "code": str(args.code), "cores": os.cpu_count(),
           "load_average": os.getloadavg(), "starts": results}
    print(json.dumps(doc, indent=2))
    if args.json is not None:
        args.json.write_text(json.dumps(doc, indent=2) + "\n", encoding="utf-8")
    return 0 if all(r["first_row_s"] is not None for r in results) else 1


if __name__ == "__main__":
    sys.exit(main())
