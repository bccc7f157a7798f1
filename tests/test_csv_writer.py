"""trajectory.csv written by the C rows is pandas' text byte for byte, and the report says when it decimates."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from odin_cosim.cosim import csv_writer
from odin_cosim.cosim.csv_writer import frame_to_csv, pandas_csv

EDGE_VALUES = [0.0, -0.0, 1.0, -1.0, 0.1, 1e-4, 9.9999999995e-5, 1e-5, 123456789.0, 1234567890.0, 12345678901.0,
               9999999999.5, 9999999999.4, 0.5, 2.5, 1.00000000005, 1.00000000015, 5e-324, 2.2250738585072014e-308,
               1e-300, 1e300, 1.7976931348623157e308, np.inf, -np.inf, np.nan, 3.141592653589793, -2.718281828459045]


@pytest.fixture(scope="module", autouse=True)
def compiled():
    if csv_writer._library() is None:
        pytest.fail("the C rows did not build: frame_to_csv would only test pandas against itself")


def test_edge_values_are_written_as_pandas_writes_them():
    frame = pd.DataFrame({"a": EDGE_VALUES, "b": [-v for v in EDGE_VALUES]})
    assert frame_to_csv(frame) == pandas_csv(frame)


@settings(max_examples=60, deadline=None, derandomize=True)
@given(st.lists(st.floats(allow_nan=True, allow_infinity=True, width=64), min_size=1, max_size=200))
def test_any_float_is_written_as_pandas_writes_it(values):
    frame = pd.DataFrame({"x": values, "y": values[::-1]})
    assert frame_to_csv(frame) == pandas_csv(frame)


@settings(max_examples=40, deadline=None, derandomize=True)
@given(st.integers(min_value=-300, max_value=300), st.integers(min_value=0, max_value=2**53))
def test_numbers_near_every_rounding_tie_are_written_as_pandas_writes_them(exponent, mantissa):
    """Values of 11 and more significant digits, at every scale: the 10-digit rounding decides."""
    base = mantissa * 10.0 ** (exponent - 16)
    values = [base, np.nextafter(base, np.inf), np.nextafter(base, -np.inf), base * 1.00000000005]
    frame = pd.DataFrame({"v": values})
    assert frame_to_csv(frame) == pandas_csv(frame)


def test_a_text_column_and_nan_gaps_are_written_as_pandas_writes_them():
    rng = np.random.default_rng(7)
    n = 5000
    solve = rng.random(n)
    solve[np.arange(n) % 10 != 0] = np.nan
    frame = pd.DataFrame({"time": np.arange(n) * 0.01, "x": rng.normal(size=n) * 1e3,
                          "solver_status": np.where(np.arange(n) % 7 == 0, "ok", "fallback_hold"),
                          "solve_ms": solve})
    text = frame_to_csv(frame)
    assert text == pandas_csv(frame)
    assert ",ok," in text and ",fallback_hold," in text


def test_a_text_that_needs_quoting_is_left_to_pandas():
    frame = pd.DataFrame({"v": [1.0, 2.0], "status": ["ok", 'exception: "bad", really']})
    assert frame_to_csv(frame) == pandas_csv(frame)
    assert '"exception: ""bad"", really"' in frame_to_csv(frame)


def test_a_run_s_trajectory_csv_is_pandas_text(tmp_path):
    from odin_cosim.cosim.master import run_scenario
    from odin_cosim.scenario import load_scenario

    scenario = load_scenario("paper-xy").replace(duration=5.0)
    result = run_scenario(scenario)
    files = result.write(tmp_path)
    assert files["trajectory.csv"].read_text() == pandas_csv(result.trajectory)


def test_the_run_report_says_when_its_plots_draw_fewer_samples_than_the_run_has():
    from odin_cosim.cosim.master import run_scenario
    from odin_cosim.report.run_report import render_run_report

    result = run_scenario({"name": "short", "duration": 3.0, "path": {"waypoints": [[0, 0, 0], [2, 0, 0]]}})
    decimated = render_run_report(result, max_points=100)
    assert 'id="decimation-note"' in decimated
    assert f"{len(result.trajectory):,} samples" in decimated
    assert 'id="decimation-note"' not in render_run_report(result, max_points=len(result.trajectory))


def test_bench_long_run_times_the_loop_against_the_writing(capsys):
    import json

    from odin_cosim.cli import main

    assert main(["bench", "--long-run", "2"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["rows"] == 201
    assert out["closed_loop_s"] > 0 and out["write_s"] > 0 and out["report_s"] > 0
    assert out["write_share"] == pytest.approx((out["write_s"] + out["report_s"]) / out["closed_loop_s"])
    assert out["trajectory_csv_bytes"] > 201 * 46
