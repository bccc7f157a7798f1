"""Physics that cannot run is refused when the scenario loads (exit 2), not at t = 0."""

from __future__ import annotations

import numpy as np
import pytest

from odin_cosim.cli import main
from odin_cosim.errors import ScenarioError
from odin_cosim.model.dynamics import mass_matrix_value
from odin_cosim.model.parameters import PRESETS
from odin_cosim.scenario import scenario_from_dict
from odin_cosim.scenario.limits import DIVERGENCE

BASE = {"name": "checks", "duration": 2.0, "path": {"waypoints": [[0, 0, 0], [1, 0, 0]]}}


def test_a_mass_matrix_that_is_not_positive_definite_is_refused(tmp_path, capsys):
    low = {"inertia_x": 0.001, "inertia_y": 0.001, "inertia_z": 0.001}
    params = PRESETS["hydro"].replace(**low)
    assert np.linalg.eigvalsh(mass_matrix_value(params)).min() < 0  # the case is real: cg_z = 2 cm
    with pytest.raises(ScenarioError, match="not positive definite") as exc:
        scenario_from_dict({**BASE, "vehicle": "hydro", "vehicle_parameters": low})
    assert exc.value.field == "vehicle_parameters"
    with pytest.raises(ScenarioError, match="model_parameters give a mass matrix"):
        scenario_from_dict({**BASE, "controller": {"model": "hydro"}, "model_parameters": low})
    # the paper preset (r_G = 0) stays positive definite with the same inertia
    scenario_from_dict({**BASE, "vehicle": "paper", "vehicle_parameters": low})
    path = tmp_path / "low.toml"
    path.write_text('name = "low"\nduration = 2.0\nvehicle = "hydro"\n[path]\nwaypoints = [[0, 0, 0], [1, 0, 0]]\n'
                    "[vehicle_parameters]\ninertia_x = 0.001\ninertia_y = 0.001\ninertia_z = 0.001\n")
    assert main(["run", str(path), "--out", str(tmp_path / "out"), "--no-progress"]) == 2
    assert "not positive definite" in capsys.readouterr().err and not (tmp_path / "out").exists()


@pytest.mark.parametrize(("index", "bound"), [(0, DIVERGENCE.speed_mps), (5, DIVERGENCE.angular_rate_rad_s)])
def test_a_start_velocity_beyond_the_divergence_limits_is_refused(index, bound):
    velocity = [0.0] * 6
    velocity[index] = bound * 1.2
    with pytest.raises(ScenarioError, match="at which a run counts as diverged") as exc:
        scenario_from_dict({**BASE, "start": {"velocity": velocity}})
    assert exc.value.field == "start.velocity"
    velocity[index] = bound * 0.9
    scenario_from_dict({**BASE, "start": {"velocity": velocity}})
