"""Discrete LQR at hover: the NMPC's terminal cost and its station-keeping gain."""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from scipy.linalg import solve_discrete_are

from odin_cosim.model.linearization import discretize

__all__ = ["terminal_weight"]


def terminal_weight(params, sample_time: float, q_diag, input_weight: float) -> tuple[np.ndarray, np.ndarray]:
    """Discrete LQR at hover: returns (P, K).

    ``P`` is the Riccati solution used as the NMPC terminal cost and ``K`` the
    gain used for station keeping when every solve has failed.  Computed as
    python-control's ``dlqr`` does without slycot (scipy's
    ``solve_discrete_are``, the same numbers to the last bit), without
    importing python-control, which costs about 1.5 s (it imports matplotlib).
    """
    p, k = _riccati(params, float(sample_time), tuple(float(v) for v in q_diag), float(input_weight))
    return p.copy(), k.copy()


@lru_cache(maxsize=32)
def _riccati(params, sample_time: float, q_diag: tuple[float, ...], input_weight: float):
    # A campaign worker builds hundreds of controllers for a few (plant, weights) pairs.
    lin = discretize(params, sample_time)
    q = np.diag(np.concatenate([np.asarray(q_diag, dtype=float), np.full(6, 1e-3)]))
    r = input_weight * np.eye(lin.b.shape[1])
    p = solve_discrete_are(lin.a, lin.b, q, r)
    k = np.linalg.solve(r + lin.b.T @ p @ lin.b, lin.b.T @ p @ lin.a)
    return np.asarray(p), np.asarray(k)
