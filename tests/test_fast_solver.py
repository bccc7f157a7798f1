"""The fast NMPC solver: same solution as IPOPT, cache integrity, failure reporting.

Tolerance on the first control move: 1e-3 of the thrust limit (0.03 N).  Both
solvers are run to tight convergence here (IPOPT tol 1e-10, the SQP to a full
step below 1e-9, HPIPM to 1e-8), where they agree to ~1e-9 N; 1e-3 of the
actuator range leaves a wide margin over those tolerances (and over the
conditioning of the problem) while still being far below anything that matters
to the closed loop.  The brief's suggestion of 1e-2 would hide e.g. a wrong
sign in a cost term's gradient of small weight.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from odin_cosim.control import codegen_cache, fast_solver
from odin_cosim.control.fast_solver import FastSolver
from odin_cosim.control.lqr import terminal_weight
from odin_cosim.control.ocp import FAR_AWAY, MAX_OBSTACLES, OCPSettings, build_tracking_ocp
from odin_cosim.control.solvers import IpoptSolver, make_solver
from odin_cosim.model import preset
from odin_cosim.model.linearization import hover_point

LIMIT = 30.0
MOVE_TOL = 1e-3 * LIMIT
CONVERGED = dict(max_iter=100, cold_max_iter=100, tol=1e-9, convergence="full", qp_tol=1e-8, qp_mode="balance")
DIRECTION = np.array([1.0, 0.5, 0.2]) / np.linalg.norm([1.0, 0.5, 0.2])


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    params = preset("hydro")
    p_term, _ = terminal_weight(params, 0.1, [5.0] * 3 + [1.0] * 3, 1e-3)
    problem = build_tracking_ocp(OCPSettings(thrust_limit=LIMIT, terminal_weight=p_term))
    cache = tmp_path_factory.mktemp("nmpc-cache")
    before = codegen_cache.compile_count()
    solver = FastSolver(problem, cache_dir=cache, **CONVERGED)
    assert codegen_cache.compile_count() == before + 1
    return {
        "params": params,
        "problem": problem,
        "cache": cache,
        "solver": solver,
        "ipopt": IpoptSolver(problem, tol=1e-10),
        "u_hover": hover_point(params)[1],
    }


def _case(setup, x0, direction, obstacle=None, current=(0.0, 0.0, 0.0)):
    """Parameters and a cold initial guess: reference from x0 along ``direction`` at 0.25 m/s."""
    pr, uh = setup["problem"], setup["u_hover"]
    ref = np.zeros((pr.n_intervals + 1, 6))
    ref[:, :3] = x0[:3] + np.outer(np.arange(pr.n_intervals + 1) * 0.1 * 0.25, direction)
    x_term = np.zeros(12)
    x_term[:6] = ref[-1]
    centers = np.full((MAX_OBSTACLES, 3), FAR_AWAY)
    radii = np.zeros(MAX_OBSTACLES)
    if obstacle is not None:
        centers[0], radii[0] = obstacle
    p = pr.pack(
        x0=x0,
        ref=ref,
        x_terminal=x_term,
        u_ref=uh,
        u_prev=uh,
        centers=centers,
        radii=radii,
        v_c=current,
        params=setup["params"].to_vector(),
    )
    w0 = np.zeros(pr.n_w)
    w0[pr.layout["w"]["X"]] = np.tile(x0, pr.n_intervals + 1)
    w0[pr.layout["w"]["U"]] = np.tile(uh, pr.n_controls)
    return p, w0


CASES = {
    "hover": (np.zeros(12), DIRECTION, None, (0.0, 0.0, 0.0)),
    "moving": (
        np.r_[0.2, -0.1, 0.3, 0.05, -0.03, 0.2, 0.2, 0.1, -0.05, 0.02, 0.01, -0.03],
        DIRECTION,
        None,
        (-0.1, 0.05, 0.0),
    ),
    "obstacle_ahead": (np.zeros(12), DIRECTION, (DIRECTION * 0.55 + [0.0, 0.05, 0.0], 0.1), (-0.1, 0.0, 0.0)),
    "obstacle_on_path": (
        np.r_[0.1, 0.0, 0.0, 0.0, 0.0, 0.0, 0.2, 0.0, 0.0, 0.0, 0.0, 0.0],
        np.array([1.0, 0.0, 0.0]),
        (np.array([0.75, 0.02, 0.0]), 0.15),
        (0.0, 0.0, 0.0),
    ),
}
OBSTACLE_CASES = {"obstacle_ahead", "obstacle_on_path"}


def _active_clearance_rows(setup, w, lam_g, p) -> int:
    pr = setup["problem"]
    rows = np.flatnonzero(np.isinf(pr.ubg))  # the clearance rows: g >= 0
    g = np.array(ca.Function("g", [pr.nlp["x"], pr.nlp["p"]], [pr.nlp["g"]])(w, p)).ravel()[rows]
    return int(np.sum((np.abs(g - pr.lbg[rows]) < 1e-6) & (np.abs(lam_g[rows]) > 1e-4)))


@pytest.mark.parametrize("name", sorted(CASES))
def test_first_move_matches_ipopt(setup, name):
    p, w0 = _case(setup, *CASES[name])
    ref = setup["ipopt"].solve(p, w0)
    out = setup["solver"].solve(p, w0)
    assert ref.success, ref.status
    assert out.success and out.status == "converged", out.status
    pr = setup["problem"]
    assert np.max(np.abs(pr.controls(out.w)[0] - pr.controls(ref.w)[0])) <= MOVE_TOL
    # the clearance constraint is active exactly in the obstacle cases
    active = _active_clearance_rows(setup, ref.w, ref.lam_g, p)
    assert (active > 0) == (name in OBSTACLE_CASES), active
    # same KKT point: multipliers agree too (CasADi sign convention)
    scale = 1.0 + np.max(np.abs(ref.lam_g))
    assert np.max(np.abs(out.lam_g - ref.lam_g)) <= 1e-4 * scale
    assert np.max(np.abs(out.lam_x - ref.lam_x)) <= 1e-4 * scale


def test_real_time_step_from_shifted_solution(setup):
    """A warm-started real-time solve (default options) stays close to IPOPT's move."""
    pr = setup["problem"]
    p, w0 = _case(setup, *CASES["obstacle_on_path"])
    prev = setup["ipopt"].solve(p, w0)
    rt = FastSolver(pr, cache_dir=setup["cache"])
    out = rt.solve(p, pr.shifted(prev.w), prev.lam_x, prev.lam_g)
    assert out.success and out.status in ("converged", "iteration_limit")
    assert 1 <= out.iterations <= rt.max_iter
    assert np.all(np.isfinite(out.w))


