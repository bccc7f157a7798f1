"""Campaign throughput of our controller on the default random fields, with 1 and with 2 workers.

A benchmark, not a test (``make campaign-throughput-bench``; pytest does not collect it): it writes a
campaign file of the default random fields (``campaigns/fields-200.toml``'s seed and fields) with our
controller only, runs the whole command ``odin-cosim campaign FILE --workers W`` in a subprocess for
each ``W`` of ``--workers`` (``--repeat`` times, alternating), and prints for each start the wall time
of the command, the campaign's own ``runs_per_min`` (from its ``campaign.json``: from the first task
to the last stored row, the cluster's start included), the median worker time per run and the
machine's conditions (load average before and after, the seconds a plain Python loop of 10^7
additions takes: a measure of how fast the machine is right now).  The rows of every start must be
identical apart from the timing columns; the benchmark says so or exits 1.

    .venv/bin/python tests/bench_campaign_throughput.py                       # 60 fields, 1 and 2 workers
    .venv/bin/python tests/bench_campaign_throughput.py --runs 200 --repeat 2 --out reports/throughput.json
    .venv/bin/python tests/bench_campaign_throughput.py --runs 100 --ceiling   # and the machine's own limit

``--floor`` runs as many tasks through the campaign's own Dask executor on two workers, each burning 0.2 s
of CPU instead of a run: its time against the ideal is what Dask itself costs (the cluster's start, the
scheduler's and client's work on the two busy cores).

``--ceiling`` also runs the same fields without Dask: in one process, then split between two processes
started together (every other field each), each warmed by one run that is not timed, ``--repeat`` times
in turn.  The median ratio is what two workers can reach on this machine at best (the cores share caches,
memory and the host's clock).
"""

from __future__ import annotations

import argparse
import json
import os
import sqlite3
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
CAMPAIGN = """# written by tests/bench_campaign_throughput.py: the default random fields, our controller alone
name = "throughput-bench"
seed = 7
runs = {runs}
[fields]
[requirements]
min_clearance_m = 0.2
[[configs]]
name = "ours"
{solver}"""
TIMING_COLUMNS = {"worker", "wall_s", "loop_s", "overhead_ms", "solve_ms_median", "solve_ms_max"}
"""Columns of a stored row that differ between starts (who ran it and how long it took)."""


def _speed_probe() -> float:
    """Seconds a plain Python loop of 10^7 additions takes (about 1.1 s on this project's 2-core machine)."""
    start = time.perf_counter()
    total = 0
    for i in range(10_000_000):
        total += i
    return time.perf_counter() - start


def _rows(db: Path) -> list[tuple]:
    """The stored rows without their timing columns, in (config, idx) order."""
    with sqlite3.connect(db) as con:
        names = [r[1] for r in con.execute("PRAGMA table_info(runs)")]
        keep = [n for n in names if n not in TIMING_COLUMNS]
        return con.execute(f"SELECT {', '.join(keep)} FROM runs ORDER BY config, idx").fetchall()


def _worker_times(db: Path) -> list[float]:
    with sqlite3.connect(db) as con:
        return [r[0] for r in con.execute("SELECT wall_s FROM runs WHERE wall_s IS NOT NULL")]


def _one_start(campaign: Path, workers: int, out: Path, env: dict) -> dict:
    load_before = os.getloadavg()
    start = time.perf_counter()
    proc = subprocess.run(
        [sys.executable, "-m", "odin_cosim.cli", "campaign", str(campaign), "--workers", str(workers), "--out", str(out)],
        env=env, capture_output=True, text=True, check=False,
    )
    wall = time.perf_counter() - start
    if proc.returncode not in (0, 1):
        raise SystemExit(f"odin-cosim campaign --workers {workers} exited {proc.returncode}:\n{proc.stderr[-2000:]}")
    doc = json.loads((out / "campaign.json").read_text())
    times = _worker_times(out / "campaign.db")
    return {
        "workers": workers,
        "runs": doc["executed_runs"],
        "command_wall_s": round(wall, 2),
        "campaign_wall_s": round(doc["wall_s"], 2),
        "runs_per_min": round(doc["runs_per_min"], 1),
        "median_worker_s_per_run": round(statistics.median(times), 3),
        "sum_worker_s": round(sum(times), 1),
        "load_before": [round(v, 2) for v in load_before],
        "load_after": [round(v, 2) for v in os.getloadavg()],
    }


