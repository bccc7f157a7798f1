"""The sonar: obstacles become known to the controller as it sees them (``[perception]``).

At each scan (every ``scan_period_s``, made at the first control update at or after its time)
every true obstacle draws whether it is detected and the noise of its perceived centre and
radius, from a numpy Generator seeded by
:func:`~odin_cosim.scenario.perception.world_seed_sequence`; the draws are made for every
obstacle at every scan, in range or not, so that changing ``range_m`` changes which draws are
used and never the draws themselves.  An obstacle is detected when its surface is within
``range_m`` of the vehicle centre and its draw is below ``detection_probability``.  Its
track is the mean of its detections (centre and radius), as a sonar pipeline averages, and a
detection reaches the controller ``latency_s`` after its scan.  The controller is told the
known set when it changes (a new obstacle, or a new detection of a known one).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from odin_cosim.scenario.perception import PerceptionSpec, world_seed_sequence

__all__ = ["PerceivedObstacle", "Sonar", "MIN_PERCEIVED_RADIUS_M"]

MIN_PERCEIVED_RADIUS_M = 0.01
"""The smallest radius (m) a track reports (noise cannot make an obstacle vanish)."""
_TIME_EPS = 1e-9
"""Slack (s) of "at or after" between a scheduled time and a control update's time."""


@dataclass(frozen=True)
class PerceivedObstacle:
    """An obstacle as the controller knows it (the fields of a scenario's Obstacle)."""

    center: tuple[float, float, float]
    """Perceived centre (m, inertial): the mean of the detections."""
    radius: float
    """Perceived radius (m): the mean of the detections, at least :data:`MIN_PERCEIVED_RADIUS_M`."""
    index: int
    """The index of the true obstacle in the scenario (for reports: never used to plan)."""
    detections: int
    """How many detections the track averages."""


class Sonar:
    """The perception of one run.

    Parameters
    ----------
    spec : PerceptionSpec
        The ``[perception]`` figures.
    obstacles : sequence of Obstacle
        The true obstacles (``center``, ``radius``).
    seed_sequence : numpy.random.SeedSequence
        The seed of the run's detections (:func:`Sonar.of` takes it from the scenario).
    """

    def __init__(self, spec: PerceptionSpec, obstacles, seed_sequence: np.random.SeedSequence) -> None:
        self.spec = spec
        self.centers = np.array([o.center for o in obstacles], dtype=float).reshape(-1, 3)
        self.radii = np.array([o.radius for o in obstacles], dtype=float)
        self._rng = np.random.default_rng(seed_sequence)
        n = len(self.radii)
        self._sums = np.zeros((n, 4))
        self._counts = np.zeros(n, dtype=int)
        self._pending: list[tuple[float, int, np.ndarray]] = []
        self._next_scan = 0.0
        self.first_detection_s: list[float | None] = [None] * n
        """Per true obstacle: the time (s) of the scan that first detected it; None: never."""
        self.known_since_s: list[float | None] = [None] * n
        """Per true obstacle: when the controller first knew it (s); None: never."""
        self.history: list[tuple[float, tuple[PerceivedObstacle, ...]]] = []
        """``(time, known set)`` every time the known set changed."""

    @classmethod
    def of(cls, scenario) -> "Sonar | None":
        """The sonar of ``scenario``'s ``[perception]`` (None without the table)."""
        spec = scenario.perception
        if spec is None:
            return None
        return cls(spec, scenario.obstacles, world_seed_sequence(scenario, "perception", spec.seed))

    @property
    def known(self) -> tuple[PerceivedObstacle, ...]:
        """The obstacles the controller knows now, in the scenario's order."""
        out = []
        for i in np.flatnonzero(self._counts):
            mean = self._sums[i] / self._counts[i]
            out.append(PerceivedObstacle(tuple(float(v) for v in mean[:3]), float(max(mean[3], MIN_PERCEIVED_RADIUS_M)),
                                         int(i), int(self._counts[i])))
        return tuple(out)

    def _scan(self, t: float, position: np.ndarray) -> None:
        n = len(self.radii)
        draw = self._rng.random(n)
        centre_noise = self._rng.standard_normal((n, 3)) * self.spec.position_sigma_m
        radius_noise = self._rng.standard_normal(n) * self.spec.radius_sigma_m
        surface = np.linalg.norm(self.centers - position, axis=1) - self.radii
        seen = (surface <= self.spec.range_m) & (draw < self.spec.detection_probability)
        for i in np.flatnonzero(seen):
            if self.first_detection_s[i] is None:
                self.first_detection_s[i] = float(t)
            measured = np.concatenate([self.centers[i] + centre_noise[i], [self.radii[i] + radius_noise[i]]])
            self._pending.append((t + self.spec.latency_s, int(i), measured))

    def update(self, t: float, state) -> tuple[PerceivedObstacle, ...] | None:
        """Scan if one is due at ``t`` from the true ``state``; the known set if it changed, else None."""
        position = np.asarray(state, dtype=float)[0:3]
        if t + _TIME_EPS >= self._next_scan and np.all(np.isfinite(position)):
            self._scan(t, position)
            while self._next_scan <= t + _TIME_EPS:
                self._next_scan += self.spec.scan_period_s
        due = [p for p in self._pending if p[0] <= t + _TIME_EPS]
        if not due:
            return None
        self._pending = [p for p in self._pending if p[0] > t + _TIME_EPS]
        for _, i, measured in due:
            self._sums[i] += measured
            self._counts[i] += 1
            if self.known_since_s[i] is None:
                self.known_since_s[i] = float(t)
        known = self.known
        self.history.append((float(t), known))
        return known
