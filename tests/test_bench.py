"""``odin-cosim bench --short`` runs and emits every key (no timing is asserted)."""

from __future__ import annotations

import json

import pytest

from odin_cosim.cli import main
from odin_cosim.cosim.bench import RUN_KEYS

pytestmark = pytest.mark.slow


def test_bench_short_emits_every_key(tmp_path, capsys, fmu_path):
    out = tmp_path / "bench.json"
    assert main(["bench", "--short", "--out", str(out)]) == 0
    printed = json.loads(capsys.readouterr().out)
    written = json.loads(out.read_text())
    assert printed == written
    assert written["short"] is True
    assert written["cold_compile_s"] > 0
    assert written["plant_step_us"] > 0
    assert set(written["scenarios"]) == {"paper-3d", "dense-8"}
    for name, runs in written["scenarios"].items():
        for solver in ("fast", "ipopt"):
            missing = [k for k in RUN_KEYS if k not in runs[solver]]
            assert not missing, f"{name}/{solver} lacks {missing}"
            assert runs[solver]["control_updates"] == 30
        for key in ("speedup_median", "speedup_max", "tracking_cost_rel_diff", "communication_steps"):
            assert runs[key] is not None, f"{name}: {key} is None"
