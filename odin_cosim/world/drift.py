"""The current's drift: a first-order Gauss-Markov deviation per inertial component, seeded.

``d_{k+1} = a d_k + sigma sqrt(1 - a^2) n_k`` with ``a = exp(-dt / T)``: the exact
discretization of ``d' = -d / T + w`` over the controller period ``dt``, so the
deviation's standard deviation is ``sigma`` at every step whatever the period.
It starts at 0 (the mean current at t = 0).  Its stream is
``SeedSequence(seed, spawn_key=(DRIFT_STREAM,))``, apart from the sensors'.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["CurrentDrift", "DRIFT_STREAM"]

DRIFT_STREAM = 100
"""The drift's stream index (the sensors have 0-4)."""


class CurrentDrift:
    """The current the plant meets: the mean plus a Gauss-Markov deviation, one value per controller period.

    Parameters
    ----------
    mean : array_like
        The ``[current]`` velocity (m/s, inertial).
    settings : DisturbanceSettings
        Sigma and time constant.
    period_s : float
        The controller period (s): the deviation changes once per period.
    seed : int
        The run's seed.
    """

    def __init__(self, mean, settings, period_s: float, seed: int) -> None:
        self.mean = np.asarray(mean, dtype=float)
        self.sigma = float(settings.current_sigma_mps)
        self.a = math.exp(-float(period_s) / float(settings.current_time_constant_s))
        self._scale = self.sigma * math.sqrt(1.0 - self.a * self.a)
        self._rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(DRIFT_STREAM,)))
        self.deviation = np.zeros(3)
        """The deviation of the coming period (m/s)."""
        self._started = False

    def next(self) -> np.ndarray:
        """The current (mean + deviation) of the coming period; the first is the mean."""
        if self._started:
            self.deviation = self.a * self.deviation + self._scale * self._rng.standard_normal(3)
        self._started = True
        return self.mean + self.deviation
