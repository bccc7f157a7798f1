"""The controller FMU on its own BLASFEO: its ``solve_time`` in a process with no CasADi, per kernel.

A benchmark, not a test (pytest does not collect it).  It exports a scenario's controller FMU
(``odin-cosim controller export``, cached), then for each kernel (``auto``: the Haswell build the FMU
ships where the CPU has AVX2 and FMA; ``generic``: CasADi's) runs the FMU in a new Python process
through fmpy, with nothing of odin-cosim or CasADi loaded: the recorded states of the Python closed
loop are replayed into it update by update (:func:`odin_cosim.exchange.controller_bench.record_python_updates`),
and its ``solve_time`` output is read after each.  Prints the median / p99 / max per kernel, the kernel
the FMU's log names, and the largest thrust difference between the kernels; ``--repeat`` alternates.

    .venv/bin/python tests/bench_controller_fmu_blasfeo.py                 # paper-3d, twice each
    .venv/bin/python tests/bench_controller_fmu_blasfeo.py --scenario paper-xy --repeat 3
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
_CHILD = """
import json, sys
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
fmu_path, updates = sys.argv[1], json.load(open(sys.argv[2]))
md = read_model_description(fmu_path)
fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(fmu_path), modelIdentifier="ODIN_NMPC", instanceName="bench")
fmu.instantiate(loggingOn=True, callbacks=None)
fmu.setupExperiment(startTime=0.0)
fmu.enterInitializationMode()
fmu.exitInitializationMode()
vr = {v.name: v.valueReference for v in md.modelVariables}
states = [vr[n] for n in updates["state_names"]]
currents = [vr[n] for n in ("current_x", "current_y", "current_z")]
thrusts = [vr[f"thrust_{i}"] for i in range(1, 9)]
times, commands, now = [], [], 0.0
for t, x in zip(updates["t"], updates["x"]):
    if abs(t - now) > 1e-9 * (1 + abs(t)):  # a gap (the master stopped updating): step over it
        fmu.doStep(currentCommunicationPoint=now, communicationStepSize=t - now)
    fmu.setReal(states, x)
    fmu.setReal(currents, updates["current"])
    fmu.doStep(currentCommunicationPoint=t, communicationStepSize=updates["h"])
    now = t + updates["h"]
    times.append(fmu.getReal([vr["solve_time"]])[0])
    commands.append(fmu.getReal(thrusts))
fmu.terminate()
fmu.freeInstance()
print("RESULT " + json.dumps({"solve_time": times, "thrust": commands, "casadi": "casadi" in sys.modules}))
"""


def _updates(scenario) -> dict:
    from odin_cosim.exchange.controller_bench import record_python_updates
    from odin_cosim.model.dynamics import STATE_NAMES

    updates, result = record_python_updates(scenario)
    if result.error is not None:
        raise SystemExit(f"the Python run of {scenario.name} failed: {result.error}")
    return {"t": [float(u.t) for u in updates], "x": [[float(v) for v in u.x] for u in updates],
            "state_names": list(STATE_NAMES), "current": [float(v) for v in scenario.current],
            "h": float(scenario.controller.sample_time)}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="paper-3d", help="built-in scenario or file (default paper-3d)")
    parser.add_argument("--repeat", type=int, default=2, help="starts per kernel, alternating (default 2)")
    args = parser.parse_args(argv)
    from odin_cosim.control import blasfeo
    from odin_cosim.cosim.loading import load_scenario
    from odin_cosim.exchange.controller_export import export_controller

    scenario = load_scenario(args.scenario)
    with tempfile.TemporaryDirectory(prefix="odin-fmu-blasfeo-") as tmp:
        fmu = export_controller(scenario, Path(tmp) / "fmu")
        (Path(tmp) / "updates.json").write_text(json.dumps(_updates(scenario)))
        results: dict[str, list] = {"auto": [], "generic": []}
        for _ in range(args.repeat):
            for kernel in results:
                env = {**os.environ, blasfeo.BLASFEO_ENV: kernel}
                done = subprocess.run([sys.executable, "-c", _CHILD, str(fmu), str(Path(tmp) / "updates.json")],
                                      env=env, capture_output=True, text=True, check=False)
                line = next((ln for ln in done.stdout.splitlines() if ln.startswith("RESULT ")), None)
                if done.returncode != 0 or line is None:
                    raise SystemExit(f"the FMU's process ({kernel}) failed:\n{done.stderr[-2000:]}")
                named = next((ln for ln in done.stdout.splitlines() if "BLASFEO " in ln), "")
                doc = json.loads(line[len("RESULT "):])
                if doc["casadi"]:
                    raise SystemExit("CasADi was loaded in the FMU's process: the bench would not be of the FMU alone")
                results[kernel].append((doc, named.split("BLASFEO ", 1)[-1]))
    print(f"{scenario.name}: the controller FMU in a process of its own (fmpy, no CasADi), solve_time per update")
    for kernel, starts in results.items():
        for doc, named in starts:
            ms = 1e3 * np.array(doc["solve_time"][1:])  # the first update includes the warm-up's start
            print(f"  {kernel:8s} median {np.median(ms):.3f}  p99 {np.percentile(ms, 99):.3f}  max {ms.max():.3f} ms "
                  f"({len(ms)} updates; the FMU: BLASFEO {named})")
    difference = max(float(np.max(np.abs(np.array(a[0]["thrust"]) - np.array(g[0]["thrust"]))))
                     for a, g in zip(results["auto"], results["generic"]))
    print(f"  largest thrust difference between the kernels: {difference:.3g} N")
    return 0


if __name__ == "__main__":
    sys.exit(main())
