"""Paper mode against the published curves, over the whole run (issue 10 item 4).

The published values are in ``tests/data/paper_curves.csv``, read off the
figures of the published simulation by ``tests/data/digitize_paper_figures.py``
(how: see that script).  Each closed-loop run takes a few seconds.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from odin_cosim.cosim.master import run_scenario
from odin_cosim.cosim.compare import PAPER_TAU_LIMIT
from odin_cosim.scenario.definition import load_scenario, with_mode

pytestmark = pytest.mark.slow

CURVES = pd.read_csv(Path(__file__).parent / "data" / "paper_curves.csv", comment="#")
DISTANCE_RMS_M = 0.3
"""Issue 10 item 4: XY and climb centre distance within 0.3 m RMS over the whole run."""
RHO_RMS_M2 = 1.0
"""3-D barrier rho within 1 m^2 RMS (one pixel of the figure is 0.44 m^2)."""


def _paper_run(name: str):
    base = load_scenario(name)
    return run_scenario(with_mode(base, "paper", tau_limit=PAPER_TAU_LIMIT.get(name)))


def _published(curve: str) -> tuple[np.ndarray, np.ndarray]:
    rows = CURVES[CURVES["curve"] == curve]
    assert len(rows) > 50, f"{curve}: too few published points"
    return rows["time_s"].to_numpy(), rows["value"].to_numpy()


def _rms(run_t, run_v, pub_t, pub_v) -> float:
    return float(np.sqrt(np.mean((np.interp(pub_t, run_t, run_v) - pub_v) ** 2)))


@pytest.mark.parametrize(("name", "curve"), [("paper-xy", "xy_centre_distance_m"),
                                             ("paper-climb", "climb_centre_distance_m")])
def test_paper_mode_follows_the_published_distance_curve(fmu_path, name, curve):
    frame = _paper_run(name).trajectory
    pub_t, pub_v = _published(curve)
    assert pub_t[0] == 0.0 and pub_t[-1] == 45.0  # the whole run, end included
    rms = _rms(frame["time"].to_numpy(), frame["centre_distance_m"].to_numpy(), pub_t, pub_v)
    assert rms <= DISTANCE_RMS_M, f"{name}: RMS {rms:.3f} m against the published curve"
    # the end of the run, where paper mode used to overshoot the goal by 3 m: within 0.3 m of the figure
    late = pub_t >= 40.0
    worst = np.max(np.abs(np.interp(pub_t[late], frame["time"], frame["centre_distance_m"]) - pub_v[late]))
    assert worst <= DISTANCE_RMS_M, f"{name}: {worst:.3f} m off the published curve after 40 s"


def test_paper_mode_follows_the_published_3d_barrier_curves(fmu_path):
    scenario = load_scenario("paper-3d")
    frame = _paper_run("paper-3d").trajectory
    p = frame[["x", "y", "z"]].to_numpy()
    for i, obstacle in enumerate(scenario.obstacles, start=1):
        rho = 0.5 * np.sum((p - np.asarray(obstacle.center)) ** 2, axis=1)
        pub_t, pub_v = _published(f"3d_rho_obstacle_{i}_m2")
        rms = _rms(frame["time"].to_numpy(), rho, pub_t, pub_v)
        assert rms <= RHO_RMS_M2, f"obstacle {i}: rho RMS {rms:.3f} m^2 against the published curve"
