"""``odin-cosim fmu export``: the FMU with the artefacts of the FMI cross-check rules.

The FMI cross-check (modelica/fmi-cross-check, rules 4.1, section 9.1.4 and
appendix B) asks an exporting tool for, per FMU ``{Model_Name}``:

``ODIN.fmu``
    the FMU;
``ODIN_in.csv``
    the input signals: first column ``"time"``, then every input of
    ``modelDescription.xml`` (the 8 thrusts and the 3 current components),
    names in double quotes, C floating-point literals, no units or comments;
    a step in a piecewise-constant input is two rows at the same time
    (before / after), since importers interpolate linearly between rows;
``ODIN_ref.csv``
    the reference result in the same format (the recommended at most 10
    variables), from ``StartTime`` to ``StopTime``;
``ODIN_ref.opt``
    ``StartTime``, ``StopTime``, ``StepSize``, ``RelTol`` as ``Name, value``
    lines;
``README.md``
    what the FMU is and how the reference was made.

The reference run drives the FMU through a fixed manoeuvre
(:data:`MANOEUVRE`: surge, heave, yaw, brake with pitch, then drift in a
current) with every parameter at its start value, as an importer will, by
Co-Simulation with :class:`~odin_cosim.fmu.plant.Plant` at ``StepSize``.
Everything is computed before anything is written into ``out``; then each
file is written to a temporary name and moved into place.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import numpy as np

from odin_cosim.errors import InputError
from odin_cosim.files import atomic_write_text, temporary_name
from odin_cosim.model.dynamics import CURRENT_NAMES, STATE_NAMES, THRUSTER_NAMES
from odin_cosim.model.parameters import preset

__all__ = [
    "MANOEUVRE",
    "REFERENCE_VARIABLES",
    "START_TIME",
    "STOP_TIME",
    "STEP_SIZE",
    "REL_TOL",
    "available_fmi_versions",
    "export_fmu",
]

START_TIME = 0.0
STOP_TIME = 10.0
STEP_SIZE = 0.01
"""Communication step of the reference run (s): also its output interval."""
REL_TOL = 1e-4
"""Relative tolerance an importer's result is compared with (``RelTol`` of ``ODIN_ref.opt``)."""

REFERENCE_VARIABLES = ("x", "y", "z", "phi", "theta", "psi", "u", "v", "w", "r")
"""The 10 states in ``ODIN_ref.csv`` (the rules recommend at most 10)."""

MANOEUVRE: tuple[tuple[float, tuple[float, ...], tuple[float, float, float]], ...] = (
    # (start time s, thrust_1..8 N, current_x/y/z m/s), held until the next segment
    (0.0, (5.0, -5.0, -5.0, 5.0, 0.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0)),  # surge
    (2.0, (0.0, 0.0, 0.0, 0.0, 2.0, 2.0, 2.0, 2.0), (0.0, 0.0, 0.0)),  # heave
    (4.0, (3.0, -3.0, 3.0, -3.0, 0.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0)),  # yaw
    (6.0, (-5.0, 5.0, 5.0, -5.0, 1.0, -1.0, -1.0, 1.0), (0.0, 0.0, 0.0)),  # brake, pitch
    (8.0, (0.0,) * 8, (0.2, -0.1, 0.05)),  # drift in a current
)
"""The piecewise-constant inputs of the reference run (ODIN_in.csv)."""

_MODEL_NAME = "ODIN"
_INPUTS = (*THRUSTER_NAMES, *CURRENT_NAMES)


def available_fmi_versions() -> tuple[int, ...]:
    """The FMI versions :func:`odin_cosim.fmu.build.build_fmu` can make (2; 3 with the FMI 3 build)."""
    from odin_cosim.fmu import build

    return tuple(getattr(build, "FMI_VERSIONS", (2,)))


def _built_fmu(fmi_version: int) -> Path:
    from odin_cosim.fmu import build

    return build.ensure_fmu() if fmi_version == 2 else build.ensure_fmu(fmi_version)


def _csv_number(value: float) -> str:
    """A C floating-point literal (Python's shortest round-trip repr)."""
    return repr(float(value))


def _csv_time(value: float) -> str:
    return repr(round(float(value), 12))


def _csv(names, rows) -> str:
    lines = [",".join(f'"{n}"' for n in ("time", *names))]
    lines += [",".join([_csv_time(t), *(_csv_number(v) for v in values)]) for t, values in rows]
    return "\n".join(lines) + "\n"


def _input_rows() -> list[tuple[float, list[float]]]:
    """Rows of ODIN_in.csv: each step as two rows at the same time, then the last values at StopTime."""
    rows: list[tuple[float, list[float]]] = []
    previous = None
    for start, thrust, current in MANOEUVRE:
        values = [*thrust, *current]
        if previous is not None:
            rows.append((start, previous))
        rows.append((start, values))
        previous = values
    rows.append((STOP_TIME, previous))
    return rows


def _inputs_at(k: int) -> tuple[np.ndarray, np.ndarray]:
    """Thrust and current held over communication step ``k`` (the segment whose start is <= t_k)."""
    t = START_TIME + k * STEP_SIZE
    segment = MANOEUVRE[0]
    for candidate in MANOEUVRE:
        if candidate[0] <= t + 1e-9 * STEP_SIZE:
            segment = candidate
    return np.array(segment[1]), np.array(segment[2])


