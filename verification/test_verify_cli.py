"""The verifier must hold for the default controller and find the bugs of weakened ones.

Each weakened controller is verified through ``odin-cosim verify --config`` in
the quick profile; the matching property must be reported falsified with a
counterexample file whose replay (``odin-cosim run``) fails the same way.
"""

from __future__ import annotations

import json
import math

import pytest

from odin_cosim.cli import main
from odin_cosim.cosim.master import run_scenario
from odin_cosim.cosim.scenario import load_scenario
from odin_cosim.verify.properties import PROPERTIES

pytestmark = pytest.mark.slow

WEAKENED = [
    ("no-avoidance", "apf = false\nobstacle_constraints = false\n", "safety"),
    ("d-safe-too-large", "d_safe = 2.5\n", "safety"),
    ("thrust-too-small", "thrust_limit = 0.05\n", "tracking"),
]


def _verify(tmp_path, config_text: str | None, seed: int = 0):
    out = tmp_path / "verification"
    argv = ["verify", "--seed", str(seed), "--out", str(out), "--no-progress"]
    if config_text is not None:
        config = tmp_path / "config.toml"
        config.write_text("[controller]\n" + config_text)
        argv += ["--config", str(config)]
    code = main(argv)
    summary = json.loads((out / "verification.json").read_text())
    return code, summary, out


def test_default_controller_holds_every_property(tmp_path, fmu_ready):
    code, summary, out = _verify(tmp_path, None)
    assert summary["examples_run"] >= 1
    failed = {k: v for k, v in summary["properties"].items() if not v["held"]}
    assert code == 0, f"default controller falsified: {failed}"
    assert (out / "verification.html").exists()
    assert not (out / "counterexamples").exists()


@pytest.mark.parametrize("label,config,prop", WEAKENED, ids=[w[0] for w in WEAKENED])
def test_weakened_controller_is_caught_and_replays(tmp_path, fmu_ready, label, config, prop):
    code, summary, out = _verify(tmp_path, config)
    assert code == 1
    verdict = summary["properties"][prop]
    assert verdict["held"] is False
    assert verdict["worst_margin"] < 0
    path = verdict["counterexample"]
    assert path is not None and path.endswith(".toml")
    assert "odin-cosim run" in verdict["replay"]
    # the counterexample is an ordinary scenario file; its replay fails the same way
    scenario = load_scenario(path)
    replay = run_scenario(scenario)
    again = PROPERTIES[prop](replay)
    assert not again.held
    text = (out / "verification.html").read_text()
    assert path.split("/")[-1] in text
    # the same file through the CLI gives the same numbers (determinism)
    replay_dir = tmp_path / "replay"
    assert main(["run", path, "--out", str(replay_dir), "--no-progress"]) in (0, 1)
    metrics = json.loads((replay_dir / "metrics.json").read_text())
    if prop == "safety":
        assert math.isclose(metrics["min_clearance_m"], replay.metrics["min_clearance_m"], rel_tol=0, abs_tol=1e-12)
    else:
        assert math.isclose(metrics["final_error_m"], replay.metrics["final_error_m"], rel_tol=0, abs_tol=1e-12)


def test_bad_config_exits_2_and_writes_nothing(tmp_path, capsys):
    config = tmp_path / "bad.toml"
    config.write_text("[controller]\nhorizon = 0\n")
    out = tmp_path / "v"
    assert main(["verify", "--config", str(config), "--out", str(out), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "bad.toml" in err and "horizon" in err
    assert not out.exists()
