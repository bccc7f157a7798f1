"""Between the controller's command and the plant: the command delay and the thruster faults.

:class:`Actuation` holds the commands of a run in a queue (``[controller] delay_s``: a command
computed at step ``k`` reaches the plant at step ``k + delay_s / h``; before the first one
arrives the plant gets 0 N) and applies the ``[[faults]]`` to what leaves the queue (a dead
thruster gives 0 N from the first communication step at or after ``at_s``, a stuck one its
``value_n``, a weak one ``gain`` times its command).  It steps the plant over a controller
period in segments of constant applied thrust and records what the plant got.  It also says
when the controller is told of a fault (``at_s + known_after_s``).
"""

from __future__ import annotations

import math

import numpy as np

from odin_cosim.errors import FMUError

__all__ = ["Actuation"]

_STEP_EPS = 1e-9
"""Slack (in steps) of "the first step at or after a time"."""


class Actuation:
    """The delay queue and the faults of one run.

    Parameters
    ----------
    faults : sequence of ThrusterFault
        The ``[[faults]]`` of the scenario.
    delay_s : float
        ``[controller] delay_s`` (a whole number of communication steps, checked on load).
    h : float
        The communication step (s).
    """

    def __init__(self, faults, delay_s: float, h: float) -> None:
        self.faults = tuple(faults)
        self.h = float(h)
        self.delay_steps = int(round(delay_s / h))
        self._fault_steps = [int(math.ceil(f.at_s / h - _STEP_EPS)) for f in self.faults]
        self._queue: list[tuple[int, np.ndarray]] = [(0, np.zeros(8))]
        self._told: set[int] = set()

    @classmethod
    def of(cls, scenario) -> "Actuation | None":
        """The actuation of ``scenario`` (None without faults and delay: the command goes straight to the plant)."""
        if not scenario.faults and scenario.controller.delay_s == 0:
            return None
        return cls(scenario.faults, scenario.controller.delay_s, scenario.communication_step)

    def _events(self) -> list[dict]:
        """Every delay and fault event of the run, in time order (``time``, ``kind``, ``thruster``, ``message``)."""
        out = []
        if self.delay_steps:
            out.append({"time": 0.0, "kind": "command_delay", "thruster": None,
                        "message": f"every command reaches the plant {self.delay_steps * self.h:g} s after its measurement"})
        for fault, step in zip(self.faults, self._fault_steps):
            if fault.effect == "dead":
                what = "dead (0 N)"
            elif fault.effect == "stuck":
                what = f"stuck at {fault.value_n:g} N"
            else:
                what = f"weak (gain {fault.gain:g})"
            out.append({"time": step * self.h, "kind": "thruster_fault", "thruster": fault.thruster,
                        "message": f"thruster {fault.thruster} {what}"})
            if fault.told_at_s is not None:
                out.append({"time": fault.told_at_s, "kind": "fault_known", "thruster": fault.thruster,
                            "message": f"the controller is told that thruster {fault.thruster} is {fault.effect}"})
        return sorted(out, key=lambda e: e["time"])

    def events(self) -> list[dict]:
        """The run's delay and fault events known before it starts (time, kind, message): the report's timeline."""
        return [{"time": e["time"], "kind": e["kind"], "message": e["message"]} for e in self._events()]

    def metric_events(self, end_s: float) -> list[dict]:
        """The ``events`` metric: the delay and fault events within the run, ``{"t_s", "kind", "thruster",
        "detail"}`` (``thruster`` None for the delay), in time order."""
        return [{"t_s": e["time"], "kind": e["kind"], "thruster": e["thruster"], "detail": e["message"]}
                for e in self._events() if e["time"] <= end_s + 1e-9]

    def newly_known(self, t: float) -> tuple | None:
        """Every fault the controller knows at ``t``, when one became known since the last call; else None."""
        new = [i for i, f in enumerate(self.faults)
               if i not in self._told and f.told_at_s is not None and t + _STEP_EPS * self.h >= f.told_at_s]
        if not new:
            return None
        self._told.update(new)
        return tuple(self.faults[i] for i in sorted(self._told))

    def applied_at(self, step: int, command: np.ndarray) -> np.ndarray:
        """What the plant gets at communication step ``step`` for ``command``."""
        out = np.array(command, dtype=float)
        for fault, at in zip(self.faults, self._fault_steps):
            if step >= at:
                out[fault.thruster - 1] = fault.applied(out[fault.thruster - 1])
        return out

    def advance(self, plant, k: int, m: int, command: np.ndarray, h: float, after: np.ndarray,
                applied: np.ndarray) -> tuple[int, FMUError | None]:
        """Steps ``k .. k + m - 1`` of the plant with ``command`` (computed at step ``k``) queued.

        Writes the state after each step into ``after[:m]`` and what the plant got into
        ``applied[k : k + m]``; returns ``plant.advance``'s (steps made, error), a
        :class:`FMUError` of ``set_thrust`` included.
        """
        self._queue.append((k + self.delay_steps, np.array(command, dtype=float)))
        cuts = {k, k + m}
        cuts.update(s for s, _ in self._queue if k < s < k + m)
        cuts.update(s for s in self._fault_steps if k < s < k + m)
        edges = sorted(cuts)
        made_total = 0
        for start, end in zip(edges[:-1], edges[1:]):
            current = [u for s, u in self._queue if s <= start][-1]
            u = self.applied_at(start, current)
            applied[start:end] = u
            try:
                plant.set_thrust(u)
            except FMUError as exc:
                return made_total, exc
            try:
                made, error = plant.advance(h, after[made_total: made_total + end - start])
            except KeyboardInterrupt as exc:  # Ctrl-C: the steps made count from the period's start
                exc.steps_made = made_total + getattr(exc, "steps_made", 0)
                raise
            made_total += made
            if error is not None:
                return made_total, error
        # the command in effect at the period's last step and those still to come are kept
        in_effect = [i for i, (s, _) in enumerate(self._queue) if s <= k + m - 1]
        self._queue = self._queue[in_effect[-1]:]
        return made_total, None

    def summary(self, end_s: float) -> list[dict]:
        """The ``faults`` metric: each fault, when it acted and when the controller was told (None: not in the run)."""
        out = []
        for fault, step in zip(self.faults, self._fault_steps):
            acted = step * self.h if step * self.h <= end_s + _STEP_EPS * self.h else None
            told = fault.told_at_s if fault.told_at_s is not None and fault.told_at_s <= end_s else None
            out.append({**fault.to_table(), "applied_from_s": acted, "known_at_s": told})
        return out
