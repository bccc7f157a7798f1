"""What one controller update gives the master: :class:`ControlDecision`.

Every controller returns it, ours (:mod:`odin_cosim.control.controller`) and a
user's (:mod:`odin_cosim.control.external`); it stands apart from both so that
neither imports the other for it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["ControlDecision"]


@dataclass
class ControlDecision:
    """One controller update.

    Attributes
    ----------
    thrust : numpy.ndarray
        The 8 thruster forces to apply (N).
    reference : numpy.ndarray
        The reference pose used at this step (6).
    status : str
        ``"ok"``, ``"ok_ipopt"``, ``"fallback_shifted"`` or ``"fallback_hold"``.
    solver_status : str
        The solver's own return status; for a fallback, why the solve was
        not used (e.g. ``"qp_failed:min_step"``, ``"exception:..."``,
        ``"non_finite_control"``) and, after a rescue, IPOPT's status.
    solve_ms : float
        Wall time of the solve (ms); with ``solver = "rti"`` the feedback phase's only.
    prep_ms : float
        Wall time of the real-time iteration's preparation for the next update, done after this one's
        feedback (ms; 0 without ``solver = "rti"``).
    """

    thrust: np.ndarray
    reference: np.ndarray
    status: str
    solver_status: str
    solve_ms: float
    prep_ms: float = 0.0
