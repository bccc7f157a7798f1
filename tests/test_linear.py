"""Linear analysis: FMU vs CasADi Jacobians, controllability, LQR / MPC stability, margins.

Every check here is also shown to fail on a deliberately wrong input (a
mismatched FMU, a failed thruster pair, a sign-flipped gain, a gain beyond
the margin), so a pass means something.
"""

from __future__ import annotations

import json
import math
from argparse import Namespace

import numpy as np
import plotly.graph_objects as go
import pytest

from odin_cosim.errors import InputError
from odin_cosim.model.allocation import allocation_matrix
from odin_cosim.model.dynamics import ode_function
from odin_cosim.model.linearization import linearize
from odin_cosim.model.parameters import preset
from odin_cosim.verify import linear as lin
from odin_cosim.cli.linearize import format_summary, linearize_command

PRESETS = ("paper", "hydro")


@pytest.fixture(scope="module")
def hydro_analysis(fmu_path):
    return lin.analyze("hydro", fmu_path=fmu_path)


# --------------------------------------------------------------------------- operating points


def test_cruise_trim_balances_drag():
    params = preset("hydro")
    ode = ode_function(saturate=True)
    points = lin.operating_points(params, 0.5)
    assert [p.name for p in points] == ["hover", "surge", "sway", "heave", "diagonal"]
    for p in points:
        xdot = np.array(ode(p.x0, p.u0, p.current, params.to_vector())).ravel()
        assert np.max(np.abs(xdot[6:12])) < 1e-10, p.name
        assert math.isclose(float(np.linalg.norm(p.x0[6:9])), p.speed, abs_tol=1e-12)
    surge = points[1]
    tau = allocation_matrix(params) @ surge.u0
    drag = params.damping_linear_x * 0.5 + params.damping_quadratic_x * 0.25
    assert tau[0] == pytest.approx(drag, rel=1e-10)
    # minimum norm: no component in the null space of E
    null = np.linalg.svd(allocation_matrix(params))[2][6:]
    assert np.max(np.abs(null @ surge.u0)) < 1e-10


def test_paper_cruise_needs_no_thrust():
    for p in lin.operating_points(preset("paper"), 0.5):
        assert np.max(np.abs(p.u0)) < 1e-12, p.name


def test_untrimmable_speed_and_bad_arguments_are_rejected():
    with pytest.raises(InputError, match="thrust_max"):
        lin.operating_points(preset("hydro"), 5.0)
    with pytest.raises(InputError, match="-0.5"):
        lin.operating_points(preset("hydro"), -0.5)
    with pytest.raises(InputError, match="'submarine'"):
        lin.analyze("submarine", include_fmu=False)
    with pytest.raises(InputError, match="nan"):
        lin.analyze("hydro", sample_time=float("nan"), include_fmu=False)


# --------------------------------------------------------------------------- Jacobians


@pytest.mark.parametrize("vehicle", PRESETS)
def test_fmu_jacobians_match_casadi(fmu_path, vehicle):
    params = preset(vehicle)
    points = lin.operating_points(params, 0.5)
    with lin.FMULinearizer(fmu_path, params) as fmu:
        for p in points:
            a_f, b_f, xdot_f = fmu.jacobians(p.x0, p.u0, p.current)
            ref = linearize(params, p.x0, p.u0, p.current, saturate=True)
            agreement = lin.jacobian_agreement(ref.a, ref.b, a_f, b_f)
            assert agreement["agree"], (p.name, agreement)
            assert agreement["relative_diff"] <= 1e-8
            xdot = np.array(ode_function()(p.x0, p.u0, p.current, params.to_vector())).ravel()
            assert np.max(np.abs(xdot_f - xdot)) < 1e-12