_HALF = """
import sys, time
from odin_cosim.verify.campaign.executor import execute_task, run_serial
from odin_cosim.verify.campaign.runner import iter_tasks
from odin_cosim.verify.campaign.spec import load_campaign
tasks = list(iter_tasks(load_campaign(sys.argv[1])))
part, parts = int(sys.argv[2]), int(sys.argv[3])
mine = tasks[part::parts]
execute_task(mine[0])  # the first run's set-up (imports, the solver's library), as a worker's first task
start = time.perf_counter()
for task in mine[1:]:
    execute_task(task)
print(f"{len(mine) - 1} {time.perf_counter() - start:.4f}")
"""


def _ceiling(campaign: Path, env: dict, repeat: int) -> dict:
    """What this machine gives two processes at once: the campaign's runs, without Dask, in one process, then
    split between two processes started together (each warmed by one run first, not timed); ``repeat`` times,
    alternating, the medians."""
    def start(part: int, parts: int) -> subprocess.Popen:
        return subprocess.Popen([sys.executable, "-c", _HALF, str(campaign), str(part), str(parts)], env=env,
                                stdout=subprocess.PIPE, text=True)

    def runs_per_s(procs) -> float:
        counted = [proc.communicate()[0].split() for proc in procs]
        return sum(int(n) for n, _ in counted) / max(float(s) for _, s in counted)

    alone, pair = [], []
    for _ in range(repeat):
        alone.append(runs_per_s([start(0, 1)]))
        pair.append(runs_per_s([start(0, 2), start(1, 2)]))
    ratios = [b / a for a, b in zip(alone, pair)]
    return {"one_process_runs_per_min": [round(60 * v, 1) for v in alone],
            "two_processes_runs_per_min": [round(60 * v, 1) for v in pair],
            "ceiling": round(statistics.median(ratios), 3)}


def _burn(task) -> dict:
    """A task that keeps a core busy for BURN_S of CPU time and returns a row of a run's size (``--floor``)."""
    start = time.process_time()
    while time.process_time() - start < BURN_S:
        pass
    return {"config": task.config, "idx": task.idx, "status": "ok", "scenario_toml": "#" * 1600, "wall_s": BURN_S}


BURN_S = 0.2
"""CPU seconds of one ``--floor`` task (about a default field's run)."""