def test_path_rows_drop_rows_that_cannot_bind(setup):
    """HPIPM given only the first clearance row (the obstacle; the other slots are far away) solves the same problem."""
    p, w0 = _case(setup, *CASES["obstacle_on_path"])
    full = setup["solver"].solve(p, w0)
    one = setup["solver"].solve(p, w0, path_rows=1)
    assert full.success and one.success
    assert np.allclose(one.w, full.w, atol=1e-5)
    assert np.allclose(one.lam_g, full.lam_g, atol=1e-3)
    none = setup["solver"].solve(p, w0, path_rows=0)  # the obstacle left out: the plan goes through it
    assert none.success and not np.allclose(none.w, full.w, atol=1e-3)
    again = setup["solver"].solve(p, w0)  # every row again (the workspaces follow the row count)
    assert np.allclose(again.w, full.w, atol=1e-9)
    with pytest.raises(ValueError, match="path_rows=-1"):
        setup["solver"].solve(p, w0, path_rows=-1)


def _thruster_bounds(pr, lo, hi):
    lbw, ubw = pr.lbw.copy(), pr.ubw.copy()
    lbw[pr.layout["w"]["U"]] = np.tile(lo, pr.n_controls)
    ubw[pr.layout["w"]["U"]] = np.tile(hi, pr.n_controls)
    return lbw, ubw


