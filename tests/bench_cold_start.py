"""Cold-start benchmark: ``odin-cosim run`` with an empty solver cache, whole command, wall time.

Runs, each in a fresh process with its own empty ``$ODIN_COSIM_CACHE``:

* ``paper-xy`` and ``paper-xy`` with 6 obstacles (a problem shape no built-in
  scenario has), with the units compiled when the package was set up
  (``make fmu``: :func:`odin_cosim.control.codegen_cache.prebuilt_objects_dir`);
* the same two without them (``ODIN_COSIM_PREBUILT=none``: everything compiled);
* ``paper-xy`` again with the cache the first run left (a warm start).

Prints one line per run (wall seconds, the CPU seconds of the run and its
compilers, the run's own set-up time) and the machine's load average before
and after, and writes the JSON to ``--out``.  On a loaded machine the wall
time grows with the load; the CPU time much less.
No assertion: the numbers are for the docs (docs/solver-cache.md).

Usage: ``python tests/bench_cold_start.py [--out FILE] [--repeat N]`` (``make cold-start-bench``).
"""

from __future__ import annotations

import argparse
import json
import os
import re
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

__all__ = ["main", "six_obstacle_scenario", "timed_run"]

ROOT = Path(__file__).resolve().parents[1]
_TIMING = re.compile(r"timing: imports ([\d.]+) s, set-up ([\d.]+) s, closed loop ([\d.]+) s, writing ([\d.]+) s")
_EXTRA_OBSTACLES = ((8.5, 9.0, 0.3), (3.0, 6.5, 0.3), (9.0, 2.0, 0.4), (0.5, 4.0, 0.3))


def six_obstacle_scenario(folder: Path) -> Path:
    """``paper-xy`` with four more obstacles off its path (6 in all), written into ``folder``."""
    text = (ROOT / "odin_cosim" / "scenario" / "builtin" / "paper-xy.toml").read_text()
    text = text.replace('name = "paper-xy"', 'name = "paper-xy-6"')
    extra = "".join(f"[[obstacles]]\ncenter = [{x}, {y}, 0.0]\nradius = {r}\n\n" for x, y, r in _EXTRA_OBSTACLES)
    path = folder / "paper-xy-6.toml"
    path.write_text(text.replace("[current]", extra + "[current]", 1))
    return path


def timed_run(scenario: str, cache: Path, out: Path, prebuilt: bool) -> dict:
    """One ``odin-cosim run`` in a new process: its wall time and its own timing split."""
    env = dict(os.environ, ODIN_COSIM_CACHE=str(cache))
    if not prebuilt:
        env["ODIN_COSIM_PREBUILT"] = "none"
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    done = subprocess.run([sys.executable, "-m", "odin_cosim.cli", "run", scenario, "--out", str(out)],
                          cwd=ROOT, env=env, capture_output=True, text=True, check=False)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    match = _TIMING.search(done.stdout)
    split = dict(zip(("imports_s", "setup_s", "loop_s", "writing_s"), map(float, match.groups()))) if match else {}
    return {"scenario": Path(scenario).stem, "prebuilt": prebuilt, "wall_s": round(wall, 2),
            "cpu_s": round(cpu, 2), "exit": done.returncode,
            **split}


def main(argv=None) -> int:
    """Run the cold starts, print them, write the JSON."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=None, help="write the JSON here")
    parser.add_argument("--repeat", type=int, default=1, help="runs of each case (the JSON keeps every one)")
    args = parser.parse_args(argv)
    load_before = os.getloadavg()
    runs = []
    with tempfile.TemporaryDirectory(prefix="odin-cold-start-") as tmp:
        folder = Path(tmp)
        six = str(six_obstacle_scenario(folder))
        for repeat in range(args.repeat):
            for prebuilt in (True, False):
                for scenario in ("paper-xy", six):
                    cache = folder / f"cache-{repeat}-{prebuilt}-{Path(scenario).stem}"
                    run = timed_run(scenario, cache, folder / "out", prebuilt)
                    runs.append(run)
                    print(f"{run['scenario']:<11} {'prebuilt units' if prebuilt else 'nothing prebuilt':<16} "
                          f"{run['wall_s']:6.2f} s wall, {run['cpu_s']:6.2f} s CPU "
                          f"(set-up {run.get('setup_s', float('nan')):.2f} s)", flush=True)
                    if scenario == "paper-xy" and prebuilt:
                        warm = timed_run(scenario, cache, folder / "out", prebuilt)
                        warm["warm"] = True
                        runs.append(warm)
                        print(f"{'paper-xy':<11} {'warm cache':<16} {warm['wall_s']:6.2f} s wall, "
                              f"{warm['cpu_s']:6.2f} s CPU (set-up {warm.get('setup_s', float('nan')):.2f} s)",
                              flush=True)
    load_after = os.getloadavg()
    print(f"load average before {load_before[0]:.2f}, after {load_after[0]:.2f} (1 min), {os.cpu_count()} cores")
    document = {"runs": runs, "load_before": load_before, "load_after": load_after, "cores": os.cpu_count()}
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(document, indent=1))
    return 0 if all(run["exit"] == 0 for run in runs) else 1


if __name__ == "__main__":
    raise SystemExit(main())
