"""Linear analysis of the ODIN model and its controllers (python-control).

What :func:`analyze` checks, for one vehicle preset:

1. **Jacobians, CasADi vs FMU.**  The model is linearized at hover and at
   cruise (``cruise_speed`` along surge, sway, heave and a diagonal, with the
   minimum-norm thrust that balances drag) from the CasADi model
   (:func:`odin_cosim.model.linearization.linearize`) and from the FMU through
   fmpy's Model-Exchange interface (``fmi2GetDirectionalDerivative``, one seed
   column at a time).  They must agree to ``1e-8`` relative.
2. **Controllability** of ``(A, B)`` (B already contains the allocation E):
   the rank of ``control.ctrb(A, B)`` with all 8 thrusters and with every
   single thruster failed (its column of B removed), confirmed by the PBH test;
   double failures at hover are tabulated too.
3. **Terminal LQR** ``A_d - B_d K`` (the NMPC's terminal cost, discrete RK4
   model at ``sample_time``) is Schur stable.
4. **Unconstrained NMPC gain.**  The condensed linear-quadratic version of the
   tracking OCP (horizon, control horizon with held inputs, stage weights,
   input and rate weights, terminal ``P``) gives a linear law
   ``du_0 = -K_x dx - K_u du_prev``; the closed loop on the state augmented with
   the previous input is Schur stable.  The gain is checked against central
   finite differences of the actual CasADi OCP solved by IPOPT.
5. **Stability margins** of the surge and heave loops of the LQR, broken at
   the input in the force direction ``E^+ e_i``: the loop alone (every other
   channel open, ``L = e_i^T E K (zI - A)^-1 B E^+ e_i``) and loop-at-a-time
   (the other channels closed).

The parts live in their own modules and are re-exported here:
:mod:`~odin_cosim.verify.operating_points`, :mod:`~odin_cosim.verify.fmu_jacobian`,
:mod:`~odin_cosim.verify.linear_checks`, :mod:`~odin_cosim.verify.mpc_gain` and
:mod:`~odin_cosim.verify.loop_margins` (which says why the margins are not
taken from ``control.stability_margins`` alone).  This module collects them
into a :class:`LinearAnalysis`.  See ``docs/verification.md``.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from odin_cosim.model.allocation import allocation_matrix
from odin_cosim.model.dynamics import ode_function
from odin_cosim.model.linearization import linearize
from odin_cosim.verify.fmu_jacobian import FMULinearizer
from odin_cosim.verify.linear_checks import (
    JACOBIAN_RTOL,
    controllability,
    failure_controllability,
    is_schur_stable,
    jacobian_agreement,
    spectral_radius,
)
from odin_cosim.verify.loop_margins import bode_data, channel_loop, loop_margins, minimal_realization
from odin_cosim.verify.mpc_gain import (
    MPCGain,
    _settings,
    hover_discrete,
    lqr_design,
    mpc_closed_loop,
    ocp_gain_finite_difference,
    unconstrained_mpc_gain,
)
from odin_cosim.verify.operating_points import (
    DIRECTIONS,
    OperatingPoint,
    _positive_finite,
    operating_points,
    resolve_vehicle,
    trim_thrust,
)

__all__ = [
    "DIRECTIONS",
    "JACOBIAN_RTOL",
    "OperatingPoint",
    "MPCGain",
    "LinearAnalysis",
    "analyze",
    "resolve_vehicle",
    "trim_thrust",
    "operating_points",
    "FMULinearizer",
    "jacobian_agreement",
    "controllability",
    "failure_controllability",
    "spectral_radius",
    "is_schur_stable",
    "lqr_design",
    "hover_discrete",
    "unconstrained_mpc_gain",
    "mpc_closed_loop",
    "ocp_gain_finite_difference",
    "channel_loop",
    "minimal_realization",
    "loop_margins",
    "bode_data",
]

_CHANNELS = {"surge": 0, "heave": 2}
_LOOPS = ("others_open", "others_closed")


def _json_safe(value):
    if isinstance(value, dict):
        return {str(k): _json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_safe(v) for v in value]
    if isinstance(value, np.ndarray):
        if np.iscomplexobj(value):
            return [[_json_safe(float(z.real)), _json_safe(float(z.imag))] for z in value.ravel()]
        return _json_safe(value.tolist())
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        v = float(value)
        return v if math.isfinite(v) else None
    if isinstance(value, complex):
        return [_json_safe(value.real), _json_safe(value.imag)]
    if isinstance(value, Path):
        return str(value)
    return value


@dataclass
class LinearAnalysis:
    """Result of :func:`analyze`.

    Tables are lists of dicts (one per row).  Non-finite numbers (an infinite
    gain margin) become ``None`` in :meth:`to_dict`.
    """

    vehicle: str
    """Preset name (or ``"custom"``)."""
    sample_time: float
    """Controller period Ts (s) of the discrete models."""
    cruise_speed: float
    """Speed of the cruise operating points (m/s)."""
    operating_points: list = field(default_factory=list)
    """Name, direction, speed, body velocity, trim thrust, largest real part
    of the continuous A's eigenvalues."""
    jacobians: list = field(default_factory=list)
    """CasADi vs FMU per operating point (:func:`jacobian_agreement` keys and ``xdot_diff``); empty without the FMU."""
    controllability: list = field(default_factory=list)
    """Per operating point: ranks with all thrusters and which single failures keep full controllability."""
    single_failures: list = field(default_factory=list)
    """Per operating point and failed thruster: ranks and verdict."""
    double_failures: list = field(default_factory=list)
    """At hover, per pair of failed thrusters."""
    stability: list = field(default_factory=list)
    """Spectral radii: open loop, terminal LQR, unconstrained MPC."""
    mpc_gain_check: dict | None = None
    """Condensed gain vs finite differences of the CasADi OCP (None: not checked)."""
    margins: list = field(default_factory=list)
    """Surge and heave loops (others open / closed), :func:`loop_margins` keys."""
    bode: dict = field(default_factory=dict)
    """``"surge/others_open"`` etc. to :func:`bode_data` dicts."""
    poles: dict = field(default_factory=dict)
    """``"open_loop"``, ``"lqr"``, ``"mpc"`` to complex eigenvalue arrays."""
    matrices: dict = field(default_factory=dict)
    """Hover ``a``, ``b`` (continuous), ``a_d``, ``b_d``, ``lqr_gain``,
    ``terminal_cost``, ``mpc_kx``, ``mpc_ku``."""
    checks: list = field(default_factory=list)
    """``{"check", "passed", "detail"}`` for every verdict."""
    fmu_path: str | None = None
    """The FMU the Jacobians were compared with (None: not compared)."""

    @property
    def passed(self) -> bool:
        """True when every check passed."""
        return all(c["passed"] for c in self.checks)

    def check(self, name: str) -> dict:
        """The check called ``name``."""
        for c in self.checks:
            if c["check"] == name:
                return c
        raise KeyError(f"check {name!r} is not in {[c['check'] for c in self.checks]}")

    def to_dict(self) -> dict:
        """JSON-safe dict of everything (complex numbers as ``[re, im]``)."""
        return _json_safe(
            {
                "vehicle": self.vehicle,
                "sample_time": self.sample_time,
                "cruise_speed": self.cruise_speed,
                "fmu_path": self.fmu_path,
                "passed": self.passed,
                "checks": self.checks,
                "operating_points": self.operating_points,
                "jacobians": self.jacobians,
                "controllability": self.controllability,
                "single_failures": self.single_failures,
                "double_failures": self.double_failures,
                "stability": self.stability,
                "mpc_gain_check": self.mpc_gain_check,
                "margins": self.margins,
                "bode": self.bode,
                "poles": self.poles,
                "matrices": self.matrices,
            }
        )

    def figures(self) -> dict:
        """Plotly figures: ``"poles"`` (complex plane, unit circle) and ``"bode"``."""
        from odin_cosim.verify.linear_plots import bode_figure, pole_figure

        return {
            "poles": pole_figure(self.poles, title=f"Poles at hover ({self.vehicle}, Ts = {self.sample_time:g} s)"),
            "bode": bode_figure(self.bode, title=f"LQR loops broken at the input ({self.vehicle})"),
        }