def test_fmu_jacobians_are_point_dependent_and_match_finite_differences(fmu_path):
    params = preset("hydro")
    hover, surge = lin.operating_points(params, 0.5)[:2]
    with lin.FMULinearizer(fmu_path, params) as fmu:
        a_h, _, _ = fmu.jacobians(hover.x0, hover.u0)
        a_s, _, _ = fmu.jacobians(surge.x0, surge.u0)
        # quadratic drag: d(|u| u)/du = 2 |u| is zero at hover and not at cruise
        assert abs(a_s[6, 6] - a_h[6, 6]) > 0.1
        h = 1e-6
        a_fd = np.empty((12, 12))
        for j in range(12):
            e = np.zeros(12)
            e[j] = h
            a_fd[:, j] = (fmu.jacobians(surge.x0 + e, surge.u0)[2] - fmu.jacobians(surge.x0 - e, surge.u0)[2]) / (2 * h)
    assert np.max(np.abs(a_fd - a_s)) < 1e-6


def test_fmu_with_other_parameters_is_detected(fmu_path):
    hydro = preset("hydro")
    surge = lin.operating_points(hydro, 0.5)[1]
    ref = linearize(hydro, surge.x0, surge.u0, saturate=True)
    with lin.FMULinearizer(fmu_path, preset("paper")) as fmu:
        a_f, b_f, _ = fmu.jacobians(surge.x0, surge.u0)
    assert not lin.jacobian_agreement(ref.a, ref.b, a_f, b_f)["agree"]


def test_unreadable_fmu_is_an_fmu_error(tmp_path):
    from odin_cosim.errors import FMUError

    bogus = tmp_path / "bogus.fmu"
    bogus.write_text("not a zip", encoding="utf-8")
    with pytest.raises(FMUError, match="bogus.fmu"):
        lin.FMULinearizer(bogus, preset("hydro"))
    with pytest.raises(InputError, match="missing.fmu"):
        lin.FMULinearizer(tmp_path / "missing.fmu", preset("hydro"))


# --------------------------------------------------------------------------- controllability


@pytest.mark.parametrize("vehicle", PRESETS)
def test_full_and_single_failure_controllability(vehicle):
    params = preset(vehicle)
    for p in lin.operating_points(params, 0.5):
        model = linearize(params, p.x0, p.u0, p.current)
        full = lin.controllability(model.a, model.b)
        assert full["rank"] == 12 and full["pbh_rank"] == 12 and full["controllable"], p.name
        rows = lin.failure_controllability(model.a, model.b, 1)
        assert [r["failed"] for r in rows] == [[j] for j in range(1, 9)]
        lost = [r["failed"] for r in rows if not r["controllable"]]
        assert lost == [], (p.name, lost)


def test_double_failure_of_one_thruster_group_loses_controllability():
    """Two failed horizontal thrusters leave 2 forces for surge, sway and yaw: rank 11 (the check can fail)."""
    model = linearize(preset("paper"))
    rows = {tuple(r["failed"]): r for r in lin.failure_controllability(model.a, model.b, 2)}
    assert len(rows) == 28
    same_group = [(i, j) for g in ((1, 2, 3, 4), (5, 6, 7, 8)) for i in g for j in g if i < j]
    for pair in same_group:
        assert not rows[pair]["controllable"], pair
        assert rows[pair]["rank"] < 12
    for pair, row in rows.items():
        if pair not in same_group:
            assert row["controllable"], pair


def test_zero_input_matrix_is_uncontrollable():
    model = linearize(preset("hydro"))
    result = lin.controllability(model.a, np.zeros_like(model.b))
    assert result["rank"] == 0 and not result["controllable"]


# --------------------------------------------------------------------------- stability


@pytest.mark.parametrize("vehicle", PRESETS)
def test_terminal_lqr_is_schur_stable(vehicle):
    design = lin.lqr_design(preset(vehicle))
    assert lin.spectral_radius(design["a_cl"]) < 1.0
    assert lin.is_schur_stable(design["a_cl"])
    # the open loop is not: integrators at z = 1
    assert not lin.is_schur_stable(design["a_d"])


