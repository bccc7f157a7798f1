"""The verifier must hold for the default controller and find the bugs of weakened ones.

Each weakened controller is verified through ``odin-cosim verify --config`` in
the quick profile; the matching property must be reported falsified with a
counterexample file whose replay (``odin-cosim run``) fails the same way.
Properties are judged against the requirements (default 0.2 m hull
clearance), never against the controller's own d_safe: a controller that
plans with ``d_safe = 0`` is caught.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys

import pytest

from odin_cosim.cli import main
from odin_cosim.cosim.master import run_scenario
from odin_cosim.scenario.definition import load_scenario
from odin_cosim.cosim.properties import PROPERTIES
from odin_cosim.verify.seeded_faults import SEEDED_FAULTS

pytestmark = pytest.mark.slow

WEAKENED = [(f.label, f.config_text, f.prop, f.seed, f.examples) for f in SEEDED_FAULTS]
# label, [controller] table, property, seed, examples: one table with the falsification bench (see there)


def _verify(tmp_path, config_text: str | None, seed: int = 0, max_examples: int | None = None):
    out = tmp_path / "verification"
    argv = ["verify", "--seed", str(seed), "--out", str(out), "--no-progress"]
    if max_examples is not None:
        argv += ["--max-examples", str(max_examples)]
    if config_text is not None:
        config = tmp_path / "config.toml"
        config.write_text("[controller]\n" + config_text)
        argv += ["--config", str(config)]
    # in a fresh process, as a user runs it: the search's verdicts must not depend on what ran before
    proc = subprocess.run([sys.executable, "-m", "odin_cosim.cli", *argv], capture_output=True, text=True, check=False)
    assert proc.returncode in (0, 1), proc.stderr[-2000:]
    summary = json.loads((out / "verification.json").read_text())
    return proc.returncode, summary, out


def test_default_controller_holds_every_property(tmp_path, fmu_path):
    code, summary, out = _verify(tmp_path, None)
    assert summary["examples_run"] >= 1
    failed = {k: v for k, v in summary["properties"].items() if not v["held"]}
    assert code == 0, f"default controller falsified: {failed}"
    assert all(v["simulations_to_falsify"] is None for v in summary["properties"].values())
    assert (out / "verification.html").exists()
    assert not (out / "counterexamples").exists()


@pytest.mark.parametrize("label,config,prop,seed,examples", WEAKENED, ids=[w[0] for w in WEAKENED])
def test_weakened_controller_is_caught_and_replays(tmp_path, fmu_path, label, config, prop, seed, examples):
    code, summary, out = _verify(tmp_path, config, seed, examples)
    assert code == 1
    verdict = summary["properties"][prop]
    assert verdict["held"] is False
    assert verdict["worst_margin"] < 0
    # counted like every method: the index of the first falsifying run among the search's runs
    assert summary["method"] == "hypothesis"
    assert 1 <= verdict["simulations_to_falsify"] <= summary["runs"]
    # the requirement and the controller's d_safe are reported apart
    assert summary["requirements"]["min_clearance_m"] == 0.2
    if label == "zero-margin":
        assert summary["controller_d_safe_m"] == 0.0
    path = verdict["counterexample"]
    assert path is not None and path.endswith(".toml")
    assert "odin-cosim run" in verdict["replay"]
    assert verdict["replay_reproduced"] is True  # also in a fresh process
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
        assert metrics["min_clearance_m"] < summary["requirements"]["min_clearance_m"]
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


@pytest.mark.parametrize(
    "text,key",
    [
        ("[requirements]\nmin_clearance_m = -0.1\n", "min_clearance_m"),
        ("[requirements]\nmin_clearence_m = 0.3\n", "min_clearence_m"),
        ("[controller]\nd_safe = 0.3\n", "controller"),
        ("min_clearance_m = 0.3\n", "min_clearance_m"),
        ("[requirements\n", "not valid TOML"),
    ],
    ids=["negative", "misspelt", "not-a-requirement", "no-table", "bad-toml"],
)
def test_bad_requirements_file_exits_2_and_writes_nothing(tmp_path, capsys, text, key):
    path = tmp_path / "needs.toml"
    path.write_text(text)
    out = tmp_path / "v"
    assert main(["verify", "--requirements", str(path), "--out", str(out), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "needs.toml" in err and key in err
    assert "Traceback" not in err
    assert not out.exists()


def test_replay_in_a_fresh_process_judges_against_the_given_requirement(tmp_path, fmu_path):
    from odin_cosim.scenario.requirements import Requirements
    from odin_cosim.verify.replay import replay_in_fresh_process

    path = tmp_path / "near.toml"
    path.write_text(
        'name = "near"\nduration = 3.0\nvehicle = "hydro"\n'
        "[path]\nwaypoints = [[0, 0, 0], [2, 0, 0]]\nspeed = 0.3\n"
        "[[obstacles]]\ncenter = [1.0, 1.2, 0.0]\nradius = 0.3\n"
    )
    strict = replay_in_fresh_process(path, "safety", Requirements(min_clearance_m=5.0))
    assert strict.reproduced and strict.margin < 0 and "reproduced in a fresh process" in strict.message
    relaxed = replay_in_fresh_process(path, "safety", Requirements(min_clearance_m=0.01))
    assert not relaxed.reproduced and relaxed.margin > 0 and "NOT reproduced" in relaxed.message
    broken = replay_in_fresh_process(tmp_path / "missing.toml", "safety", Requirements())
    assert not broken.reproduced and "failed" in broken.message