# --------------------------------------------------------------------------- entry point


def analyze(
    vehicle="hydro",
    *,
    fmu_path=None,
    sample_time: float = 0.1,
    cruise_speed: float = 0.5,
    include_fmu: bool = True,
    check_ocp: bool = True,
    settings=None,
) -> LinearAnalysis:
    """Linear analysis of one vehicle: Jacobians, controllability, stability, margins.

    Parameters
    ----------
    vehicle : str or VehicleParameters
        Preset name (``"paper"``, ``"hydro"``) or parameters.
    fmu_path : str or Path, optional
        The FMU to compare with; None builds or reuses it (``ensure_fmu()``).
    sample_time : float
        Controller period Ts (s) of the discrete models, > 0.
    cruise_speed : float
        Speed of the cruise operating points (m/s), > 0.
    include_fmu : bool
        False skips the FMU comparison.
    check_ocp : bool
        False skips the finite-difference check of the NMPC gain against the
        CasADi OCP (about 40 IPOPT solves).
    settings : odin_cosim.control.ocp.OCPSettings, optional
        NMPC settings (weights, horizons); defaults to ``OCPSettings`` at
        ``sample_time`` (a given one must have that sample time).  Its
        ``terminal_weight`` is replaced by the LQR's.

    Raises
    ------
    InputError
        Unknown vehicle, invalid numbers, or an untrimmable cruise speed.
    FMUError
        The FMU failed.
    """
    name, params = resolve_vehicle(vehicle)
    sample_time = _positive_finite("sample_time", sample_time)
    cruise_speed = _positive_finite("cruise_speed", cruise_speed)
    settings = _settings(settings, sample_time)
    out = LinearAnalysis(vehicle=name, sample_time=sample_time, cruise_speed=cruise_speed)

    points = operating_points(params, cruise_speed)
    models = {p.name: linearize(params, p.x0, p.u0, p.current, saturate=True) for p in points}
    out.operating_points = [_point_row(p, models[p.name]) for p in points]
    if include_fmu:
        _compare_with_fmu(out, points, models, params, fmu_path)
    _check_controllability(out, points, models)
    lqr = lqr_design(params, settings)
    settings = dataclasses.replace(settings, terminal_weight=lqr["p"])
    gain, a_mpc = _check_stability(out, params, settings, lqr)
    if check_ocp:
        _check_mpc_gain(out, params, settings, gain)
    _check_margins(out, params, settings, lqr)
    out.poles = {
        "open_loop": np.linalg.eigvals(lqr["a_d"]),
        "lqr": np.linalg.eigvals(lqr["a_cl"]),
        "mpc": np.linalg.eigvals(a_mpc),
    }
    hover = models["hover"]
    out.matrices = {
        "a": hover.a,
        "b": hover.b,
        "a_d": lqr["a_d"],
        "b_d": lqr["b_d"],
        "lqr_gain": lqr["k"],
        "terminal_cost": lqr["p"],
        "mpc_kx": gain.kx,
        "mpc_ku": gain.ku,
    }
    return out