def _reference_run(fmu_path: Path) -> list[tuple[float, list[float]]]:
    from odin_cosim.fmu.plant import Plant

    n_steps = int(round((STOP_TIME - START_TIME) / STEP_SIZE))
    columns = [STATE_NAMES.index(n) for n in REFERENCE_VARIABLES]
    rows: list[tuple[float, list[float]]] = []
    with Plant(fmu_path, preset("paper")) as plant:
        rows.append((START_TIME, plant.state[columns].tolist()))
        for k in range(n_steps):
            thrust, current = _inputs_at(k)
            plant.set_current(current)
            plant.set_thrust(thrust)
            plant.step(STEP_SIZE)
            rows.append((START_TIME + (k + 1) * STEP_SIZE, plant.state[columns].tolist()))
    return rows


def _readme(fmi_version: int) -> str:
    from odin_cosim.provenance import VERSION

    inputs = ", ".join(f"`{n}`" for n in _INPUTS)
    refs = ", ".join(f"`{n}`" for n in REFERENCE_VARIABLES)
    return f"""# ODIN.fmu

The ODIN spherical underwater vehicle: 6-DOF rigid body with added mass,
damping, restoring forces, 8 saturated thrusters and an ocean current.
FMI {fmi_version}.0, Model Exchange and Co-Simulation, platform linux64, C
sources included (`sources/`). Exported by odin-cosim {VERSION}
(`odin-cosim fmu export --fmi {fmi_version}`).

## Variables

- inputs: {inputs} (thrust in N, saturated at `thrust_max`; current in m/s, inertial frame)
- outputs: the 12 states `x y z phi theta psi u v w p q r` (m, rad, m/s, rad/s)
- parameters: the 33 vehicle parameters (start values: the `paper` preset) and
  `rk4_step` (Co-Simulation: fixed RK4 sub-step, 0.01 s)
- the independent variable `time` is implicit (not listed in `modelDescription.xml`)

## Reference result

`ODIN_ref.csv` ({refs}) was computed by Co-Simulation with the FMU itself
(fmpy, `fmi2DoStep` every {STEP_SIZE} s, the FMU's fixed-step RK4 inside), all
parameters at their start values, the initial state zero, and the inputs of
`ODIN_in.csv`: piecewise constant (a step is two rows at the same time), held
over each communication step. The manoeuvre: surge (0-2 s), heave (2-4 s),
yaw (4-6 s), brake with pitch (6-8 s), drift in a current (8-10 s).

An importer's Co-Simulation result with the same step reproduces the reference
to rounding; a Model Exchange run with a variable-step solver is compared with
`RelTol` = {REL_TOL:g} (`ODIN_ref.opt`).
"""


def export_fmu(out, *, fmi_version: int = 2, fmu_path=None) -> dict[str, Path]:
    """Write the FMU and its cross-check artefacts into the folder ``out``.

    Parameters
    ----------
    out : path
        The folder (created if missing); files of the same names in it are replaced.
    fmi_version : int
        2 (FMI 2.0) or 3 (FMI 3.0; needs the FMI 3 build).
    fmu_path : path, optional
        The FMU to export (of that FMI version); default: build or reuse the project's FMU.

    Returns
    -------
    dict
        ``{"fmu", "in", "ref", "opt", "readme"}`` -> written path.

    Raises
    ------
    InputError
        A bad ``fmi_version``, ``out`` is a file, or no FMI 3 build is available.
    FMUError
        The build or the reference run failed (nothing is written into ``out``).
    """
    if fmi_version not in (2, 3):
        raise InputError(f"fmi_version={fmi_version!r} must be 2 or 3")
    if fmi_version not in available_fmi_versions():
        raise InputError(f"FMI {fmi_version} build not available: `odin-cosim fmu export --fmi {fmi_version}` "
                         f"needs the FMI {fmi_version}.0 FMU build")
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise InputError(f"--out {str(out)!r} is a file; give a folder for the FMU and its cross-check files")
    fmu_path = _built_fmu(fmi_version) if fmu_path is None else Path(fmu_path)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"cannot create the folder {str(out)!r}: {exc.strerror}") from exc
    names = {
        "fmu": f"{_MODEL_NAME}.fmu",
        "in": f"{_MODEL_NAME}_in.csv",
        "ref": f"{_MODEL_NAME}_ref.csv",
        "opt": f"{_MODEL_NAME}_ref.opt",
        "readme": "README.md",
    }
    texts = {
        "in": _csv(_INPUTS, _input_rows()),
        "ref": _csv(REFERENCE_VARIABLES, _reference_run(fmu_path)),
        "opt": f"StartTime, {START_TIME!r}\nStopTime, {STOP_TIME!r}\nStepSize, {STEP_SIZE!r}\nRelTol, {REL_TOL!r}\n",
        "readme": _readme(fmi_version),
    }
    written = {"fmu": _copy_into(fmu_path, out / names["fmu"])}
    for key, text in texts.items():
        written[key] = atomic_write_text(out / names[key], text)
    return written


def _copy_into(source: Path, target: Path) -> Path:
    """Copy ``source`` to ``target`` through a unique temporary name, so ``target`` is never half-written."""
    tmp = temporary_name(target)
    try:
        shutil.copyfile(source, tmp)
        os.replace(tmp, target)
    finally:
        tmp.unlink(missing_ok=True)
    return target
