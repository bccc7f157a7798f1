"""``odin-cosim bench --short`` runs and emits every key (no timing is asserted)."""

from __future__ import annotations

import json

import pytest

from odin_cosim.cli import main
from odin_cosim.cosim.bench import RUN_KEYS

@pytest.mark.slow
def test_bench_short_emits_every_key(tmp_path, capsys, fmu_path):
    out = tmp_path / "bench.json"
    assert main(["bench", "--short", "--out", str(out)]) == 0
    printed = json.loads(capsys.readouterr().out)
    written = json.loads(out.read_text())
    assert printed == written
    assert written["short"] is True
    assert written["cold_compile_s"] > 0
    assert written["plant_step_us"] > 0
    assert set(written["scenarios"]) == {"paper-3d", "dense-8", "field-00", "field-01", "field-02"}
    for name, runs in written["scenarios"].items():
        for solver in ("fast", "ipopt"):
            missing = [k for k in RUN_KEYS if k not in runs[solver]]
            assert not missing, f"{name}/{solver} lacks {missing}"
            assert runs[solver]["control_updates"] == 30
        for key in ("speedup_median", "speedup_max", "tracking_cost_rel_diff", "communication_steps"):
            assert runs[key] is not None, f"{name}: {key} is None"
    suite = written["suite"]
    assert suite["fields"] == 3
    for key in ("solve_ms_median", "solve_ms_p99", "solve_ms_max", "largest_cost_rel_diff", "worst_field_max_ms"):
        assert suite[key] is not None and suite[key] >= 0, key
    assert suite["solve_ms_median"] <= suite["solve_ms_p99"] <= suite["solve_ms_max"]
    assert suite["fast_ipopt_rescues"] >= 0
    # per-update minima over the repetitions: no order statistic above the first run's
    assert written["fast_repeats"] == 4
    for key in ("median", "p99", "max"):
        assert suite[f"solve_ms_{key}"] <= suite[f"single_run_solve_ms_{key}"], key
    for name, runs in written["scenarios"].items():
        assert runs["fast"]["repeats"] == 4 and runs["ipopt"]["repeats"] == 1
        for key in ("median", "p95", "p99", "max"):
            assert runs["fast"][f"solve_ms_{key}"] <= runs["fast"][f"single_run_solve_ms_{key}"], (name, key)


def test_suite_is_seeded_and_as_specified():
    from odin_cosim.cosim.bench import SUITE_SIZE, suite_scenarios

    first, again = suite_scenarios(), suite_scenarios()
    assert len(first) == SUITE_SIZE == 20
    assert [f.obstacles for f in first] == [f.obstacles for f in again]
    assert all(4 <= len(f.obstacles) <= 10 for f in first)
    hydro = [f for f in first if f.vehicle == "hydro"]
    assert len(hydro) == SUITE_SIZE // 2
    from odin_cosim.model.parameters import preset

    assert all(any(f.current) and dict(f.vehicle_parameters)["mass"] != preset("hydro").mass for f in hydro)


def _frame(solve_ms, x=(0.0, 1.0, 2.0)):
    import pandas as pd

    return pd.DataFrame({"time": [0.0, 0.1, 0.2], "x": list(x), "solve_ms": solve_ms})


def test_per_update_minimum_takes_each_updates_fastest_run():
    import numpy as np

    from odin_cosim.cosim.bench import per_update_minimum

    runs = [_frame([1.0, np.nan, 5.0]), _frame([2.0, np.nan, 0.5]), _frame([0.7, np.nan, 9.0])]
    assert per_update_minimum(runs).tolist() == [0.7, 0.5]
    assert per_update_minimum(runs[:1]).tolist() == [1.0, 5.0]


def test_per_update_minimum_refuses_runs_that_solved_other_problems():
    from odin_cosim.cosim.bench import per_update_minimum

    with pytest.raises(ValueError, match="run 1 .* differs from run 0 outside solve_ms"):
        per_update_minimum([_frame([1.0, 2.0, 3.0]), _frame([1.0, 2.0, 3.0], x=(0.0, 1.0, 2.5))])
    with pytest.raises(ValueError, match="at least one run"):
        per_update_minimum([])


def test_bench_repeat_must_be_positive(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["bench", "--repeat", "0"])
    assert exc.value.code == 2
    assert "0 must be >= 1" in capsys.readouterr().err


@pytest.mark.slow
def test_bench_blasfeo_runs_both_builds_and_measures_their_difference(tmp_path, capsys, fmu_path):
    """``bench --blasfeo --short``: the generic build and this machine's automatic choice, each in its own
    process; the trajectories agree to rounding (they are not asserted bit-identical: FMA rounds otherwise)."""
    from odin_cosim.control.blasfeo import blasfeo_choice

    out = tmp_path / "blasfeo.json"
    assert main(["bench", "--blasfeo", "--short", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    doc = json.loads(out.read_text())
    assert "generic" in doc["builds"] and len(doc["builds"]) == 2
    auto = next(name for name in doc["builds"] if name != "generic")
    assert doc["builds"]["generic"]["blasfeo"]["kernel"] == "generic"
    assert doc["builds"][auto]["blasfeo"]["kernel"] == blasfeo_choice().kernel
    cases = {"paper-3d", "paper-3d rti", "field-00", "field-01", "field-02"}
    assert set(doc["difference"]) == cases
    for name, diff in doc["difference"].items():
        assert diff["steps_equal"], name
        assert diff["position_max_m"] < 1e-6 and diff["thrust_max_n"] < 1e-3, (name, diff)
        for build in doc["builds"].values():
            times = build["cases"][name]
            assert 0 < times["median"] <= times["p99"] <= times["max"], (name, times)
    assert "fields pooled" in printed and auto in printed