def _check(out: LinearAnalysis, name: str, passed, detail: str) -> None:
    out.checks.append({"check": name, "passed": passed, "detail": detail})


def _point_row(p: OperatingPoint, model) -> dict:
    """The operating-point table's row of ``p``."""
    eig = np.linalg.eigvals(model.a)
    return {
        "point": p.name,
        "direction": list(p.direction) if p.direction else None,
        "speed": p.speed,
        "nu": p.x0[6:12].tolist(),
        "thrust": p.u0.tolist(),
        "max_thrust": float(np.max(np.abs(p.u0))),
        "max_real_eigenvalue": float(np.max(eig.real)),
    }


def _compare_with_fmu(out: LinearAnalysis, points, models: dict, params, fmu_path) -> None:
    """1. CasADi vs FMU Jacobians at every operating point (``jacobians_agree``)."""
    if fmu_path is None:
        from odin_cosim.fmu.build import ensure_fmu

        fmu_path = ensure_fmu()
    out.fmu_path = str(fmu_path)
    ode = ode_function(saturate=True)
    with FMULinearizer(fmu_path, params) as fmu:
        for p in points:
            a_f, b_f, xdot_f = fmu.jacobians(p.x0, p.u0, p.current)
            xdot = np.array(ode(p.x0, p.u0, p.current, params.to_vector())).ravel()
            row = {"point": p.name}
            row.update(jacobian_agreement(models[p.name].a, models[p.name].b, a_f, b_f))
            row["xdot_diff"] = float(np.max(np.abs(xdot_f - xdot)))
            out.jacobians.append(row)
    worst = max(r["relative_diff"] for r in out.jacobians)
    _check(
        out, "jacobians_agree", all(r["agree"] for r in out.jacobians),
        f"CasADi vs FMU at {len(points)} points: max relative difference {worst:.3g} (tolerance {JACOBIAN_RTOL:g})",
    )