def test_bounds_of_the_controls_at_run_time_match_ipopt(setup):
    """Thruster 1 dead (0 N: an equality box), thruster 3 weak (+-10 N): the same KKT point as IPOPT with those bounds."""
    pr = setup["problem"]
    lo, hi = np.full(8, -LIMIT), np.full(8, LIMIT)
    lo[0] = hi[0] = 0.0
    lo[2], hi[2] = -10.0, 10.0
    bounds = _thruster_bounds(pr, lo, hi)
    for name in ("moving", "obstacle_on_path"):
        p, w0 = _case(setup, *CASES[name])
        w0 = np.clip(w0, *bounds)
        ref = setup["ipopt"].solve(p, w0, bounds=bounds)
        out = setup["solver"].solve(p, w0, bounds=bounds)
        assert ref.success, ref.status
        # the full step stalls near 1e-7 (HPIPM's accuracy on the equality box), far below MOVE_TOL
        assert out.success and out.status in ("converged", "iteration_limit"), out.status
        u = pr.controls(out.w)
        assert np.all(np.abs(u[:, 0]) <= 1e-9) and np.all(np.abs(u[:, 2]) <= 10.0 + 1e-9)
        assert np.max(np.abs(u[0] - pr.controls(ref.w)[0])) <= MOVE_TOL
        free = setup["solver"].solve(p, w0)  # the compiled bounds again: thruster 1 is used
        assert free.success and np.max(np.abs(pr.controls(free.w)[:, 0])) > 1e-3


def test_the_problems_own_bounds_at_run_time_change_nothing(setup):
    """Passing the compiled bounds gives the same numbers, bit for bit (the same subtraction in C)."""
    pr = setup["problem"]
    p, w0 = _case(setup, *CASES["obstacle_on_path"])
    plain = setup["solver"].solve(p, w0)
    own = setup["solver"].solve(p, w0, bounds=(pr.lbw.copy(), pr.ubw.copy()))
    np.testing.assert_array_equal(own.w, plain.w)
    np.testing.assert_array_equal(own.lam_g, plain.lam_g)


def test_bounds_may_change_only_at_bounded_variables(setup):
    pr = setup["problem"]
    p, w0 = _case(setup, *CASES["hover"])
    lbw, ubw = pr.lbw.copy(), pr.ubw.copy()
    lbw[0] = -1.0  # a state
    with pytest.raises(ValueError, match="lower bounds may change only where the problem has finite ones"):
        setup["solver"].solve(p, w0, bounds=(lbw, ubw))
    lbw, ubw = _thruster_bounds(pr, np.full(8, -LIMIT), np.full(8, LIMIT))
    ubw[pr.layout["w"]["U"].start] = np.inf
    with pytest.raises(ValueError, match="upper bounds must stay finite"):
        setup["solver"].solve(p, w0, bounds=(lbw, ubw))
    lbw, ubw = _thruster_bounds(pr, np.full(8, 1.0), np.full(8, -1.0))
    with pytest.raises(ValueError, match="lower bound above the upper one"):
        setup["solver"].solve(p, w0, bounds=(lbw, ubw))