@pytest.mark.parametrize("vehicle", PRESETS)
def test_destabilizing_gain_is_detected(vehicle):
    design = lin.lqr_design(preset(vehicle))
    flipped = design["a_d"] + design["b_d"] @ design["k"]  # u = +K x
    assert lin.spectral_radius(flipped) > 1.0
    assert not lin.is_schur_stable(flipped)


@pytest.mark.parametrize("vehicle", PRESETS)
def test_unconstrained_mpc_gain_stabilizes(vehicle):
    from odin_cosim.control.ocp import OCPSettings

    params = preset(vehicle)
    design = lin.lqr_design(params)
    settings = OCPSettings(terminal_weight=design["p"])
    a_d, b_d = lin.hover_discrete(params, settings.sample_time)
    gain = lin.unconstrained_mpc_gain(a_d, b_d, settings, design["p"])
    assert gain.kx.shape == (8, 12) and gain.ku.shape == (8, 8)
    closed = lin.mpc_closed_loop(a_d, b_d, gain)
    assert closed.shape == (20, 20)
    assert lin.spectral_radius(closed) < 1.0
    wrong = lin.mpc_closed_loop(a_d, b_d, lin.MPCGain(-gain.kx, gain.ku))
    assert lin.spectral_radius(wrong) > 1.0


def test_mpc_gain_matches_the_casadi_ocp():
    """Central differences of the IPOPT solution of the real OCP reproduce the condensed gain."""
    from odin_cosim.control.ocp import OCPSettings

    params = preset("hydro")
    design = lin.lqr_design(params)
    settings = OCPSettings(terminal_weight=design["p"])
    a_d, b_d = lin.hover_discrete(params, settings.sample_time)
    gain = lin.unconstrained_mpc_gain(a_d, b_d, settings, design["p"])
    fd = lin.ocp_gain_finite_difference(params, settings)
    scale = np.max(np.abs(gain.kx))
    assert np.max(np.abs(fd.kx - gain.kx)) < 1e-4 * scale
    assert np.max(np.abs(fd.ku - gain.ku)) < 1e-4 * scale
    # without the rate term the condensed gain is a different law: the comparison discriminates
    other = lin.unconstrained_mpc_gain(a_d, b_d, OCPSettings(rate_weight=0.0), design["p"])
    assert np.max(np.abs(other.kx - fd.kx)) > 1e-2 * scale


def test_hover_discrete_substeps_compose():
    params = preset("hydro")
    a1, b1 = lin.hover_discrete(params, 0.1, 1)
    a4, b4 = lin.hover_discrete(params, 0.1, 4)
    assert np.max(np.abs(a4 - a1)) < 1e-4 and np.max(np.abs(b4 - b1)) < 1e-4
    with pytest.raises(ValueError, match="0"):
        lin.hover_discrete(params, 0.1, 0)


# --------------------------------------------------------------------------- margins


def test_margins_are_finite_and_positive_for_hydro(hydro_analysis):
    rows = {(m["channel"], m["loop"]): m for m in hydro_analysis.margins}
    assert set(rows) == {(c, lp) for c in ("surge", "heave") for lp in ("others_open", "others_closed")}
    for key, m in rows.items():
        assert math.isfinite(m["gain_margin"]) and m["gain_margin"] > 1.0, key
        assert 0.0 < m["phase_margin"] < 180.0, key
        assert math.isfinite(m["gain_crossover"]) and m["gain_crossover"] > 0, key
        assert m["phase_crossover"] > 0, key
        assert m["closed_loop_stable"] and m["margins_verified"], key
        # python-control on the same frequency data agrees on the phase margin
        assert m["phase_margin_python_control"] == pytest.approx(m["phase_margin"], abs=0.5), key


