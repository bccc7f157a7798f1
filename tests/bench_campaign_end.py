"""How long the end of a huge finished campaign takes, and how much memory its client holds.

A benchmark, not a test (``make campaign-end-bench``; pytest does not collect it).  It writes a
campaign file (the default random fields, our controller and paper mode, one STL formula and an
``[acceptance]`` gate) and a store of ``--fields`` finished fields x 2 configurations of rows as
workers return them (:mod:`odin_cosim.verify.campaign.synthetic`: real scenario texts, padded to
``--toml-bytes``, plausible metrics with failed runs, failing runs and STL results).  Then it runs
``odin-cosim campaign FILE --resume --junit FILE`` on it in a child process: nothing is left to
run, so what it times is the end of a campaign (the stored pairs read, the verdicts, campaign.json,
campaign.html, the JUnit XML and a scenario file per failing run).  It prints the child's wall
time and peak resident memory (``ru_maxrss``), the files it wrote and a digest of campaign.json
(without the keys of the moment) so two checkouts can be compared on the same store:

    .venv/bin/python tests/bench_campaign_end.py --fields 100000 --dir /tmp/end-100k --code . --code /other/checkout
    .venv/bin/python tests/bench_campaign_end.py                      # 1,000,000 fields, this checkout

``--dir`` keeps the store (and reuses it when it holds the same campaign); without it, a
temporary folder is used and removed.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import shutil
import sqlite3
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
CAMPAIGN = """# written by tests/bench_campaign_end.py: the default random fields, ours vs paper mode
name = "end-bench"
seed = 7
runs = {runs}
[fields]
[requirements]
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
VOLATILE = ("started", "git_revision", "versions", "host", "db", "wall_s", "runs_per_min", "workers", "campaign")
"""campaign.json keys left out of the digest (the moment, the machine, the checkout, the paths)."""


def _stored(db: Path) -> int:
    if not db.exists():
        return 0
    with sqlite3.connect(f"file:{db}?mode=ro", uri=True) as con:
        try:
            return int(con.execute("SELECT COUNT(*) FROM runs").fetchone()[0])
        except sqlite3.OperationalError:
            return 0


def make_store(folder: Path, fields: int, toml_bytes: int | None) -> dict:
    """The campaign file and its filled store in ``folder`` (reused when it is the same campaign, full)."""
    sys.path.insert(0, str(REPO))
    from odin_cosim.verify.campaign.spec import load_campaign
    from odin_cosim.verify.campaign.synthetic import fill_store

    campaign = folder / "end-bench.toml"
    text = CAMPAIGN.format(runs=fields)
    db = folder / "out" / "campaign.db"
    spec_of = folder / "store.json"
    wanted = {"campaign": text, "toml_bytes": toml_bytes, "rows": 2 * fields}
    if campaign.exists() and spec_of.exists() and json.loads(spec_of.read_text()) == wanted and _stored(db) == 2 * fields:
        return {"reused": True, "campaign": campaign, "db": db, "write_s": None}
    shutil.rmtree(folder / "out", ignore_errors=True)
    campaign.write_text(text, encoding="utf-8")
    spec = load_campaign(campaign)
    t0 = time.perf_counter()

    def tell(n):
        if n % 200_000 < 2 * 10_000:
            print(f"  store: {n:,} rows ({time.perf_counter() - t0:.0f} s)", file=sys.stderr, flush=True)

    fill_store(db, spec, fields, toml_bytes=toml_bytes, progress=tell)
    spec_of.write_text(json.dumps(wanted), encoding="utf-8")
    return {"reused": False, "campaign": campaign, "db": db, "write_s": time.perf_counter() - t0}


