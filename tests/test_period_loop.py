"""The master's period loop in C (odin_cosim.cosim.period_loop) makes the Python loop's periods, bit for bit.

Every run here is made twice, with the period loop and with the Python loop alone (``PeriodLoop.of`` made to
return None), and the two must agree on every row and every metric but the timings.  The periods it hands back
to the Python loop -- an update not accepted, an FMU call that is not OK -- are made to happen by a small C
library compiled here that sits between the loop and the real functions (the FMU's ``fmi2SetReal`` and
``fmi2DoStep``, the solver's ``odin_sqp_solve``): it forwards every call and, at the n-th, returns the status
asked for (a step with an error is not made).  Both loops call through it, so both meet the same statuses.
"""

from __future__ import annotations

import ctypes
import math
import textwrap
import tomllib

import pandas as pd
import pytest

from odin_cosim.compiler import cached_library
from odin_cosim.control import controller as controller_module
from odin_cosim.cosim import master
from odin_cosim.cosim import period_loop
from odin_cosim.cosim.loading import scenario_from_dict
from odin_cosim.cosim.master import run_scenario
from odin_cosim.fmu.plant import Plant

TIMINGS = {"wall_s", "setup_s", "loop_s", "controller_s", "warm_up_s", "real_time_factor", "solve_ms_max",
           "solve_ms_median", "solve_ms_p95", "master_overhead_us_per_step", "prep_ms_max", "prep_ms_median",
           "overrun_updates"}

SCENARIO = """
name = "period-loop"
duration = 6.0
vehicle = "paper"
[path]
waypoints = [[0.5, 0.3, -0.2], [2, 1, 0], [3, 2, 0.5]]
speed = 0.5
[[obstacles]]
center = [2.0, 1.2, 0.0]
radius = 0.3
"""

SHIM = r"""
#include <stddef.h>
typedef int (*set_real_t)(void *, const unsigned int *, size_t, const double *);
typedef int (*do_step_t)(void *, double, double, int);
typedef int (*solve_t)(void *, const double *, const double *, const double *, double *, double *, double *, double *);
static void *real[3];
static long calls[3], at[3] = {-1, -1, -1};
static int statuses[3];
void shim_target(int which, void *function) { real[which] = function; }
void shim_arm(int which, long at_call, int status) {
    for (int i = 0; i < 3; i++) { calls[i] = 0; at[i] = -1; }
    if (which >= 0) { at[which] = at_call; statuses[which] = status; }
}
int shim_set_real(void *c, const unsigned int *vr, size_t n, const double *v) {
    int s = ((set_real_t) real[0])(c, vr, n, v);
    return ++calls[0] == at[0] ? statuses[0] : s;
}
int shim_do_step(void *c, double t, double h, int no_set) {
    if (++calls[1] == at[1]) {
        if (statuses[1] >= 3) return statuses[1];  /* an error: the step is not made */
        ((do_step_t) real[1])(c, t, h, no_set);
        return statuses[1];
    }
    return ((do_step_t) real[1])(c, t, h, no_set);
}
int shim_solve(void *s, const double *w0, const double *p, const double *run, double *x, double *lam_x,
               double *lam_g, double *info) {
    int code = ((solve_t) real[2])(s, w0, p, run, x, lam_x, lam_g, info);
    if (++calls[2] == at[2]) { info[0] = 2.0; info[3] = 1.0; }  /* "the QP failed": the robust retry takes over */
    return code;
}
"""
SET_REAL, DO_STEP, SOLVE = range(3)


@pytest.fixture(scope="module")
def shim(tmp_path_factory):
    folder = tmp_path_factory.mktemp("shim")
    source = folder / "shim.c"
    source.write_text(SHIM)
    library = ctypes.CDLL(str(cached_library(source, folder, "shim", ("-O2", "-fPIC", "-shared", "-std=c99"),
                                             what="building the test's call shim")))
    library.shim_target.argtypes = [ctypes.c_int, ctypes.c_void_p]
    library.shim_arm.argtypes = [ctypes.c_int, ctypes.c_long, ctypes.c_int]
    library.shim_set_real.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_size_t, ctypes.c_void_p]
    library.shim_set_real.restype = ctypes.c_int
    return library


def _address(function) -> int:
    return ctypes.cast(function, ctypes.c_void_p).value


def _scenario(text=SCENARIO):
    return scenario_from_dict(tomllib.loads(textwrap.dedent(text)))


def _comparable(result):
    frame = result.trajectory.drop(columns=["solve_ms"])
    metrics = {k: v for k, v in result.metrics.items() if k not in TIMINGS}
    return frame, metrics


def _assert_same(a, b):
    frame_a, metrics_a = _comparable(a)
    frame_b, metrics_b = _comparable(b)
    pd.testing.assert_frame_equal(frame_a, frame_b, check_exact=True)
    assert metrics_a.keys() == metrics_b.keys()
    for key in metrics_a:
        va, vb = metrics_a[key], metrics_b[key]
        same = (isinstance(va, float) and isinstance(vb, float) and math.isnan(va) and math.isnan(vb)) or va == vb
        assert same, f"{key}: {va!r} with the period loop, {vb!r} without"