def _floor(campaign: Path, runs: int) -> dict:
    """The campaign's Dask executor (``run_dask``, 2 workers) on ``runs`` tasks that each burn :data:`BURN_S` of CPU:
    its wall time against the ideal ``runs * BURN_S / 2``, and the client process's CPU time meanwhile."""
    import resource

    from odin_cosim.fmu.build import ensure_fmu
    from odin_cosim.verify.campaign.executor import run_dask
    from odin_cosim.verify.campaign.runner import iter_tasks
    from odin_cosim.verify.campaign.spec import load_campaign

    def cpu() -> float:  # user + system of this process, every thread
        usage = resource.getrusage(resource.RUSAGE_SELF)
        return usage.ru_utime + usage.ru_stime

    fmu = ensure_fmu().read_bytes()
    cpu_start, start = cpu(), time.perf_counter()
    run_dask(iter_tasks(load_campaign(campaign)), lambda row: None, fmu_bytes=fmu, workers=2, total=runs,
             task_function=_burn)
    wall = time.perf_counter() - start
    return {"tasks": runs, "burn_s": BURN_S, "wall_s": round(wall, 2), "ideal_s": round(runs * BURN_S / 2, 2),
            "client_cpu_s": round(cpu() - cpu_start, 2)}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=60, help="fields (default 60)")
    parser.add_argument("--workers", type=int, nargs="+", default=[1, 2], help="worker counts (default 1 2)")
    parser.add_argument("--repeat", type=int, default=1, help="starts per worker count (default 1)")
    parser.add_argument("--solver", choices=("fast", "rti"), default="fast",
                        help="our controller's solver: the full SQP (default) or the real-time iteration")
    parser.add_argument("--out", type=Path, help="write the results as JSON here")
    parser.add_argument("--ceiling", action="store_true",
                        help="also run the fields without Dask in one process, then split between two processes "
                             "at once: the scaling this machine allows two workers")
    parser.add_argument("--floor", action="store_true",
                        help="also run as many tasks that each burn 0.2 s of CPU through the campaign's Dask executor "
                             "on 2 workers: what Dask itself costs beside the runs")
    args = parser.parse_args(argv)
    if args.runs < 1 or args.repeat < 1 or min(args.workers) < 1:
        parser.error("--runs, --repeat and --workers must be >= 1")
    env = dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    results = []
    with tempfile.TemporaryDirectory(prefix="odin-throughput-") as tmp:
        campaign = Path(tmp) / "throughput.toml"
        campaign.write_text(CAMPAIGN.format(runs=args.runs, solver="" if args.solver == "fast" else f'solver = "{args.solver}"\n'))
        reference = None
        probe_before = _speed_probe()
        for repeat in range(args.repeat):
            for workers in args.workers:
                out = Path(tmp) / f"w{workers}-{repeat}-{len(results)}"
                result = _one_start(campaign, workers, out, env)
                rows = _rows(out / "campaign.db")
                if reference is None:
                    reference = rows
                result["rows_identical"] = rows == reference
                results.append(result)
                print(f"--workers {workers}: {result['runs_per_min']:6.1f} runs/min  (campaign {result['campaign_wall_s']} s, "
                      f"command {result['command_wall_s']} s, median {result['median_worker_s_per_run']} s of worker time "
                      f"per run, load {result['load_before'][0]} -> {result['load_after'][0]}, rows identical: "
                      f"{result['rows_identical']})", flush=True)
        ceiling = _ceiling(campaign, env, args.repeat) if args.ceiling else None
        floor = _floor(campaign, args.runs) if args.floor else None
        probe_after = _speed_probe()
    by_workers = {w: statistics.median(r["runs_per_min"] for r in results if r["workers"] == w) for w in args.workers}
    print(f"machine: {os.cpu_count()} cores; a Python loop of 10^7 additions took {probe_before:.2f} s before and "
          f"{probe_after:.2f} s after")
    for w, rate in by_workers.items():
        scale = f" ({rate / by_workers[min(args.workers)]:.2f}x of {min(args.workers)} worker)" if w != min(args.workers) else ""
        print(f"median --workers {w}: {rate:.1f} runs/min{scale}")
    if ceiling is not None:
        print(f"without Dask: {ceiling['one_process_runs_per_min']} runs/min in one process, "
              f"{ceiling['two_processes_runs_per_min']} in two at once ({ceiling['ceiling']:.2f}x: what two workers "
              "can reach on this machine)")
    if floor is not None:
        print(f"Dask alone: {floor['tasks']} tasks of {floor['burn_s']} s of CPU on 2 workers took {floor['wall_s']} s "
              f"(ideal {floor['ideal_s']} s); the client process used {floor['client_cpu_s']} s of CPU meanwhile")
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps({"runs": args.runs, "solver": args.solver, "results": results, "median_runs_per_min": by_workers,
                                        "speed_probe_s": [probe_before, probe_after], "ceiling": ceiling,
                                        "floor": floor}, indent=2))
    return 0 if all(r["rows_identical"] for r in results) else 1


if __name__ == "__main__":
    sys.exit(main())
