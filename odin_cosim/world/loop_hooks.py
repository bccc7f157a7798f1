"""What the master's loop asks of the world (issue 27 items 2 and 4), in one small object.

Per controller period the master calls :meth:`WorldHooks.before_update` (the sonar scans
from the true state and the controller is told a changed known set or newly known thruster
faults) and :meth:`WorldHooks.advance` (the command goes through the delay queue and the
faults to the plant); :meth:`WorldHooks.hold` records the known count over the period.
Without ``[perception]``, ``[[faults]]`` and ``delay_s`` the master makes none of these calls.
"""

from __future__ import annotations

import numpy as np

from odin_cosim.errors import FMUError

from odin_cosim.world.actuators import Actuation
from odin_cosim.world.perception import Sonar

__all__ = ["WorldHooks"]


class WorldHooks:
    """The sonar and the actuation of one run, and what they record per communication step.

    Parameters
    ----------
    scenario : Scenario
        The run's scenario.
    n_steps : int
        Communication steps of the run.
    """

    def __init__(self, scenario, n_steps: int) -> None:
        self.sonar = Sonar.of(scenario)
        self.actuation = Actuation.of(scenario)
        self.known_now = 0 if self.sonar is not None else len(scenario.obstacles)
        self.known = np.full(n_steps + 1, float(self.known_now))
        """Per row: how many obstacles the controller knew."""
        self.applied = np.full((n_steps + 1, 8), np.nan)
        """Per row: the thrusts the plant got before its saturation (NaN: not stepped through the actuation)."""
        self.events: list[dict] = [] if self.actuation is None else self.actuation.events()
        self._known_indices: set[int] = set()

    @classmethod
    def of(cls, scenario, n_steps: int) -> "WorldHooks | None":
        """The hooks of ``scenario`` (None when it has none of the tables: today's loop exactly)."""
        if scenario.perception is None and not scenario.faults and scenario.controller.delay_s == 0:
            return None
        return cls(scenario, n_steps)

    def before_update(self, t: float, x_true: np.ndarray, controller) -> None:
        """The scan at ``t`` from the true state, and what the controller is told before its update."""
        if self.sonar is not None:
            known = self.sonar.update(t, x_true)
            if known is not None:
                new = sorted({o.index for o in known} - self._known_indices)
                if new:
                    self._known_indices.update(new)
                    self.events.append({"time": float(t), "kind": "obstacle_known",
                                        "message": f"the controller knows obstacle(s) {new} (sonar)"})
                self.known_now = len(known)
                observe = getattr(controller, "observe_obstacles", None)
                if callable(observe):
                    observe(known, t)
        if self.actuation is not None:
            faults = self.actuation.newly_known(t)
            if faults is not None:
                observe = getattr(controller, "observe_thrusters", None)
                if callable(observe):
                    observe(faults, t)

    def hold(self, k: int, m: int) -> None:
        """The period's rows ``k .. k + m - 1``: the known count of its update; also row ``k + m`` (the state
        after the period), until the next update holds its own, so that a run's last row has a count too."""
        self.known[k: k + m + 1] = self.known_now

    def advance(self, plant, k: int, m: int, command: np.ndarray, h: float, after: np.ndarray):
        """The period's plant steps through the delay and the faults (see :meth:`Actuation.advance`)."""
        if self.actuation is None:
            try:
                plant.set_thrust(command)
            except FMUError as exc:
                return 0, exc
            return plant.advance(h, after[:m])
        return self.actuation.advance(plant, k, m, command, h, after, self.applied)

    def metrics(self, end_s: float) -> dict:
        """The run's figures of what the hooks observe: the sonar's (``first_detection_s``, ``obstacles_seen``,
        ``perceived_obstacles``) with ``[perception]``, the faults' (``faults``, ``faults_applied``, ``events``) with an
        actuation path; without one, the master's defaults stand (every obstacle known from t = 0, no fault)."""
        out: dict = {}
        if self.sonar is not None:
            out["first_detection_s"] = {str(i): s for i, s in enumerate(self.sonar.first_detection_s)}
            out["obstacles_seen"] = int(self.known_now)
            out["perceived_obstacles"] = [
                {"index": o.index, "center": list(o.center), "radius": o.radius, "detections": o.detections,
                 "known_since_s": self.sonar.known_since_s[o.index]} for o in self.sonar.known]
        if self.actuation is not None:
            faults = self.actuation.summary(end_s)
            out["faults"] = faults
            out["faults_applied"] = sum(f["applied_from_s"] is not None for f in faults)
            out["events"] = self.actuation.metric_events(end_s)
        return out
