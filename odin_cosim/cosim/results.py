"""Results of one closed-loop run: the trajectory table, the metrics, the files.

``trajectory.csv`` has one row per communication step with the columns of
:data:`TRAJECTORY_COLUMNS`; ``metrics.json`` has the keys of
:data:`METRIC_KEYS` (the stable contract of ``docs/file-formats.md``) plus a few extras.
This module writes data (CSV, JSON, TOML) and renders no HTML: the command
layer asks :mod:`odin_cosim.report.run_report` for ``report.html`` and hands
it to :meth:`RunResult.write` to be written with the rest.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from odin_cosim.cosim.metric_definitions import CONTRACT_KEYS
from odin_cosim.files import atomic_write_text
from odin_cosim.model.dynamics import STATE_NAMES, THRUSTER_NAMES

__all__ = [
    "STATE_COLUMNS",
    "REFERENCE_COLUMNS",
    "THRUST_COLUMNS",
    "TAU_COLUMNS",
    "THRUST_CMD_COLUMNS",
    "TRAJECTORY_COLUMNS",
    "METRIC_KEYS",
    "RunResult",
]

STATE_COLUMNS = list(STATE_NAMES)
"""The 12 plant states: x y z phi theta psi (inertial pose) u v w p q r (body velocity)."""
REFERENCE_COLUMNS = ["ref_x", "ref_y", "ref_z", "ref_phi", "ref_theta", "ref_psi"]
"""Reference pose handed to the controller at that step."""
THRUST_COLUMNS = list(THRUSTER_NAMES)
"""The 8 thruster forces the plant applied (N): the commands saturated at the plant's ``thrust_max``."""
TAU_COLUMNS = ["tau_x", "tau_y", "tau_z", "tau_roll", "tau_pitch", "tau_yaw"]
"""Generalized body forces E u of the applied thrusts (N, N m)."""
THRUST_CMD_COLUMNS = [f"thrust_cmd_{i}" for i in range(1, len(THRUSTER_NAMES) + 1)]
"""The 8 thruster forces the controller commanded (N), before the plant's saturation."""
TRAJECTORY_COLUMNS = (
    ["time"]
    + STATE_COLUMNS
    + REFERENCE_COLUMNS
    + THRUST_COLUMNS
    + TAU_COLUMNS
    + THRUST_CMD_COLUMNS
    + ["clearance_m", "centre_distance_m", "solver_status", "solve_ms"]
)
"""Columns of ``trajectory.csv``, in order.

``clearance_m`` is hull to nearest obstacle surface, ``centre_distance_m`` the
vehicle centre to the nearest obstacle centre (the published "distance"),
``solver_status`` the controller's status at its latest solve ("ok",
"fallback_shifted", "fallback_hold", ...), ``solve_ms`` that solve's wall time,
NaN between control updates.
"""

METRIC_KEYS = CONTRACT_KEYS
"""Keys of ``metrics.json`` that are a stable contract (``docs/file-formats.md``), defined in
:mod:`odin_cosim.cosim.metric_definitions`."""


@dataclass
class RunResult:
    """Everything one closed-loop run produced.

    Attributes
    ----------
    scenario : odin_cosim.scenario.definition.Scenario
        The scenario as run (all defaults resolved).
    trajectory : pandas.DataFrame
        One row per communication step, columns :data:`TRAJECTORY_COLUMNS`.
    metrics : dict
        The :data:`METRIC_KEYS` and extras (``min_centre_distance_m``, ...).
    path_points : numpy.ndarray
        (N, 3) points of the reference path, for plots.
    events : list of dict
        Solver failures and FMU errors, each ``{"time": t, "kind": ..., "message": ...}``.
    fmu_error : str or None
        The FMU's message when the run stopped on an FMU error.
    error : dict or None
        The fault that ended the run: ``{"kind", "step", "time", "message"}``
        with kind ``"fmu_error"``, ``"controller_error"`` or ``"divergence"``.
    """

    scenario: object
    trajectory: pd.DataFrame
    metrics: dict
    path_points: np.ndarray
    events: list = field(default_factory=list)
    fmu_error: str | None = None
    error: dict | None = None

    def failures(self) -> list[str]:
        """Why the run counts as failed (empty when it did not): a fault, too many failed solves.

        Returns
        -------
        list of str
            One sentence per reason, e.g. ``"FMU error at t = 1.23 s (step 123): ..."``.
        """
        out = []
        if self.error is not None:
            kind = str(self.error.get("kind", "error")).replace("_", " ")
            out.append(
                f"{kind} at t = {float(self.error.get('time', 0.0)):.2f} s (step {self.error.get('step')}): "
                f"{self.error.get('message')}"
            )
        m = self.metrics
        if m.get("failed_solve_fraction_exceeded"):
            out.append(
                f"{m.get('solver_failures')} of {m.get('control_updates')} control updates failed "
                f"({100 * m.get('failed_solve_fraction', 0.0):.1f} %), more than the "
                f"{100 * m.get('max_failed_solve_fraction', 0.0):g} % the requirements allow"
            )
        return out

    def write(self, out_dir: Path, *, extra: dict[str, str] | None = None) -> dict[str, Path]:
        """Write trajectory.csv, metrics.json and scenario.toml (and ``extra`` files) into ``out_dir``.

        Parameters
        ----------
        out_dir : path
            Created when missing.
        extra : dict, optional
            Further files to write with them, name to text (the command layer
            passes ``{"report.html": ...}``).

        Returns
        -------
        dict
            File name to written path.

        Notes
        -----
        Every text is made before the first file is written, and each file is
        written atomically (:func:`odin_cosim.files.atomic_write_text`: a unique
        temporary name, then a rename), so a failure leaves no half-written file
        and concurrent writers of one folder do not collide.
        """
        if extra is not None and not isinstance(extra, dict):
            raise TypeError(f"extra={extra!r} must be a dict of file name to text")
        out_dir = Path(out_dir)
        out_dir.mkdir(parents=True, exist_ok=True)
        contents = {
            "trajectory.csv": self.trajectory.to_csv(index=False, float_format="%.10g"),
            "metrics.json": json.dumps(_json_safe(self.metrics), indent=2, sort_keys=False) + "\n",
            "scenario.toml": self.scenario.to_toml(),
        }
        contents.update(extra or {})
        return {name: atomic_write_text(out_dir / name, text) for name, text in contents.items()}


def _json_safe(value):
    if isinstance(value, dict):
        return {k: _json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_safe(v) for v in value]
    if isinstance(value, (np.floating, float)):
        v = float(value)
        return v if math.isfinite(v) else None
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.bool_):
        return bool(value)
    return value