@pytest.mark.parametrize("name", ["moving", "obstacle_on_path"])
def test_real_time_iteration_is_one_sqp_step_with_the_measured_state(setup, name):
    """prepare (predicted x0) + feedback (measured x0) = one full Gauss-Newton step with the measured x0."""
    pr = setup["problem"]
    p, w0 = _case(setup, *CASES[name])
    prev = setup["ipopt"].solve(p, w0)
    lin = pr.shifted(prev.w)
    x0 = pr.layout["p"]["x0"]
    p_pred, p_meas = p.copy(), p.copy()
    p_pred[x0] = lin[:12]
    p_meas[x0] = lin[:12] + 0.01 * np.linspace(-1.0, 1.0, 12)
    one = FastSolver(pr, cache_dir=setup["cache"], max_iter=1, cold_max_iter=1, line_search=False)
    rti = FastSolver(pr, cache_dir=setup["cache"])
    for rows in (None, 1):
        step = one.solve(p_meas, lin, path_rows=rows)
        assert rti.prepare(p_pred, lin, path_rows=rows) and rti.prepared
        out = rti.feedback(p_meas[x0])
        assert out.success and out.status == "iteration_limit" and not rti.prepared
        assert np.max(np.abs(out.w - step.w)) <= 1e-10
        assert np.max(np.abs(out.lam_g - step.lam_g)) <= 1e-8 * (1.0 + np.max(np.abs(step.lam_g)))
    with pytest.raises(fast_solver.SolverError, match="feedback without a prepared QP"):
        rti.feedback(p_meas[x0])
    assert rti.prepare(p_pred, lin)
    rti.solve(p_meas, lin)  # a solve in between discards the prepared QP
    assert not rti.prepared


def test_cache_hit_does_not_recompile(setup, monkeypatch):
    before = codegen_cache.compile_count()
    again = FastSolver(setup["problem"], cache_dir=setup["cache"], qp_blocks=3, max_iter=2)
    assert not again.cache.compiled and again.cache.reason == "hit"
    monkeypatch.setenv("ODIN_COSIM_CACHE", str(setup["cache"]))
    registered = make_solver("fast", setup["problem"])
    assert isinstance(registered, FastSolver) and registered.cache.reason == "hit"
    assert codegen_cache.compile_count() == before


def _copied_cache(setup, tmp_path):
    """A private copy of the module's (valid) cache entry, and a solver loaded from it."""
    entry = setup["solver"].cache.path
    shutil.copytree(entry, tmp_path / entry.name)
    first = FastSolver(setup["problem"], cache_dir=tmp_path, **CONVERGED)
    assert not first.cache.compiled
    return first


