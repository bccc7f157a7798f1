"""The benchmark behind ``odin-cosim bench``: solver speed, closed-loop quality and master overhead, as a dict.

Runs ``paper-3d``, a dense field of 8 obstacles and a suite of 20 seeded
random fields (:func:`suite_scenarios`: 4-10 obstacles near a random 3-D path;
every other field on the hydro plant with a current and a plant/model mass
and damping mismatch) closed loop with the fast solver and with the IPOPT
reference in the same process and returns one JSON-ready dict: per-step solve
time median / p95 / p99 / max (the first solve included; the controller is
warmed before t = 0), closed-loop tracking cost and its difference to
IPOPT's, minimum clearance, master + FMU overhead per communication step,
whole-run wall time and real-time factor, and the cold compile time of the
fast solver.  ``"suite"`` summarizes the random fields: the solve times pooled
over every update of every field, the worst per-field values and the largest
cost difference.

The fast solver's closed loop is run ``repeat`` times (default
:data:`FAST_REPEATS`); the runs are deterministic, so every repetition solves
the same problems (checked: the trajectories must agree in every column but
``solve_ms``), and the reported solve times are each update's minimum over the
repetitions -- the solver's own time, without the moments the machine was
busy elsewhere (a shared host slows single runs by up to 2x for seconds at a
time).  Half of the repetitions run before the scenario's IPOPT run and half
after it, a minute apart.  A spike the solver itself causes (more iterations)
is in every repetition and stays.  The first repetition's figures are reported beside
them (``single_run_solve_ms_*``).  IPOPT runs once.

Timings depend on the machine and its load; the JSON names the machine.
"""

from __future__ import annotations

import os
import platform
import tempfile
import time

import numpy as np

from odin_cosim.control.blasfeo import blasfeo_choice
from odin_cosim.cosim.metric_definitions import BENCH_KEYS
from odin_cosim.scenario.definition import load_scenario, scenario_from_dict
from odin_cosim.scenario.fields import NumpyDraws, admissible, current_velocity

__all__ = ["dense_scenario", "suite_scenarios", "bench", "per_update_minimum", "RUN_KEYS", "SUITE_SIZE", "FAST_REPEATS"]

SUITE_SIZE = 20
"""Random fields of the bench suite."""
SUITE_SEED = 2026
"""Seed of the bench suite's fields (same seed, same fields)."""
FAST_REPEATS = 4
"""Closed-loop runs of the fast solver per scenario, half before and half after its IPOPT run; solve times are per-update minima over them."""

RUN_KEYS = BENCH_KEYS
"""Keys reported for every (scenario, solver) run (defined in :mod:`odin_cosim.cosim.metric_definitions`)."""


def dense_scenario(duration: float | None = None):
    """A 10 m path through a field of 8 obstacles (4 of them on the path)."""
    obstacles = [
        ([1.5, 0.1, 0.0], 0.3),
        ([3.0, -0.9, 0.3], 0.4),
        ([3.2, 1.0, -0.2], 0.35),
        ([4.8, 0.0, 0.5], 0.45),
        ([6.3, 1.1, 0.9], 0.3),
        ([6.6, -0.9, 1.2], 0.4),
        ([8.0, 0.2, 1.5], 0.3),
        ([9.0, -1.2, 1.0], 0.5),
    ]
    data = {
        "name": "dense-8",
        "duration": 40.0 if duration is None else duration,
        "vehicle": "hydro",
        "path": {"waypoints": [[0, 0, 0], [5, 0, 0.8], [10, 0.5, 2.0]], "speed": 0.4},
        "obstacles": [{"center": c, "radius": r} for c, r in obstacles],
        "current": {"velocity": [0.05, -0.05, 0.0]},
    }
    return scenario_from_dict(data, source="<bench dense-8>")


