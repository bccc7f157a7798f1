"""Discrete LQR at hover: the NMPC's terminal cost and its station-keeping gain."""

from __future__ import annotations

import control as ct
import numpy as np

from odin_cosim.model.linearization import discretize

__all__ = ["terminal_weight"]


def terminal_weight(params, sample_time: float, q_diag, input_weight: float) -> tuple[np.ndarray, np.ndarray]:
    """Discrete LQR at hover (python-control ``dlqr``): returns (P, K).

    ``P`` is the Riccati solution used as the NMPC terminal cost and ``K`` the
    gain used for station keeping when every solve has failed.
    """
    lin = discretize(params, sample_time)
    q = np.diag(np.concatenate([np.asarray(q_diag, dtype=float), np.full(6, 1e-3)]))
    r = input_weight * np.eye(lin.b.shape[1])
    k, p, _ = ct.dlqr(lin.a, lin.b, q, r)
    return np.asarray(p), np.asarray(k)