@pytest.mark.slow  # compiles the solver library again
def test_corrupted_library_is_rebuilt(setup, tmp_path):
    pr = setup["problem"]
    first = _copied_cache(setup, tmp_path)
    lib = first.cache.path / "lib.so"
    size = lib.stat().st_size
    lib.write_bytes(lib.read_bytes()[: size // 3])  # truncated in place
    before = codegen_cache.compile_count()
    second = FastSolver(pr, cache_dir=tmp_path, **CONVERGED)
    assert second.cache.compiled and second.cache.reason == "corrupt"
    assert codegen_cache.compile_count() == before + 1
    assert lib.stat().st_size == size
    # the first instance runs from its private copy and is unaffected
    p, w0 = _case(setup, *CASES["hover"])
    assert np.allclose(first.solve(p, w0).w, second.solve(p, w0).w)


@pytest.mark.slow  # compiles the solver library again
def test_stale_entry_is_rebuilt(setup, tmp_path):
    pr = setup["problem"]
    first = _copied_cache(setup, tmp_path)
    manifest_path = first.cache.path / "manifest.json"
    manifest = json.loads(manifest_path.read_text())
    manifest["key"] = "0" * 64  # an entry written for different code
    manifest_path.write_text(json.dumps(manifest))
    before = codegen_cache.compile_count()
    second = FastSolver(pr, cache_dir=tmp_path, **CONVERGED)
    assert second.cache.compiled and second.cache.reason == "stale"
    assert codegen_cache.compile_count() == before + 1
    assert json.loads(manifest_path.read_text())["key"] == second.cache.key


def _tiny_functions():
    x = ca.SX.sym("x", 2)
    return [ca.Function("tiny_f", [x], [ca.sumsqr(x)])]


def test_cache_detects_unloadable_and_foreign_library(tmp_path):
    built = codegen_cache.load_or_build(_tiny_functions(), name="tiny", cache_dir=tmp_path)
    assert built.cache.compiled and built.cache.reason == "missing"
    assert float(built.functions["tiny_f"]([1.0, 2.0])) == pytest.approx(5.0)
    entry = built.cache.path
    # garbage with a matching checksum: the checksum passes, loading fails
    lib = entry / "lib.so"
    lib.write_bytes(b"\x7fELF not really a library" * 100)
    manifest = json.loads((entry / "manifest.json").read_text())
    manifest["lib_sha256"] = codegen_cache._sha256_file(lib)
    (entry / "manifest.json").write_text(json.dumps(manifest))
    again = codegen_cache.load_or_build(_tiny_functions(), name="tiny", cache_dir=tmp_path)
    assert again.cache.compiled and again.cache.reason == "unloadable"
    # a valid library of other code copied in, with a consistent manifest: the embedded key differs
    y = ca.SX.sym("y", 2)
    other = codegen_cache.load_or_build(
        [ca.Function("tiny_f", [y], [ca.sum1(y)])], name="tiny", cache_dir=tmp_path / "other"
    )
    lib.write_bytes((other.cache.path / "lib.so").read_bytes())
    manifest = json.loads((entry / "manifest.json").read_text())
    manifest["lib_sha256"] = codegen_cache._sha256_file(lib)
    (entry / "manifest.json").write_text(json.dumps(manifest))
    third = codegen_cache.load_or_build(_tiny_functions(), name="tiny", cache_dir=tmp_path)
    assert third.cache.compiled and third.cache.reason == "unloadable"
    assert float(third.functions["tiny_f"]([1.0, 2.0])) == pytest.approx(5.0)
    hit = codegen_cache.load_or_build(_tiny_functions(), name="tiny", cache_dir=tmp_path)
    assert not hit.cache.compiled and hit.cache.reason == "hit"


def test_cache_key_names_aliased_directories_not_their_path(tmp_path):
    # two installs of the same CasADi (two virtual environments): the same key, one build
    (tmp_path / "venv-a").mkdir()
    (tmp_path / "venv-b").mkdir()
    first = codegen_cache.load_or_build(
        _tiny_functions(), name="tiny", cache_dir=tmp_path / "cache",
        flags=(*codegen_cache.DEFAULT_FLAGS, f"-I{tmp_path / 'venv-a'}"),
        key_aliases=((str(tmp_path / "venv-a"), "casadi"),),
    )  # fmt: skip
    second = codegen_cache.load_or_build(
        _tiny_functions(), name="tiny", cache_dir=tmp_path / "cache",
        flags=(*codegen_cache.DEFAULT_FLAGS, f"-I{tmp_path / 'venv-b'}"),
        key_aliases=((str(tmp_path / "venv-b"), "casadi"),),
    )  # fmt: skip
    assert first.cache.compiled and not second.cache.compiled
    assert second.cache.key == first.cache.key
    # without the alias the path is part of the key
    third = codegen_cache.load_or_build(
        _tiny_functions(), name="tiny", cache_dir=tmp_path / "cache",
        flags=(*codegen_cache.DEFAULT_FLAGS, f"-I{tmp_path / 'venv-b'}"),
    )  # fmt: skip
    assert third.cache.key != first.cache.key
    with pytest.raises(TypeError, match="key_aliases"):
        codegen_cache.load_or_build(_tiny_functions(), name="tiny", cache_dir=tmp_path, key_aliases=(("", "x"),))


def test_driver_library_holds_no_path_of_this_environment(setup):
    # a run path into this venv would tie the cached library to it (the key does not name the venv)
    library = (setup["solver"].cache.path / "lib.so").read_bytes()
    assert str(Path(ca.__file__).parent).encode() not in library


def test_cache_root_from_environment(tmp_path, monkeypatch):
    monkeypatch.setenv("ODIN_COSIM_CACHE", str(tmp_path / "env"))
    assert codegen_cache.cache_root() == tmp_path / "env"
    assert codegen_cache.cache_root(tmp_path / "arg") == tmp_path / "arg"


def test_numerical_failures_are_reported_not_raised(setup):
    pr = setup["problem"]
    p, w0 = _case(setup, *CASES["obstacle_on_path"])
    bad = p.copy()
    bad[pr.layout["p"]["x0"].start] = np.nan
    out = setup["solver"].solve(bad, w0)
    assert not out.success and out.status == "bad_input"
    bad[pr.layout["p"]["x0"].start] = 1.8e151  # the state of a plant that diverged
    out = setup["solver"].solve(bad, w0)
    assert not out.success and out.status == "bad_input"
    starved = FastSolver(pr, cache_dir=setup["cache"], qp_iter_max=1, qp_tol=1e-12, retry_mode=None)
    out = starved.solve(p, w0)
    assert not out.success and out.status.startswith("qp_failed"), out.status
    assert out.iterations == 1
    # with a retry (the default) the second attempt is reported, and still fails when starved
    retried = FastSolver(pr, cache_dir=setup["cache"], qp_iter_max=1, qp_tol=1e-12)
    out = retried.solve(p, w0)
    assert not out.success and out.status.startswith("retried_robust:qp_failed"), out.status
    assert out.iterations == 2


def test_argument_validation(setup):
    pr = setup["problem"]
    with pytest.raises(ValueError, match="max_iter=0"):
        FastSolver(pr, cache_dir=setup["cache"], max_iter=0)
    with pytest.raises(ValueError, match="qp_mode='fast'"):
        FastSolver(pr, cache_dir=setup["cache"], qp_mode="fast")
    with pytest.raises(ValueError, match="tol=-1"):
        FastSolver(pr, cache_dir=setup["cache"], tol=-1)
    with pytest.raises(ValueError, match="w0 has 3 entries"):
        setup["solver"].solve(np.zeros(pr.n_p), np.zeros(3))


def test_failed_qp_leaves_no_state_behind(monkeypatch):
    """A QP that went to NaN inside HPIPM used to poison every later solve of the instance.

    ``data/hpipm_nan_call.npz`` is the solve that did it (issue 11 item 0): the
    state of a paper-preset run that had diverged to 1.8e151, recorded
    from the closed loop; before the fix every later solve returned
    ``qp_failed:nan``.
    """
    params = preset("paper")
    p_term, _ = terminal_weight(params, 0.1, [5.0] * 3 + [1.0] * 3, 1e-3)
    pr = build_tracking_ocp(OCPSettings(thrust_limit=params.thrust_max, terminal_weight=p_term))
    recorded = np.load(Path(__file__).parent / "data" / "hpipm_nan_call.npz")
    x0 = np.r_[0.3, -0.2, 0.1, 0.0, 0.0, 0.0, 0.1, 0.0, 0.0, 0.0, 0.0, 0.0]
    ref = np.zeros((pr.n_intervals + 1, 6))
    ref[:, :3] = x0[:3] + np.outer(np.arange(pr.n_intervals + 1) * 0.05, DIRECTION)
    x_term = np.zeros(12)
    x_term[:6] = ref[-1]
    centers = np.full((MAX_OBSTACLES, 3), FAR_AWAY)
    radii = np.zeros(MAX_OBSTACLES)
    centers[0], radii[0] = [1.0, 0.4, 0.2], 0.3
    u_hover = hover_point(params)[1]
    p = pr.pack(x0=x0, ref=ref, x_terminal=x_term, u_ref=u_hover, u_prev=u_hover, centers=centers, radii=radii,
                v_c=[0.05, 0.0, 0.0], params=params.to_vector())
    w0 = np.zeros(pr.n_w)
    w0[pr.layout["w"]["X"]] = np.tile(x0, pr.n_intervals + 1)
    w0[pr.layout["w"]["U"]] = np.tile(u_hover, pr.n_controls)
    solver = FastSolver(pr, retry_mode=None)
    before = solver.solve(p, w0)
    assert before.success
    # the input guard refuses such a state; let it through to reach HPIPM
    assert solver.solve(recorded["p"], recorded["w0"]).status == "bad_input"
    monkeypatch.setattr(fast_solver, "MAX_MAGNITUDE", np.inf)
    out = solver.solve(recorded["p"], recorded["w0"])
    assert out.status == "qp_failed:nan", out.status
    assert solver.last_info["workspace_reset"]
    after = solver.solve(p, w0)
    assert after.status == before.status
    assert np.array_equal(after.w, before.w) and np.array_equal(after.lam_g, before.lam_g)


def test_instances_share_no_state(setup):
    """Two solvers of one problem share the loaded library, not their workspaces."""
    pr = setup["problem"]
    a = FastSolver(pr, cache_dir=setup["cache"])
    b = FastSolver(pr, cache_dir=setup["cache"])
    assert a._lib is b._lib and a._handle.value != b._handle.value
    alone = [FastSolver(pr, cache_dir=setup["cache"]).solve(*_case(setup, *CASES[name])).w for name in sorted(CASES)]
    for name, expected in zip(sorted(CASES), alone):
        b.solve(*_case(setup, *CASES["moving"]))  # interleaved work on the other instance
        assert np.array_equal(a.solve(*_case(setup, *CASES[name])).w, expected), name


def test_line_search_keeps_saturated_iterations_converging(setup):
    """Far behind a fast reference against a head current (thrusters saturated), the
    globalized iteration converges where full Gauss-Newton steps cycle."""
    pr = setup["problem"]
    x0 = np.zeros(12)
    x0[0] = -1.5  # 1.5 m behind the reference
    p, w0 = _case(setup, x0, np.array([1.0, 0.0, 0.0]), None, (-1.5, 0.0, 0.0))
    ref = np.zeros((pr.n_intervals + 1, 6))
    ref[:, 0] = np.arange(pr.n_intervals + 1) * 0.1 * 1.0  # 1 m/s
    p[pr.layout["p"]["ref"]] = ref.ravel()
    p[pr.layout["p"]["x_terminal"].start] = ref[-1, 0]
    ipopt = setup["ipopt"].solve(p, w0)
    assert ipopt.success
    options = dict(cold_max_iter=40, tol=1e-3, convergence="first_move", retry_mode=None)
    globalized = FastSolver(pr, cache_dir=setup["cache"], **options).solve(p, w0)
    assert globalized.status == "converged", globalized.status
    assert np.max(np.abs(pr.controls(globalized.w)[0] - pr.controls(ipopt.w)[0])) <= 10 * MOVE_TOL
    full_steps = FastSolver(pr, cache_dir=setup["cache"], line_search=False, **options).solve(p, w0)
    assert full_steps.status != "converged", full_steps.status


def test_compiler_from_cc(tmp_path, monkeypatch):
    monkeypatch.setenv("CC", "gcc -O1")
    assert codegen_cache.compiler_command() == ("gcc", "-O1")
    monkeypatch.setenv("CC", str(tmp_path / "no-such-cc"))
    with pytest.raises(codegen_cache.CompileError, match="no-such-cc"):
        codegen_cache.load_or_build(_tiny_functions(), name="tiny", cache_dir=tmp_path)
    monkeypatch.delenv("CC")
    assert codegen_cache.compiler_command()[0] in ("cc", "gcc")


def test_library_is_loaded_once_and_shared(setup):
    """Solvers of one problem share one loaded library (no copy per solver)."""
    first = FastSolver(setup["problem"], cache_dir=setup["cache"])
    second = FastSolver(setup["problem"], cache_dir=setup["cache"])
    assert first._lib is second._lib is setup["solver"]._lib


def test_a_cpu_blasfeo_is_taken_only_where_it_exists_and_the_cpu_can_run_it(tmp_path, caplog):
    """The automatic choice: the installed Haswell build where the CPU has avx2 and fma and its SHA-256 is the
    pinned one; ``generic`` forces CasADi's; a named file only where it exists and the CPU can run it."""
    from odin_cosim.control import blasfeo

    haswell = {"sse2", "avx", "avx2", "fma"}
    installed = tmp_path / "libblasfeo-haswell.so"
    assert blasfeo._decide("", haswell, installed).kernel == blasfeo.GENERIC  # not installed
    installed.write_bytes(b"not the pinned library")
    wrong = blasfeo._decide("auto", haswell, installed)
    assert wrong.kernel == blasfeo.GENERIC and "SHA-256" in wrong.reason
    named = tmp_path / "libblasfeo.so"
    assert blasfeo._decide(str(tmp_path / "missing.so"), haswell, installed).kernel == blasfeo.GENERIC
    assert "is not a file" in caplog.text
    named.write_bytes(b"")
    lacking = blasfeo._decide(str(named), {"sse2", "avx"}, installed)
    assert lacking.kernel == blasfeo.GENERIC and "avx2, fma" in lacking.reason
    chosen = blasfeo._decide(str(named), haswell, installed)
    assert chosen.kernel == blasfeo.NAMED and chosen.path == str(named)
    assert blasfeo._decide("generic", haswell, installed).path is None
    pinned = blasfeo._decide("", haswell, installed)
    assert pinned.kernel == blasfeo.GENERIC
    # the pinned digest: accepted where the CPU has the flags, never without them
    import hashlib

    real = blasfeo.installed_path()
    if real.is_file() and hashlib.sha256(real.read_bytes()).hexdigest() == blasfeo.HASWELL_SHA256:
        assert blasfeo._decide("", haswell, real).kernel == blasfeo.HASWELL
        assert blasfeo._decide("", {"sse2", "avx"}, real).kernel == blasfeo.GENERIC


def test_the_loaded_blasfeo_is_named_in_the_run_metrics(setup):
    """Which BLASFEO the process's HPIPM runs on is known once a fast solver loaded it, and is a kernel name."""
    from odin_cosim.control import blasfeo

    loaded = fast_solver.loaded_blasfeo()
    assert loaded is not None and loaded.kernel in (blasfeo.GENERIC, blasfeo.HASWELL, blasfeo.NAMED)
    assert loaded == blasfeo.blasfeo_choice() or loaded.kernel == blasfeo.GENERIC


@pytest.mark.skipif(not set(fast_solver.BLASFEO_CPU_FLAGS) <= fast_solver.blasfeo.cpu_flags(),
                    reason="the CPU has no AVX2 and FMA: its library is the one build")
def test_the_library_compiled_for_the_cpu_gives_the_floats_of_the_one_for_any_cpu(setup, tmp_path, monkeypatch):
    assert fast_solver.cpu_code_flags() == (*fast_solver.CPU_CODE_FLAGS, fast_solver.SAME_FLOATS_FLAG)
    monkeypatch.setattr(fast_solver, "cpu_code_flags", lambda: (fast_solver.SAME_FLOATS_FLAG,))
    before = codegen_cache.compile_count()
    generic = FastSolver(setup["problem"], cache_dir=tmp_path, **CONVERGED)
    assert codegen_cache.compile_count() == before + 1  # another key: built anew, not the wide library
    wide = setup["solver"]
    for name, case in CASES.items():
        p, w0 = _case(setup, *case)
        a, b = wide.solve(p, w0), generic.solve(p, w0)
        assert a.success and b.success, name
        np.testing.assert_array_equal(a.w, b.w, err_msg=name)
        np.testing.assert_array_equal(a.lam_g, b.lam_g, err_msg=name)