def _random_field(draws: NumpyDraws, index: int, duration: float | None):
    """One field of the suite: a 3-D path of 3 waypoints, 4-10 spheres near it, start and goal free."""
    from odin_cosim.control.reference import ReferencePath
    from odin_cosim.model.parameters import HULL_RADIUS, preset

    waypoints = [np.zeros(3)]
    for _ in range(2):
        step = draws.normals(3)
        step[2] *= 0.4
        waypoints.append(waypoints[-1] + 3.5 * step / np.linalg.norm(step))
    waypoints = np.round(np.array(waypoints), 3)
    keep_free = (waypoints[0], waypoints[-1])
    obstacles: list[tuple[np.ndarray, float]] = []
    wanted = draws.integer(4, 10)
    for _ in range(400):
        if len(obstacles) == wanted:
            break
        radius = draws.uniform(0.2, 0.5)
        leg = draws.integer(0, 1)
        point = waypoints[leg] + draws.uniform(0.1, 0.9) * (waypoints[leg + 1] - waypoints[leg])
        center = np.round(point + draws.normals(3) * (radius + HULL_RADIUS) * 0.8, 3)
        if admissible(center, radius, keep_free, obstacles, endpoint_clearance_m=0.8, passage_m=0.9):
            obstacles.append((center, round(radius, 3)))
    hydro = index % 2 == 1
    data = {
        "name": f"field-{index:02d}",
        "duration": 1.0,
        "vehicle": "hydro" if hydro else "paper",
        "path": {"waypoints": waypoints.tolist(), "speed": 0.4},
        "obstacles": [{"center": c.tolist(), "radius": r} for c, r in obstacles],
    }
    if hydro:
        heading = draws.uniform(0, 2 * np.pi)
        data["current"] = {"velocity": current_velocity(heading, draws.uniform(0.05, 0.15))}
        base = preset("hydro")
        mass = draws.uniform(0.85, 1.15)
        damping = draws.uniform(0.8, 1.2)
        plant = {"mass": base.mass * mass, "buoyancy": base.buoyancy * mass}
        for axis in ("x", "y", "z"):
            plant[f"damping_quadratic_{axis}"] = getattr(base, f"damping_quadratic_{axis}") * damping
        data["vehicle_parameters"] = {k: round(v, 6) for k, v in plant.items()}
    sc = scenario_from_dict(data, source=f"<bench suite field {index}>")
    if duration is None:
        duration = float(np.ceil(ReferencePath.from_scenario(sc).end_time + 10.0))
    return sc.replace(duration=duration)


def suite_scenarios(*, size: int = SUITE_SIZE, seed: int = SUITE_SEED, duration: float | None = None) -> list:
    """The bench suite's random fields (deterministic in ``seed``)."""
    draws = NumpyDraws(np.random.default_rng(seed))
    return [_random_field(draws, i, duration) for i in range(size)]


def _cold_compile_s() -> float | None:
    """Build the fast solver once against an empty cache; seconds spent, None if not compiled."""
    from odin_cosim.control.controller import _tracking_problem, make_controller

    previous = os.environ.get("ODIN_COSIM_CACHE")
    with tempfile.TemporaryDirectory() as tmp:
        os.environ["ODIN_COSIM_CACHE"] = tmp
        try:
            _tracking_problem.cache_clear()
            start = time.perf_counter()
            make_controller(load_scenario("paper-3d"))
            elapsed = time.perf_counter() - start
        finally:
            _tracking_problem.cache_clear()
            if previous is None:
                os.environ.pop("ODIN_COSIM_CACHE", None)
            else:
                os.environ["ODIN_COSIM_CACHE"] = previous
    return elapsed


def per_update_minimum(trajectories) -> np.ndarray:
    """Each control update's smallest ``solve_ms`` over repeated runs of one closed loop.

    Parameters
    ----------
    trajectories : sequence of pandas.DataFrame
        ``trajectory.csv`` frames of the same scenario, run one after the other.

    Returns
    -------
    numpy.ndarray
        The minimum over the runs of every update's solve time (rows without
        an update are dropped).

    Raises
    ------
    ValueError
        When the runs differ in any column but ``solve_ms`` (then they did not
        solve the same problems and their times cannot be compared update by
        update).
    """
    if not trajectories:
        raise ValueError("trajectories is empty: at least one run is needed")
    first = trajectories[0].drop(columns="solve_ms")
    for i, other in enumerate(trajectories[1:], start=1):
        if not first.equals(other.drop(columns="solve_ms")):
            raise ValueError(f"run {i} of the same scenario differs from run 0 outside solve_ms: the closed loop is not deterministic")
    times = np.vstack([t["solve_ms"].to_numpy(dtype=float) for t in trajectories])
    updates = np.isfinite(times[0])
    return times[:, updates].min(axis=0)