def test_gain_beyond_the_margin_destabilizes():
    params = preset("hydro")
    design = lin.lqr_design(params)
    e_matrix = allocation_matrix(params)
    loop = lin.channel_loop(design["a_d"], design["b_d"], design["k"], e_matrix, 0, 0.1, others="closed")
    gm = lin.loop_margins(loop)["gain_margin"]
    b = np.linalg.pinv(e_matrix)[:, 0]
    c = e_matrix[0]
    base = design["a_d"] - design["b_d"] @ (np.eye(8) - np.outer(b, c)) @ design["k"]
    channel = design["b_d"] @ np.outer(b, c) @ design["k"]
    assert lin.spectral_radius(base - 1.0 * channel) < 1.0
    assert lin.spectral_radius(base - 0.98 * gm * channel) < 1.0
    assert lin.spectral_radius(base - 1.02 * gm * channel) > 1.0


def test_margins_flag_an_unstable_loop():
    design = lin.lqr_design(preset("hydro"))
    e_matrix = allocation_matrix(preset("hydro"))
    loop = lin.channel_loop(design["a_d"], design["b_d"], -design["k"], e_matrix, 0, 0.1, others="open")
    m = lin.loop_margins(loop)
    assert not m["closed_loop_stable"]
    assert not m["margins_verified"]


def test_channel_loop_argument_checks():
    design = lin.lqr_design(preset("hydro"))
    e_matrix = allocation_matrix(preset("hydro"))
    with pytest.raises(ValueError, match="'sideways'"):
        lin.channel_loop(design["a_d"], design["b_d"], design["k"], e_matrix, 0, 0.1, others="sideways")
    with pytest.raises(ValueError, match="7"):
        lin.channel_loop(design["a_d"], design["b_d"], design["k"], e_matrix, 7, 0.1)


# --------------------------------------------------------------------------- results and command


def test_analysis_passes_and_serializes(hydro_analysis):
    a = hydro_analysis
    assert a.passed, [c for c in a.checks if not c["passed"]]
    names = {c["check"] for c in a.checks}
    assert names == {
        "jacobians_agree",
        "controllable",
        "single_failure_controllable",
        "lqr_schur_stable",
        "mpc_schur_stable",
        "mpc_gain_matches_ocp",
        "margins",
    }
    data = json.loads(json.dumps(a.to_dict(), allow_nan=False))
    assert data["vehicle"] == "hydro" and data["passed"] is True
    assert len(data["jacobians"]) == 5
    assert {s["loop"] for s in data["stability"]} == {"open_loop", "lqr", "mpc"}
    assert len(data["poles"]["mpc"]) == 20 and len(data["poles"]["mpc"][0]) == 2
    assert len(data["matrices"]["lqr_gain"]) == 8
    figs = a.figures()
    assert set(figs) == {"poles", "bode"}
    assert all(isinstance(f, go.Figure) for f in figs.values())
    assert len(figs["poles"].data) == 4  # unit circle + three pole sets
    assert len(figs["bode"].data) == 8  # 4 loops x (magnitude, phase)


def test_analysis_without_fmu_skips_the_comparison():
    a = lin.analyze("paper", include_fmu=False, check_ocp=False)
    assert a.jacobians == [] and a.fmu_path is None
    assert "jacobians_agree" not in {c["check"] for c in a.checks}
    assert a.passed
    assert "not run" in format_summary(a)


def test_linearize_command_writes_json(tmp_path, capsys, fmu_path):
    out = tmp_path / "sub" / "paper.json"
    code = linearize_command(Namespace(vehicle="paper", out=out))
    assert code == 0
    text = capsys.readouterr().out
    for needle in ("operating points", "spectral radii", "stability margins", "verdict: all checks passed"):
        assert needle in text
    data = json.loads(out.read_text(encoding="utf-8"))
    assert data["vehicle"] == "paper" and data["passed"] is True


def test_linearize_command_rejects_unknown_vehicle(tmp_path):
    with pytest.raises(InputError, match="'nope'"):
        linearize_command(Namespace(vehicle="nope", out=tmp_path / "x.json"))
    assert not (tmp_path / "x.json").exists()
