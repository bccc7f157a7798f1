"""Code generation for the ODIN FMU: variables, ``config.h``, CasADi C code, build header.

The variable layout (names, value references, blocks, parameter checks) is
written into ``config.h`` from the Python model (``STATE_NAMES``,
``THRUSTER_NAMES``, ``CURRENT_NAMES``, ``PARAMETER_NAMES`` and the
``positive`` / ``nonnegative`` flags of ``VehicleParameters``), so that the C
glue, ``modelDescription.xml`` and the CasADi parameter vector agree by
construction.  Private to :mod:`odin_cosim.fmu.build`.
"""

from __future__ import annotations

import ast
from dataclasses import dataclass, fields
from pathlib import Path

import casadi as ca

from odin_cosim.errors import FMUError
from odin_cosim.model import (CURRENT_NAMES, N_CURRENT, N_PARAMS, N_STATES, N_THRUSTERS, PARAMETER_NAMES,
                              PARAMETER_UNITS, PRESETS, STATE_NAMES, THRUSTER_NAMES, dynamics, parameters)
from odin_cosim.model.parameters import PARAMETER_SOURCES

__all__ = [
    "Variable",
    "RK4_STEP_DEFAULT",
    "generate_config",
    "variables",
    "structural_dependencies",
    "generate_casadi",
    "generate_build_header",
]

RK4_STEP_DEFAULT = 0.01
"""Default internal RK4 step of the Co-Simulation interface (s)."""

_CASADI_FILE = "odin_casadi.c"

STATE_UNITS = ("m", "m", "m", "rad", "rad", "rad", "m/s", "m/s", "m/s", "rad/s", "rad/s", "rad/s")
_DERIVATIVE_UNITS = ("m/s", "m/s", "m/s", "rad/s", "rad/s", "rad/s", "m/s2", "m/s2", "m/s2", "rad/s2", "rad/s2", "rad/s2")
_STATE_DESCRIPTIONS = (
    "North (inertial x) position",
    "East (inertial y) position",
    "Down (inertial z) position",
    "Roll angle (Z-Y-X Euler)",
    "Pitch angle (Z-Y-X Euler)",
    "Yaw angle (Z-Y-X Euler)",
    "Surge velocity relative to the water (body x)",
    "Sway velocity relative to the water (body y)",
    "Heave velocity relative to the water (body z)",
    "Roll rate (body x)",
    "Pitch rate (body y)",
    "Yaw rate (body z)",
)


@dataclass(frozen=True)
class Variable:
    """One scalar variable of the FMU, in value-reference order.

    ``time`` (kind ``"time"``, vr 0) is the independent variable: the C code
    answers ``fmi2GetReal`` on it, but the FMI 2.0 ``modelDescription.xml``
    leaves it implicit (see :func:`odin_cosim.fmu._description.model_description`).
    """

    name: str
    vr: int
    kind: str  # time | state | derivative | thruster | current | parameter | rk4_step
    causality: str
    variability: str
    initial: str | None
    unit: str
    description: str
    start: float | None = None
    derivative_of: int | None = None  # value reference of the state, for der(...) variables
    minimum: float | None = None


def _expected_check(name: str) -> str:
    meta = {f.name: f.metadata for f in fields(parameters.VehicleParameters)}[name]
    if meta["positive"]:
        return "POSITIVE"
    if meta["nonnegative"]:
        return "NONNEGATIVE"
    return "ANY"


def _attribute_docstrings() -> dict[str, str]:
    """The attribute docstrings of :class:`VehicleParameters` (read from its source)."""
    tree = ast.parse(Path(parameters.__file__).read_text(encoding="utf-8"))
    docs: dict[str, str] = {}
    for node in ast.walk(tree):
        if isinstance(node, ast.ClassDef) and node.name == "VehicleParameters":
            body = node.body
            for first, second in zip(body, body[1:]):
                if (
                    isinstance(first, ast.AnnAssign)
                    and isinstance(first.target, ast.Name)
                    and isinstance(second, ast.Expr)
                    and isinstance(second.value, ast.Constant)
                    and isinstance(second.value.value, str)
                ):
                    docs[first.target.id] = " ".join(second.value.value.split())
    return docs