class _Codes:
    """What every call of PeriodLoop.run returned, and the updates it accepted."""

    def __init__(self, monkeypatch):
        self.codes, self.accepted = [], 0
        run = period_loop.PeriodLoop.run

        def counted(loop, k, x, max_periods):
            code = run(loop, k, x, max_periods)
            self.codes.append(code)
            self.accepted += loop.accepted
            return code

        monkeypatch.setattr(period_loop.PeriodLoop, "run", counted)


def _both(monkeypatch, run):
    """(with the period loop, its codes; with the Python loop alone)."""
    with monkeypatch.context() as m:
        codes = _Codes(m)
        with_c = run()
    with monkeypatch.context() as m:
        m.setattr(period_loop.PeriodLoop, "of", classmethod(lambda cls, *args, **kwargs: None))
        python = run()
    return with_c, codes, python


@pytest.mark.parametrize("name,stop", [("paper-3d", True), ("paper-xy", False)])
def test_the_period_loop_makes_the_python_loops_rows(monkeypatch, fmu_path, name, stop):
    with_c, codes, python = _both(monkeypatch, lambda: run_scenario(name, fmu_path=fmu_path, stop_at_goal=stop))
    _assert_same(with_c, python)
    updates = with_c.metrics["control_updates"]
    assert codes.accepted >= updates - 2  # the first update (the warm-up's) is Python's; the rest are the C's
    assert codes.codes[-1] in (period_loop.PERIODS_CHECK if stop else period_loop.PERIODS_DONE,)
    assert with_c.metrics["error"] is None and with_c.metrics["goal_reached"] == python.metrics["goal_reached"]


def test_the_period_loop_makes_fmi3_calls_as_the_python_loop_does(monkeypatch, fmu_path):
    with_c, codes, python = _both(monkeypatch, lambda: run_scenario("paper-xy", fmi_version=3, stop_at_goal=True))
    _assert_same(with_c, python)
    assert codes.accepted >= with_c.metrics["control_updates"] - 2


def test_without_offset_free_control_the_world_is_none_and_the_rows_the_same(monkeypatch, fmu_path):
    text = SCENARIO + "[controller]\noffset_free = false\n"
    with_c, codes, python = _both(monkeypatch, lambda: run_scenario(_scenario(text), fmu_path=fmu_path))
    _assert_same(with_c, python)
    assert codes.accepted > 0.9 * with_c.metrics["control_updates"]


def test_a_drifting_current_keeps_every_period_in_python(monkeypatch, fmu_path):
    text = SCENARIO + "[disturbance]\ncurrent_sigma_mps = 0.05\n"
    with_c, codes, python = _both(monkeypatch, lambda: run_scenario(_scenario(text), fmu_path=fmu_path))
    _assert_same(with_c, python)
    assert codes.codes == []


def _through_the_shim(shim, monkeypatch) -> None:
    """The run's plant and controller make their thrust, step and solve calls through the shim."""
    set_real = shim.shim_set_real

    class Shimmed(Plant):
        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)
            shim.shim_target(SET_REAL, _address(getattr(self._instance.dll, "fmi2SetReal")))
            loop = list(self._loop)
            shim.shim_target(DO_STEP, loop[2].value)
            loop[2] = ctypes.c_void_p(_address(shim.shim_do_step))
            self._loop = tuple(loop)
            self._setReal = set_real

        def period_calls(self):
            return super().period_calls()._replace(set_real=_address(set_real))

    real_make = controller_module.make_controller

    def make(scenario):
        controller = real_make(scenario)
        step, _ = controller.update_in_one_call()
        shim.shim_target(SOLVE, step._u.solve)
        step._u.solve = _address(shim.shim_solve)
        return controller

    monkeypatch.setattr(master, "Plant", Shimmed)
    monkeypatch.setattr(controller_module, "make_controller", make)


@pytest.mark.parametrize(
    "which,at,status,expected",
    [
        (SOLVE, 40, 0, period_loop.PERIODS_PENDING),
        (SET_REAL, 25, 1, period_loop.PERIODS_THRUST),
        (SET_REAL, 25, 3, period_loop.PERIODS_THRUST),
        (DO_STEP, 333, 1, period_loop.PERIODS_PLANT),
        (DO_STEP, 333, 3, period_loop.PERIODS_PLANT),
    ],
    ids=["qp-failed", "thrust-warning", "thrust-error", "step-warning", "step-error"],
)
def test_what_the_period_loop_hands_back_goes_on_as_in_python(shim, monkeypatch, fmu_path, which, at, status,
                                                              expected):
    def run():
        with monkeypatch.context() as m:
            _through_the_shim(shim, m)
            shim.shim_arm(which, at, status)
            return run_scenario(_scenario(), fmu_path=fmu_path)

    with_c, codes, python = _both(monkeypatch, run)
    assert expected in codes.codes
    _assert_same(with_c, python)
    error = with_c.metrics["error"]
    if status == 3:
        assert error is not None and error["kind"] == "fmu_error"
    else:
        assert error is None


def test_a_wrapped_update_sees_every_period(monkeypatch, fmu_path):
    from odin_cosim.control.controller import NMPCController

    seen = []
    original = NMPCController.update

    def wrapped(self, t, x):
        seen.append(t)
        return original(self, t, x)

    monkeypatch.setattr(NMPCController, "update", wrapped)
    codes = _Codes(monkeypatch)
    result = run_scenario("paper-xy", fmu_path=fmu_path, stop_at_goal=True)
    assert len(seen) == result.metrics["control_updates"] and codes.codes == []

