"""A sensor faster than the controller is read between the updates (the filter predicts from reading to reading)."""

from __future__ import annotations

import numpy as np

from odin_cosim.cosim.master import run_scenario
from odin_cosim.scenario.definition import load_scenario
from odin_cosim.world import build_world


def _scenario(**navigation):
    return load_scenario({
        "name": "fast-dvl", "duration": 4.0,
        "path": {"waypoints": [[0, 0, 0], [3, 0, 0]], "speed": 0.4},
        "navigation": {"preset": "poor", "seed": 5, **navigation},
    })  # fmt: skip


def _count_reads(monkeypatch, scenario):
    from odin_cosim.world import sensors

    counts: dict[str, list[float]] = {}
    read = sensors.Sensor.read

    def counting(self, t, x, current=None):
        counts.setdefault(self.name, []).append(round(t, 6))
        return read(self, t, x, current)

    monkeypatch.setattr(sensors.Sensor, "read", counting)
    result = run_scenario(scenario)
    assert result.error is None
    return counts, result


def test_a_50_hz_dvl_with_a_10_hz_controller_gives_every_sample(monkeypatch):
    counts, result = _count_reads(monkeypatch, _scenario(dvl_rate_hz=50.0))
    dvl = counts["dvl"]
    assert len(dvl) == len(set(dvl)) and np.allclose(np.diff(dvl), 0.02)  # every 20 ms, none twice
    assert dvl[0] == 0.0 and dvl[-1] >= 3.9
    updates = len(counts["ahrs"])  # the others: once per update (0, 0.1, ... 3.9 s)
    assert len(counts["gyro"]) == updates and len(dvl) == 5 * (updates - 1) + 1
    assert result.metrics["nav_error_rms_m"] > 0.0


def test_a_sensor_at_or_below_the_controller_rate_is_read_at_the_updates_only(monkeypatch):
    counts, _ = _count_reads(monkeypatch, _scenario(dvl_rate_hz=10.0))
    assert np.allclose(np.diff(counts["dvl"]), 0.1)
    world = build_world(_scenario(dvl_rate_hz=10.0), None)
    assert world._fast == []
    assert [s.name for s in build_world(_scenario(dvl_rate_hz=20.0), None)._fast] == ["dvl"]