def _time_keys(solve_ms: np.ndarray, prefix: str = "") -> dict:
    if not solve_ms.size:
        return {f"{prefix}solve_ms_{k}": None for k in ("median", "p95", "p99", "max")}
    return {
        f"{prefix}solve_ms_median": float(np.median(solve_ms)),
        f"{prefix}solve_ms_p95": float(np.percentile(solve_ms, 95)),
        f"{prefix}solve_ms_p99": float(np.percentile(solve_ms, 99)),
        f"{prefix}solve_ms_max": float(np.max(solve_ms)),
    }


def _pooled_keys(solve_ms: np.ndarray, prefix: str = "") -> dict:
    """Median, p99 and max of the suite's pooled solve times (no p95, unlike a single run)."""
    keys = _time_keys(solve_ms, prefix)
    del keys[f"{prefix}solve_ms_p95"]
    return keys


def _closed_loops(scenario, solver: str, count: int) -> list:
    from odin_cosim.cosim.master import run_scenario

    sc = scenario.replace(controller=scenario.controller.replace(solver=solver))
    return [run_scenario(sc) for _ in range(count)]


def _summary(results: list) -> dict:
    """The RUN_KEYS of the first run, with solve times as per-update minima over all of them."""
    result = results[0]
    out = {k: result.metrics.get(k) for k in RUN_KEYS}
    single = result.trajectory["solve_ms"].to_numpy(dtype=float)
    updates = np.isfinite(single)
    single = single[updates]
    # updates the fast solver failed and IPOPT solved (counted as solved by the metrics)
    out["ipopt_rescues"] = int(np.sum(result.trajectory["solver_status"].to_numpy()[updates] == "ok_ipopt"))
    solve_ms = per_update_minimum([r.trajectory for r in results])
    out.update(_time_keys(solve_ms))
    out["repeats"] = len(results)
    out.update(_time_keys(single, "single_run_"))
    out["_solve_ms"] = solve_ms
    out["_single_ms"] = single
    return out


