"""``odin-cosim controller bench``'s table: the FMU's and the Python controller's times for both solvers, side by side.

The numbers are made up (the bench itself runs closed loops and exports FMUs: tests/test_controller_fmu.py
checks the agreement it reports); this checks what the table shows and where.
"""

from __future__ import annotations

from pathlib import Path

from odin_cosim.cli.controller import format_bench
from odin_cosim.exchange.controller_export import ExportResult


def _times(median, p99, worst):
    return {"median_ms": median, "p99_ms": p99, "max_ms": worst}


def _bench(solver: str, scale: float) -> dict:
    out = {"solver": solver, "updates": 550, "compared": 550, "max_thrust_difference_N": 3.8e-14,
           "status_mismatches": [], "rescues": [],
           "fmu_solve": _times(0.5 * scale, 2.0 * scale, 3.0 * scale),
           "fmu_do_step": _times(0.6 * scale, 2.1 * scale, 3.1 * scale),
           "python_solve": _times(0.7 * scale, 2.2 * scale, 3.2 * scale),
           "python_update": _times(0.8 * scale, 2.3 * scale, 3.3 * scale)}
    if solver == "rti":
        out["python_prepare"] = _times(0.4, 0.9, 1.1)
    return out


def _text() -> str:
    exports = [ExportResult(Path("a.fmu"), 2, True, 30.0, 2_124_238, "fast"),
               ExportResult(Path("b.fmu"), 3, False, 3.0, 2_126_917, "fast"),
               ExportResult(Path("c.fmu"), 2, False, 3.1, 2_124_500, "rti")]
    return format_bench("paper-3d", exports, {"fast": _bench("fast", 1.0), "rti": _bench("rti", 10.0)})


def test_each_time_row_has_the_full_sqps_and_the_real_time_iterations_columns():
    lines = _text().splitlines()
    head = next(line for line in lines if "time per update" in line)
    assert head.index("fast median") < head.index("rti median")
    row = next(line for line in lines if "FMU solve_time" in line)
    assert [float(v) for v in row.split()[-6:]] == [0.5, 2.0, 3.0, 5.0, 20.0, 30.0]
    row = next(line for line in lines if "Python solver (solve_ms)" in line)
    assert [float(v) for v in row.split()[-6:]] == [0.7, 2.2, 3.2, 7.0, 22.0, 32.0]


def test_the_preparation_row_is_the_real_time_iterations_only():
    row = next(line for line in _text().splitlines() if "RTI preparation" in line)
    assert row.split()[-6:] == ["-", "-", "-", "0.400", "0.900", "1.100"]


def test_the_exports_agreement_and_load_are_stated():
    text = _text()
    assert "FMI 2.0, solver fast: 2124238 bytes, exported in 30.0 s (compiled)" in text
    assert "FMI 2.0, solver rti: 2124500 bytes" in text
    assert "fast: FMU against the Python controller: 550 updates compared, largest thrust difference 3.8e-14 N" in text
    assert "rti: FMU against the Python controller" in text
    assert "load average at the end" in text