def _check_controllability(out: LinearAnalysis, points, models: dict) -> None:
    """2. Controllability with every thruster, with each single failure, and double failures at hover."""
    all_single_ok = True
    for p in points:
        lin = models[p.name]
        full = controllability(lin.a, lin.b)
        singles = failure_controllability(lin.a, lin.b, 1)
        for s in singles:
            rest = {k: v for k, v in s.items() if k != "failed"}
            out.single_failures.append({"point": p.name, "thruster": s["failed"][0], **rest})
        kept = [s["failed"][0] for s in singles if s["controllable"]]
        lost = [s["failed"][0] for s in singles if not s["controllable"]]
        all_single_ok = all_single_ok and full["controllable"] and not lost
        out.controllability.append({"point": p.name, **full, "single_failures_kept": kept, "single_failures_lost": lost})
    hover = models["hover"]
    out.double_failures = [
        {"thrusters": d["failed"], **{k: d[k] for k in d if k != "failed"}}
        for d in failure_controllability(hover.a, hover.b, 2)
    ]
    _check(
        out, "controllable", all(c["controllable"] for c in out.controllability),
        "rank ctrb(A, B) = " + ", ".join(f"{c['point']} {c['rank']}" for c in out.controllability),
    )
    _check(
        out, "single_failure_controllable", bool(all_single_ok),
        "; ".join(f"{c['point']}: {len(c['single_failures_kept'])}/8 kept" for c in out.controllability),
    )


def _check_stability(out: LinearAnalysis, params, settings, lqr: dict) -> tuple[MPCGain, np.ndarray]:
    """3. and 4. Spectral radii of the open loop, the terminal LQR and the unconstrained MPC.

    Returns the MPC gain and its closed-loop matrix.
    """
    rho_open = spectral_radius(lqr["a_d"])
    rho_lqr = spectral_radius(lqr["a_cl"])
    out.stability.append({"loop": "open_loop", "spectral_radius": rho_open, "schur_stable": rho_open < 1.0})
    out.stability.append({"loop": "lqr", "spectral_radius": rho_lqr, "schur_stable": rho_lqr < 1.0})
    _check(out, "lqr_schur_stable", rho_lqr < 1.0, f"spectral radius {rho_lqr:.6f}")
    a_p, b_p = hover_discrete(params, settings.sample_time, settings.rk4_substeps)
    gain = unconstrained_mpc_gain(a_p, b_p, settings, lqr["p"])
    a_mpc = mpc_closed_loop(a_p, b_p, gain)
    rho_mpc = spectral_radius(a_mpc)
    out.stability.append({"loop": "mpc", "spectral_radius": rho_mpc, "schur_stable": rho_mpc < 1.0})
    _check(out, "mpc_schur_stable", rho_mpc < 1.0, f"spectral radius {rho_mpc:.6f}")
    return gain, a_mpc


def _check_mpc_gain(out: LinearAnalysis, params, settings, gain: MPCGain) -> None:
    """4. The condensed MPC gain against central finite differences of the CasADi OCP (IPOPT)."""
    fd = ocp_gain_finite_difference(params, settings)
    diff = max(float(np.max(np.abs(fd.kx - gain.kx))), float(np.max(np.abs(fd.ku - gain.ku))))
    scale = max(float(np.max(np.abs(gain.kx))), float(np.max(np.abs(gain.ku))))
    out.mpc_gain_check = {
        "max_abs_diff": diff,
        "gain_scale": scale,
        "relative_diff": diff / scale,
        "rtol": 1e-3,
        "agree": diff <= 1e-3 * scale,
    }
    _check(
        out, "mpc_gain_matches_ocp", bool(out.mpc_gain_check["agree"]),
        f"condensed vs IPOPT finite differences: relative difference {diff / scale:.3g}",
    )


def _check_margins(out: LinearAnalysis, params, settings, lqr: dict) -> None:
    """5. Gain and phase margins of the surge and heave LQR loops, alone and loop-at-a-time."""
    e_matrix = allocation_matrix(params)
    for channel, axis in _CHANNELS.items():
        for loop_name in _LOOPS:
            others = loop_name.split("_")[1]
            loop = channel_loop(lqr["a_d"], lqr["b_d"], lqr["k"], e_matrix, axis, settings.sample_time, others=others)
            row = {"channel": channel, "loop": loop_name}
            row.update(loop_margins(loop))
            out.margins.append(row)
            out.bode[f"{channel}/{loop_name}"] = bode_data(loop)
    ok = all(
        m["closed_loop_stable"]
        and m["margins_verified"]
        and math.isfinite(m["gain_margin"])
        and m["gain_margin"] > 1.0
        and 0.0 < m["phase_margin"] < 180.0
        for m in out.margins
    )
    _check(
        out, "margins", bool(ok),
        "; ".join(
            f"{m['channel']} ({m['loop']}): GM {m['gain_margin_db']:.2f} dB, PM {m['phase_margin']:.1f} deg"
            for m in out.margins
        ),
    )
