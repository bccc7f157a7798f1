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

from odin_cosim.cosim.csv_writer import frame_to_csv
from odin_cosim.cosim.metric_definitions import CONTRACT_KEYS, METRICS
from odin_cosim.files import atomic_write_text, folder_lock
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
    + ["clearance_m", "hull_clearance_m", "centre_distance_m", "solver_status", "solve_ms"]
    + ["known_obstacles"]
)
"""Columns of ``trajectory.csv``, in order.

``clearance_m`` is the whole vehicle's clearance (the hull sphere or any of its
eight thruster pods, attitude applied, to the nearest obstacle surface;
:mod:`odin_cosim.model.geometry`), ``hull_clearance_m`` the hull sphere's alone,
``centre_distance_m`` the
vehicle centre to the nearest obstacle centre (the published "distance"),
``solver_status`` the controller's status at its latest solve ("ok",
"fallback_shifted", "fallback_hold", ...), ``solve_ms`` that solve's wall time,
NaN between control updates.
"""

METRIC_KEYS = CONTRACT_KEYS
_FLOAT_METRICS = frozenset(k for k, m in METRICS.items() if m.kind is float)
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

    def faults(self) -> list[str]:
        """What went wrong with the run itself (empty when nothing did): a fault, too many failed solves.

        These decide ``odin-cosim run``'s exit code 1; a run without faults can
        still miss its requirements (:meth:`failures`).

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

    def verdicts(self, requirements=None) -> dict:
        """Each property's :class:`~odin_cosim.cosim.properties.Verdict` against the requirements.

        Parameters
        ----------
        requirements : Requirements, optional
            What to judge against (default: the scenario's own ``[requirements]``).
        """
        from odin_cosim.cosim.properties import evaluate_all

        return evaluate_all(self, requirements)

    def failures(self, requirements=None) -> list[str]:
        """Why the run failed (empty when it passed): its faults, then each requirement it missed.

        Parameters
        ----------
        requirements : Requirements, optional
            What to judge against (default: the scenario's own ``[requirements]``).

        Returns
        -------
        list of str
            The :meth:`faults`, then one sentence per property that does not
            hold, naming the requirement, e.g. ``"safety: min clearance 0.031 m
            < requirements.min_clearance_m = 0.2 m (214 steps below)"``.
        """
        out = self.faults()
        if self.trajectory is None or len(self.trajectory) == 0:
            return out or ["the run recorded no step"]
        for verdict in self.verdicts(requirements).values():
            if not verdict.held:
                out.append(verdict.missed())
        return out

    @property
    def controller(self) -> dict:
        """Which controller ran: its identity record (:func:`odin_cosim.cosim.identity.controller_identity`)."""
        from odin_cosim.cosim.identity import controller_identity

        recorded = self.metrics.get("controller") if isinstance(self.metrics, dict) else None
        return dict(recorded) if isinstance(recorded, dict) else controller_identity(self.scenario)

    @property
    def passed(self) -> bool:
        """True when the run had no fault and met every requirement of its scenario."""
        return not self.failures()

    @classmethod
    def read(cls, out_dir) -> "RunResult":
        """Read a run written by :meth:`write` (or ``odin-cosim run``) back from its folder.

        The trajectory, the metrics and the scenario are as written (the
        scenario replays the run exactly); the reference path is drawn from the
        scenario again, and ``events`` is empty (``metrics.json`` keeps only the
        fault that ended the run, as ``error``).

        Raises
        ------
        InputError
            When the folder lacks ``trajectory.csv``, ``metrics.json`` or ``scenario.toml``.
        """
        from odin_cosim.errors import InputError
        from odin_cosim.scenario import load_scenario

        out_dir = Path(out_dir)
        missing = [n for n in ("trajectory.csv", "metrics.json", "scenario.toml") if not (out_dir / n).is_file()]
        if missing:
            raise InputError(f"{out_dir}: not a written run: {', '.join(missing)} missing")
        scenario = load_scenario(out_dir / "scenario.toml")
        trajectory = pd.read_csv(out_dir / "trajectory.csv")
        metrics = json.loads((out_dir / "metrics.json").read_text(encoding="utf-8"))
        metrics = {k: (math.nan if v is None and k in _FLOAT_METRICS else v) for k, v in metrics.items()}
        error = metrics.get("error")
        return cls(
            scenario=scenario,
            trajectory=trajectory,
            metrics=metrics,
            path_points=_path_points(scenario),
            fmu_error=metrics.get("fmu_error"),
            error=error if isinstance(error, dict) else None,
        )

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
            "trajectory.csv": frame_to_csv(self.trajectory),
            "metrics.json": json.dumps(_json_safe(self.metrics), indent=2, sort_keys=False) + "\n",
            "scenario.toml": self.scenario.to_toml(),
        }
        contents.update(extra or {})
        with folder_lock(out_dir, wait=True):  # concurrent writers of one folder: the later set wins whole
            return {name: atomic_write_text(out_dir / name, text) for name, text in contents.items()}


def _path_points(scenario) -> np.ndarray:
    """The reference path of ``scenario`` as drawn in reports (the waypoints when it cannot be built)."""
    try:
        if scenario.controller.user is not None:  # a user's controller is not built to draw its path
            from odin_cosim.control.external import user_reference

            return user_reference(scenario).points(800)
        from odin_cosim.control.controller import make_controller

        return make_controller(scenario).reference.points(800)
    except (ValueError, RuntimeError, ArithmeticError):
        return np.asarray(scenario.path.waypoints, dtype=float)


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
