"""The README comparison table's pieces (no closed loop; the table is ``python -m odin_cosim.cli.compare``)."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from odin_cosim.cli.compare import main
from odin_cosim.cosim.compare import DEFAULT_CURVES, curve_rms, load_curves, markdown_table


def test_published_curves_found_and_complete():
    curves = load_curves(DEFAULT_CURVES)
    assert curves is not None
    for name in ("xy_centre_distance_m", "climb_centre_distance_m"):
        t, v = curves[name]
        assert t[0] == 0.0 and t[-1] == 45.0 and np.all(np.diff(t) > 0) and np.all(v > 0)
    assert load_curves(DEFAULT_CURVES.parent / "absent.csv") is None


def test_curve_rms_measures_the_distance_to_the_published_curve():
    curves = load_curves(DEFAULT_CURVES)
    t, v = curves["xy_centre_distance_m"]
    run_t = np.linspace(0, 45, 4501)
    exact = pd.DataFrame({"time": run_t, "centre_distance_m": np.interp(run_t, t, v)})
    assert curve_rms("paper-xy", exact, curves) == "0.000 m"
    shifted = exact.assign(centre_distance_m=exact["centre_distance_m"] + 0.25)
    assert curve_rms("paper-xy", shifted, curves) == "0.250 m"
    assert curve_rms("paper-xy", exact, None) is None
    assert curve_rms("my-own", exact, curves) is None


def test_markdown_table_has_a_row_per_source_and_dashes_for_gaps():
    rows = [{"scenario": "paper-xy", "source": "published", "min_centre_distance_m": 0.78},
            {"scenario": "paper-xy", "source": "paper mode", "min_centre_distance_m": 0.707, "curve_rms": "0.129 m"}]
    lines = markdown_table(rows).splitlines()
    assert len(lines) == 4 and "RMS vs published curve" in lines[0]
    assert "| 0.780 |" in lines[2] and lines[2].rstrip().endswith("| - |")
    assert "0.129 m" in lines[3]


def test_unknown_scenario_refused(capsys):
    with pytest.raises(SystemExit) as info:
        main(["no-such-scenario"])
    assert info.value.code == 2
    assert "no-such-scenario" in capsys.readouterr().err