def end_once(code: Path, campaign: Path, out: Path) -> dict:
    """``odin-cosim campaign --resume`` of the stored campaign in a child process with ``code``'s odin_cosim."""
    for name in ("campaign.json", "campaign.html", "campaign.xml"):
        (out / name).unlink(missing_ok=True)
    shutil.rmtree(out / "failing", ignore_errors=True)
    cmd = [sys.executable, "-c", "import sys; from odin_cosim.cli import main; sys.exit(main(sys.argv[1:]))",
           "campaign", str(campaign), "--resume", "--workers", "2", "--out", str(out), "--no-progress",
           "--junit", str(out / "campaign.xml")]
    env = {**os.environ, "PYTHONPATH": str(code)}
    with tempfile.TemporaryFile() as log:
        t0 = time.perf_counter()
        proc = subprocess.Popen(cmd, env=env, cwd=out.parent, stdout=log, stderr=subprocess.STDOUT)
        _, status, usage = os.wait4(proc.pid, 0)
        wall = time.perf_counter() - t0
        proc.returncode = os.waitstatus_to_exitcode(status)
        log.seek(0)
        tail = log.read().decode(errors="replace").strip().splitlines()[-4:]
    doc_path = out / "campaign.json"
    digest = None
    if doc_path.exists():
        doc = json.loads(doc_path.read_text())
        kept = {k: v for k, v in doc.items() if k not in VOLATILE}
        digest = hashlib.sha256(json.dumps(kept, sort_keys=True).encode()).hexdigest()[:16]
    failing = out / "failing"
    return {
        "code": str(code), "wall_s": wall, "peak_rss_mb": usage.ru_maxrss / 1024, "exit_code": proc.returncode,
        "failing_files": sum(1 for _ in failing.iterdir()) if failing.exists() else 0,
        "html_mb": (out / "campaign.html").stat().st_size / 1e6 if (out / "campaign.html").exists() else None,
        "campaign_json_digest": digest, "output_tail": tail,
    }


def main(argv: list[str] | None = None) -> int:
    """Write (or reuse) the store, run the end of the campaign once per ``--code``; print the numbers."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--fields", type=int, default=1_000_000, help="fields of the campaign, x 2 configurations (default 1,000,000)")
    parser.add_argument("--toml-bytes", type=int, default=3000,
                        help="pad each scenario text to about this size (default 3000; 0: the real ~1.5 kB texts)")
    parser.add_argument("--dir", type=Path, default=None, help="keep the campaign and its store here (reused if the same)")
    parser.add_argument("--code", type=Path, action="append", default=None,
                        help="a checkout whose odin_cosim runs the end (repeatable; default this one)")
    parser.add_argument("--json", type=Path, default=None, help="also write the numbers to this file")
    args = parser.parse_args(argv)
    tmp = None
    folder = args.dir
    if folder is None:
        tmp = tempfile.TemporaryDirectory(prefix="odin-end-bench-")
        folder = Path(tmp.name)
    try:
        folder.mkdir(parents=True, exist_ok=True)
        made = make_store(folder, args.fields, args.toml_bytes or None)
        size_gb = made["db"].stat().st_size / 1e9
        print(f"store: {2 * args.fields:,} rows, {size_gb:.2f} GB"
              + (" (reused)" if made["reused"] else f", written in {made['write_s']:.0f} s"), flush=True)
        results = []
        for code in args.code or [REPO]:
            r = end_once(code.resolve(), made["campaign"], made["db"].parent)
            results.append(r)
            print(f"end of campaign with {r['code']}: {r['wall_s']:.1f} s, peak RSS {r['peak_rss_mb']:.0f} MB, exit {r['exit_code']}, "
                  f"{r['failing_files']:,} failing files, campaign.html {r['html_mb'] or 0:.1f} MB, "
                  f"campaign.json digest {r['campaign_json_digest']}", flush=True)
        doc = {"fields": args.fields, "rows": 2 * args.fields, "toml_bytes": args.toml_bytes, "db_gb": size_gb,
               "store_write_s": made["write_s"], "cores": os.cpu_count(), "load_average": os.getloadavg(), "ends": results}
        print(json.dumps(doc, indent=2))
        if args.json is not None:
            args.json.write_text(json.dumps(doc, indent=2) + "\n", encoding="utf-8")
        return 0 if all(r["exit_code"] in (0, 1) for r in results) else 1
    finally:
        if tmp is not None:
            tmp.cleanup()


if __name__ == "__main__":
    sys.exit(main())