def variables() -> list[Variable]:
    """All FMU variables in value-reference order (time, states, der, inputs, parameters, rk4_step)."""
    docs = _attribute_docstrings()
    paper = PRESETS["paper"]
    out: list[Variable] = [
        Variable("time", 0, "time", "independent", "continuous", None, "s", "Simulation time")
    ]
    for i, name in enumerate(STATE_NAMES):
        out.append(Variable(name, len(out), "state", "output", "continuous", "exact", STATE_UNITS[i],
                            _STATE_DESCRIPTIONS[i], start=0.0))
    for i, name in enumerate(STATE_NAMES):
        out.append(Variable(f"der({name})", len(out), "derivative", "local", "continuous", "calculated",
                            _DERIVATIVE_UNITS[i], f"Derivative of {name}", derivative_of=1 + i))
    for i, name in enumerate(THRUSTER_NAMES):
        out.append(Variable(name, len(out), "thruster", "input", "continuous", None, "N",
                            f"Force of thruster {i + 1} (paper eq. 12 column {i + 1}); saturated at "
                            "+-thrust_max", start=0.0))
    for axis, name in zip("xyz", CURRENT_NAMES):
        out.append(Variable(name, len(out), "current", "input", "continuous", None, "m/s",
                            f"Ocean current velocity, inertial {axis} (constant, irrotational)", start=0.0))
    for name in PARAMETER_NAMES:
        check = _expected_check(name)
        rule = {"POSITIVE": " Must be > 0.", "NONNEGATIVE": " Must be >= 0.", "ANY": ""}[check]
        doc = docs.get(name, name)
        out.append(Variable(name, len(out), "parameter", "parameter", "fixed", "exact", PARAMETER_UNITS[name],
                            f"{doc} Paper value: {PARAMETER_SOURCES[name]}.{rule}",
                            start=float(getattr(paper, name)),
                            minimum=0.0 if check == "NONNEGATIVE" else None))
    out.append(Variable("rk4_step", len(out), "rk4_step", "parameter", "fixed", "exact", "s",
                        "Co-Simulation: fixed RK4 sub-step; the last sub-step of a communication step is "
                        "shortened to end on it. Must be > 0.", start=RK4_STEP_DEFAULT))
    return out


def _ode() -> tuple[ca.Function, ca.Function]:
    f = dynamics.ode_function(saturate=True)
    df = f.forward(1)
    expected_in = ["x", "u", "v_c", "p", "out_xdot", "fwd_x", "fwd_u", "fwd_v_c", "fwd_p"]
    if f.name() != "odin_ode" or df.name() != "fwd1_odin_ode" or df.name_in() != expected_in:
        raise FMUError(
            f"CasADi produced {f.name()}/{df.name()} with inputs {df.name_in()}; model.c expects "
            f"odin_ode/fwd1_odin_ode with inputs {expected_in}"
        )
    return f, df


def structural_dependencies() -> tuple[list[list[int]], list[list[int]]]:
    """Structural dependencies of each state derivative, as 0-based column lists.

    Returns
    -------
    (runtime, initial)
        ``runtime[i]``: columns of ``[x; u; v_c]`` that ``xdot[i]`` depends on;
        ``initial[i]``: columns of ``[x; u; v_c; p]``.
    """
    f, _ = _ode()
    x = ca.SX.sym("x", N_STATES)
    u = ca.SX.sym("u", N_THRUSTERS)
    v_c = ca.SX.sym("v_c", N_CURRENT)
    p = ca.SX.sym("p", N_PARAMS)
    xdot = f(x, u, v_c, p)
    sparsity = ca.jacobian(xdot, ca.vertcat(x, u, v_c, p)).sparsity()
    n_runtime = N_STATES + N_THRUSTERS + N_CURRENT
    rows, cols = sparsity.get_triplet()
    initial: list[list[int]] = [[] for _ in range(N_STATES)]
    for r, c in zip(rows, cols):
        initial[r].append(c)
    initial = [sorted(cols_) for cols_ in initial]
    runtime = [[c for c in cols_ if c < n_runtime] for cols_ in initial]
    return runtime, initial


def generate_casadi(out_dir: Path) -> list[str]:
    """Write ``odin_casadi.c``/``.h`` (f and its forward derivative) into ``out_dir``; return the file names."""
    f, df = _ode()
    cg = ca.CodeGenerator(_CASADI_FILE, {"with_header": True, "with_export": False})
    cg.add(f)
    cg.add(df)
    cg.generate(str(out_dir) + "/")
    names = [_CASADI_FILE, _CASADI_FILE.replace(".c", ".h")]
    for name in names:
        if not (Path(out_dir) / name).is_file():
            raise FMUError(f"CasADi code generation did not write {name} in {out_dir}")
    return names


def _c_array(values) -> str:
    return "{" + ", ".join(repr(float(v)) for v in values) + "}"


def generate_build_header(out_dir: Path, guid: str) -> str:
    """Write ``odin_build.h`` (GUID and default values) into ``out_dir``; return its name."""
    paper = PRESETS["paper"].to_vector()
    text = "\n".join(
        [
            "/* odin_build.h -- generated by odin_cosim/fmu/build.py; do not edit. */",
            "#ifndef ODIN_BUILD_H",
            "#define ODIN_BUILD_H",
            "",
            f'#define ODIN_GUID "{guid}"',
            "",
            "/* the `paper` preset, PARAMETER_NAMES order */",
            f"#define ODIN_PARAMETER_DEFAULTS {_c_array(paper)}",
            f"#define ODIN_STATE_DEFAULTS {_c_array([0.0] * N_STATES)}",
            f"#define ODIN_RK4_STEP_DEFAULT {RK4_STEP_DEFAULT!r}",
            "",
            "#endif /* ODIN_BUILD_H */",
            "",
        ]
    )
    (Path(out_dir) / "odin_build.h").write_text(text, encoding="utf-8")
    return "odin_build.h"