def bench(*, short: bool = False, repeat: int = FAST_REPEATS) -> dict:
    """Run the benchmark; ``short`` runs 3 s of each scenario and 3 suite fields (to check the keys).

    ``repeat`` is the number of closed-loop runs of the fast solver per
    scenario (its solve times are per-update minima over them, see the
    module notes).
    """
    if isinstance(repeat, bool) or not isinstance(repeat, int) or repeat < 1:
        raise ValueError(f"repeat={repeat!r} must be an integer >= 1")
    duration = 3.0 if short else None
    base = load_scenario("paper-3d")
    scenarios = {
        "paper-3d": base if duration is None else base.replace(duration=duration),
        "dense-8": dense_scenario(duration),
    }
    out: dict = {
        "machine": {
            "python": platform.python_version(),
            "processor": platform.processor() or platform.machine(),
            "cpu_count": os.cpu_count(),
            "blasfeo": blasfeo_choice().as_dict(),  # the kernels the fast solver runs on (odin-cosim bench --blasfeo: both)
        },
        "short": short,
        "fast_repeats": repeat,
        "cold_compile_s": _cold_compile_s(),
        "scenarios": {},
    }
    suite = suite_scenarios(size=3 if short else SUITE_SIZE, duration=duration)
    pooled, pooled_single = [], []
    for name, sc in [*scenarios.items(), *((f.name, f) for f in suite)]:
        # the fast solver's repetitions on both sides of the IPOPT run (a minute apart), so that
        # one busy stretch of the machine does not cover all of them
        before = _closed_loops(sc, "fast", (repeat + 1) // 2)
        ipopt_runs = _closed_loops(sc, "ipopt", 1)
        runs = {"fast": _summary(before + _closed_loops(sc, "fast", repeat // 2)), "ipopt": _summary(ipopt_runs)}
        fast, ipopt = runs["fast"], runs["ipopt"]
        if name.startswith("field-"):
            pooled.append(fast["_solve_ms"])
            pooled_single.append(fast["_single_ms"])
        for solver in ("fast", "ipopt"):
            del runs[solver]["_solve_ms"], runs[solver]["_single_ms"]
        runs["speedup_median"] = _ratio(ipopt["solve_ms_median"], fast["solve_ms_median"])
        runs["speedup_max"] = _ratio(ipopt["solve_ms_max"], fast["solve_ms_max"])
        runs["tracking_cost_rel_diff"] = _ratio(fast["tracking_cost"] - ipopt["tracking_cost"], ipopt["tracking_cost"])
        runs["simulated_s"] = sc.duration
        runs["communication_steps"] = int(round(sc.duration / sc.communication_step))
        runs["obstacles"] = len(sc.obstacles)
        runs["vehicle"] = sc.vehicle
        out["scenarios"][name] = runs
    fields = [out["scenarios"][f.name] for f in suite]
    times = np.concatenate(pooled) if pooled else np.zeros(0)
    single = np.concatenate(pooled_single) if pooled_single else np.zeros(0)
    out["suite"] = {
        "fields": len(fields),
        "seed": SUITE_SEED,
        **_pooled_keys(times),
        "worst_field_median_ms": max(f["fast"]["solve_ms_median"] for f in fields),
        "worst_field_p99_ms": max(f["fast"]["solve_ms_p99"] for f in fields),
        "worst_field_max_ms": max(f["fast"]["solve_ms_max"] for f in fields),
        "largest_cost_rel_diff": max(abs(f["tracking_cost_rel_diff"]) for f in fields),
        "fast_solver_failures": sum(f["fast"]["solver_failures"] for f in fields),
        "fast_ipopt_rescues": sum(f["fast"]["ipopt_rescues"] for f in fields),
        "ipopt_solver_failures": sum(f["ipopt"]["solver_failures"] for f in fields),
        **_pooled_keys(single, "single_run_"),
    }
    out["plant_step_us"] = _plant_step_us()
    return out


def _ratio(a, b):
    if a is None or b is None or not np.isfinite(a) or not np.isfinite(b) or b == 0:
        return None
    return float(a / b)


def _plant_step_us(n: int = 5000) -> float:
    """Median microseconds of ``set_thrust + step + state`` through the Plant class."""
    from odin_cosim.fmu.plant import Plant
    from odin_cosim.model.parameters import preset

    samples = np.empty(n)
    u = np.full(8, 0.5)
    with Plant(None, preset("hydro")) as plant:
        for i in range(n):
            t0 = time.perf_counter()
            plant.set_thrust(u)
            plant.step(0.01)
            _ = plant.state
            samples[i] = time.perf_counter() - t0
    return float(np.median(samples) * 1e6)


LONG_RUN_SCENARIO = "paper-xy"
"""The built-in scenario :func:`long_run` stretches to a long duration."""


def long_run(duration: float = 3000.0, *, render=None) -> dict:
    """Time a long run's closed loop against the writing of its files (issue 21 item 4).

    Parameters
    ----------
    duration : float, optional
        Run length (s); the built-in :data:`LONG_RUN_SCENARIO` is run for it
        (the vehicle holds the goal after the path ends).
    render : callable, optional
        ``render(result) -> str``, the run report's HTML (the command layer
        passes :func:`odin_cosim.report.run_report.render_run_report`); timed too.

    Returns
    -------
    dict
        ``duration_s``, ``rows``, ``closed_loop_s`` (the loop's wall time),
        ``write_s`` (``trajectory.csv``, ``metrics.json``, ``scenario.toml``),
        ``trajectory_csv_bytes``, ``pandas_csv_s`` (the same text by pandas'
        own ``to_csv``, for comparison), ``report_s`` and ``report_bytes``
        (with ``render``), ``write_share`` (writing and report over the closed loop).
    """
    from odin_cosim.cosim.csv_writer import pandas_csv
    from odin_cosim.cosim.master import run_scenario

    scenario = load_scenario(LONG_RUN_SCENARIO).replace(duration=float(duration))
    result = run_scenario(scenario)
    out = {"duration_s": float(duration), "rows": int(len(result.trajectory)),
           "closed_loop_s": float(result.metrics.get("wall_s", float("nan")))}
    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        files = result.write(tmp)
        out["write_s"] = time.perf_counter() - start
        out["trajectory_csv_bytes"] = os.path.getsize(files["trajectory.csv"])
    start = time.perf_counter()
    pandas_csv(result.trajectory)
    out["pandas_csv_s"] = time.perf_counter() - start
    written = out["write_s"]
    if render is not None:
        start = time.perf_counter()
        html = render(result)
        out["report_s"] = time.perf_counter() - start
        out["report_bytes"] = len(html.encode("utf-8"))
        written += out["report_s"]
    out["write_share"] = written / out["closed_loop_s"] if out["closed_loop_s"] > 0 else None
    return out