def _x_macro(name: str, items: list[str], comment: str | None = None) -> list[str]:
    lines = [f"/* {comment} */"] if comment else []
    lines.append(f"#define {name}(X) \\")
    lines += [f"    {item} \\" for item in items[:-1]] + [f"    {items[-1]}", ""]
    return lines


def generate_config(out_dir: Path) -> str:
    """Write ``config.h`` (identifier, sizes, variable lists, value references) into ``out_dir``; return its name.

    The variable lists are X-macros: each is written once and expands, in the
    hand-written C, into the value-reference enum, the name table of the log
    messages and the checks of the parameter values.
    """
    n_params = len(PARAMETER_NAMES)
    vr_der = 1 + N_STATES
    vr_thr = vr_der + N_STATES
    vr_cur = vr_thr + N_THRUSTERS
    vr_par = vr_cur + N_CURRENT
    vr_rk4 = vr_par + n_params
    lines = [
        "/*",
        " * config.h -- the ODIN plant FMU: identifier, sizes and value references.",
        " * Generated by odin_cosim/fmu/_codegen.py from the Python model; do not edit.",
        " *",
        " * Value references, in this order:",
        " *   0            time (the implicit independent variable: answered by fmi2GetReal,",
        " *                not listed in the FMI 2.0 modelDescription.xml)",
        f" *   1  .. {vr_der - 1:<5}the {N_STATES} states (outputs)",
        f" *   {vr_der} .. {vr_thr - 1:<5}their derivatives der(...)",
        f" *   {vr_thr} .. {vr_cur - 1:<5}{THRUSTER_NAMES[0]} .. {THRUSTER_NAMES[-1]} (inputs, N)",
        f" *   {vr_cur} .. {vr_par - 1:<5}{'/'.join(CURRENT_NAMES)} (inputs, m/s, inertial frame)",
        f" *   {vr_par} .. {vr_rk4 - 1:<5}the {n_params} vehicle parameters, PARAMETER_NAMES order",
        f" *   {vr_rk4:<11}rk4_step (s), the Co-Simulation integration step",
        " */",
        "#ifndef ODIN_CONFIG_H",
        "#define ODIN_CONFIG_H",
        "",
        "#define MODEL_IDENTIFIER ODIN",
        '#define MODEL_IDENTIFIER_STRING "ODIN"',
        "",
        f"#define ODIN_N_STATES {N_STATES}",
        f"#define ODIN_N_THRUSTERS {N_THRUSTERS}",
        f"#define ODIN_N_CURRENT {N_CURRENT}",
        f"#define ODIN_N_PARAMS {n_params}",
        "#define ODIN_N_EVENT_INDICATORS 0",
        "",
    ]
    lines += _x_macro("ODIN_STATES", [f"X({n})" for n in STATE_NAMES],
                      "The state x = [eta; nu]: inertial pose and body velocity relative to the water.")
    lines += _x_macro("ODIN_THRUSTERS", [f"X({n})" for n in THRUSTER_NAMES])
    lines += _x_macro("ODIN_CURRENTS", [f"X({n})" for n in CURRENT_NAMES])
    lines += _x_macro("ODIN_PARAMETERS", [f"X({n}, {_expected_check(n)})" for n in PARAMETER_NAMES],
                      "X(name, check): check is POSITIVE (> 0), NONNEGATIVE (>= 0) or ANY (finite).")
    lines += [
        "typedef enum {",
        "    vr_time = 0,",
        "#define ODIN_X(name) vr_##name,",
        "    ODIN_STATES(ODIN_X)",
        "#undef ODIN_X",
        "#define ODIN_X(name) vr_der_##name,",
        "    ODIN_STATES(ODIN_X)",
        "#undef ODIN_X",
        "#define ODIN_X(name) vr_##name,",
        "    ODIN_THRUSTERS(ODIN_X)",
        "    ODIN_CURRENTS(ODIN_X)",
        "#undef ODIN_X",
        "#define ODIN_X(name, check) vr_##name,",
        "    ODIN_PARAMETERS(ODIN_X)",
        "#undef ODIN_X",
        "    vr_rk4_step,",
        "    ODIN_N_VARIABLES",
        "} ValueReference;",
        "",
        "/* First value reference of each block. */",
        f"#define ODIN_VR_STATES vr_{STATE_NAMES[0]}",
        f"#define ODIN_VR_DERIVATIVES vr_der_{STATE_NAMES[0]}",
        f"#define ODIN_VR_THRUSTERS vr_{THRUSTER_NAMES[0]}",
        f"#define ODIN_VR_CURRENTS vr_{CURRENT_NAMES[0]}",
        f"#define ODIN_VR_PARAMS vr_{PARAMETER_NAMES[0]}",
        "",
        "#endif /* ODIN_CONFIG_H */",
        "",
    ]
    (Path(out_dir) / "config.h").write_text("\n".join(lines), encoding="utf-8")
    return "config.h"
