"""The optimizers' parameterization, the optimizers, the simulation counts and the falsification bench's table."""

from __future__ import annotations

import json
import math

import numpy as np
import pandas as pd
import pytest

from odin_cosim.cli import main
from odin_cosim.cosim.properties import Verdict, check_safety
from odin_cosim.cosim.results import TRAJECTORY_COLUMNS, RunResult
from odin_cosim.model.parameters import HULL_RADIUS
from odin_cosim.scenario.requirements import Requirements
from odin_cosim.verify.falsification_bench import Trial, markdown_table, summarize
from odin_cosim.verify.optimize import NO_MARGIN_OBJECTIVE, OPTIMIZERS, CrossEntropySettings, objective
from odin_cosim.verify.parameterization import ScenarioSpace, VectorDraws, layout
from odin_cosim.verify.search import METHODS, search
from odin_cosim.verify.seeded_faults import SEEDED_FAULTS
from odin_cosim.verify.strategies import FieldSettings


def _distance_to_path(point, waypoints) -> float:
    best = math.inf
    for a, b in zip(waypoints[:-1], waypoints[1:]):
        t = np.clip(np.dot(point - a, b - a) / np.dot(b - a, b - a), 0.0, 1.0)
        best = min(best, float(np.linalg.norm(a + t * (b - a) - point)))
    return best


def _geometric_runner(record=None):
    """A closed-loop stand-in that flies the straight path: clearance is each obstacle's distance to it, less its radius."""

    def run(scenario):
        n = 20
        waypoints = np.asarray(scenario.path.waypoints, dtype=float)
        frame = pd.DataFrame(0.0, index=range(n), columns=TRAJECTORY_COLUMNS)
        frame["time"] = np.arange(n) * 0.01
        frame[["x", "y", "z"]] = waypoints[-1]
        frame[["ref_x", "ref_y", "ref_z"]] = waypoints[-1]
        gaps = [_distance_to_path(np.asarray(o.center), waypoints) - o.radius + 0.3 for o in scenario.obstacles]
        frame["clearance_m"] = min(gaps) if gaps else np.nan
        frame["centre_distance_m"] = np.nan
        frame["solver_status"] = "ok"
        metrics = {"thrust_limit_n": 30.0, "control_updates": 2, "solver_failures": 0}
        result = RunResult(scenario, frame, metrics, np.zeros((2, 3)))
        if record is not None:
            record.append(result)
        return result

    return run


def _check_valid(scenario, cfg: FieldSettings) -> None:
    assert len(scenario.obstacles) <= cfg.max_obstacles
    assert scenario.vehicle in cfg.vehicles and scenario.path.speed in (0.3, 0.4, 0.5)
    waypoints = np.asarray(scenario.path.waypoints, dtype=float)
    assert cfg.min_waypoints <= len(waypoints) <= cfg.max_waypoints
    assert np.all(np.linalg.norm(np.diff(waypoints, axis=0), axis=1) >= cfg.min_leg_m - 2e-3)
    for i, o in enumerate(scenario.obstacles):
        c = np.asarray(o.center)
        assert cfg.min_radius_m <= o.radius <= cfg.max_radius_m
        for end in (waypoints[0], waypoints[-1]):
            assert np.linalg.norm(c - end) - o.radius - HULL_RADIUS >= cfg.endpoint_clearance_m - 1e-3
        for other in scenario.obstacles[i + 1 :]:
            assert np.linalg.norm(c - np.asarray(other.center)) - o.radius - other.radius >= cfg.passage_m - 1e-3
        assert _distance_to_path(c, waypoints) <= o.radius + HULL_RADIUS + 0.3 + 1e-3
    assert scenario.duration > 0


# ---------------------------------------------------------------------------
# the parameterization


def test_the_same_u_gives_the_same_scenario_and_unused_coordinates_are_ignored():
    space = ScenarioSpace(requirements=Requirements())
    rng = np.random.default_rng(5)
    for _ in range(4):
        u = rng.uniform(size=space.dimension)
        scenario, simplest = space.draw(u)
        assert space.scenario(u.copy()).to_toml() == scenario.to_toml()
        unused = [i for i in range(space.dimension) if i not in simplest]
        assert unused  # e.g. the obstacle slots beyond the drawn count
        other = u.copy()
        other[unused] = rng.uniform(size=len(unused))
        assert space.scenario(other).to_toml() == scenario.to_toml()
        used = space.blocks["path"].offset + 4  # the second waypoint's x: every path has one
        assert used in simplest
        changed = u.copy()
        changed[used] = (changed[used] + 0.5) % 1.0
        assert space.scenario(changed).to_toml() != scenario.to_toml()


def test_random_u_gives_valid_scenarios_of_the_whole_space():
    cfg = FieldSettings()
    space = ScenarioSpace(settings=cfg)
    rng = np.random.default_rng(0)
    seen = {"vehicles": set(), "current": False, "mismatch": False, "obstacles": 0}
    vectors = [np.zeros(space.dimension), np.ones(space.dimension)] + [rng.uniform(size=space.dimension) for _ in range(24)]
    for u in vectors:
        scenario = space.scenario(u)
        _check_valid(scenario, cfg)
        seen["vehicles"].add(scenario.vehicle)
        seen["current"] |= bool(np.linalg.norm(scenario.current) > 0)
        seen["mismatch"] |= bool(scenario.vehicle_parameters)
        seen["obstacles"] = max(seen["obstacles"], len(scenario.obstacles))
    assert seen["vehicles"] == {"paper", "hydro"} and seen["current"] and seen["mismatch"]
    assert seen["obstacles"] >= 4
    # u = 0 is the simplest scenario: fewest waypoints, no obstacle, no current, no mismatch, the slowest speed
    simplest = space.scenario(np.zeros(space.dimension))
    assert len(simplest.path.waypoints) == cfg.min_waypoints and not simplest.obstacles
    assert np.linalg.norm(simplest.current) == 0 and simplest.path.speed == 0.3


def test_vector_draws_map_coordinates_and_reject_a_wrong_dimension():
    blocks = layout(FieldSettings())
    dimension = max(b.offset + b.size * b.items for b in blocks.values())
    u = np.zeros(dimension)
    u[blocks["speed"].offset] = 1.0
    u[blocks["obstacle_count"].offset] = 0.5
    draws = VectorDraws(u, blocks)
    draws.begin("speed")
    assert draws.choice([0.3, 0.4, 0.5]) == 0.5  # u = 1 is the last cell
    draws.begin("obstacle_count")
    assert draws.integer(0, 10) == 5
    draws.begin("current")
    assert draws.boolean() is False and draws.uniform(-2.0, 2.0) == -2.0 and draws.simplest[blocks["current"].offset + 1] == 0.5
    draws.begin("vehicle")
    draws.choice(["paper", "hydro"])
    with pytest.raises(ValueError, match="more values in block 'vehicle'"):
        draws.choice(["paper", "hydro"])
    with pytest.raises(ValueError, match="dimension"):
        VectorDraws(np.zeros(dimension + 1), blocks)


def test_objective_and_settings_are_checked():
    assert objective(Verdict("safety", True, None, "m")) == NO_MARGIN_OBJECTIVE
    assert objective(Verdict("tracking", False, float("nan"), "m")) == -math.inf
    assert objective(Verdict("tracking", True, 0.25, "m")) == 0.25
    with pytest.raises(ValueError, match="population"):
        CrossEntropySettings(population=1)
    with pytest.raises(ValueError, match="elite_fraction"):
        CrossEntropySettings(elite_fraction=0.0)
    assert set(OPTIMIZERS) < set(METHODS) and METHODS[0] == "hypothesis"


# ---------------------------------------------------------------------------
# the searches (on a stand-in for the closed loop)


@pytest.mark.parametrize("method", METHODS)
def test_simulations_to_falsify_is_the_index_of_the_first_failing_run(method, tmp_path):
    runs: list = []
    report = search(_geometric_runner(runs), max_examples=15, seed_value=2, method=method, out_dir=tmp_path,
                    properties=["safety"])
    safety = report.outcomes["safety"]
    assert report.method == method and report.runs == len(runs)
    margins = [check_safety(r, Requirements()).margin for r in runs]
    failing = [i + 1 for i, m in enumerate(margins) if m is not None and m < 0]
    assert not safety.held and failing, f"{method} did not falsify the stand-in"
    assert safety.simulations_to_falsify == failing[0]
    assert report.outcomes["tracking"].simulations_to_falsify is None  # the stand-in tracks perfectly
    # the counterexample is a file with its replay command, and it fails
    text = safety.counterexample_path.read_text()
    assert "odin-cosim run" in text and safety.counterexample_verdict.margin < 0
    assert ("--method " + method in text.splitlines()[0]) == (method != "hypothesis")


def test_minimizing_keeps_the_failure_and_drops_what_it_does_not_need(tmp_path):
    report = search(_geometric_runner(), max_examples=15, seed_value=2, method="cross-entropy", out_dir=tmp_path,
                    properties=["safety"])
    safety = report.outcomes["safety"]
    first, shrunk = safety.first_counterexample.scenario, safety.counterexample.scenario
    assert safety.counterexample_verdict.margin < 0
    assert len(shrunk.obstacles) <= len(first.obstacles) and len(shrunk.obstacles) == 1
    assert np.linalg.norm(shrunk.current) == 0 and not shrunk.vehicle_parameters
    assert report.runs - safety.simulations_to_falsify <= 12  # the quick profile's shrink budget


def test_bad_method_exits_2_and_writes_nothing(tmp_path, capsys):
    out = tmp_path / "v"
    assert main(["verify", "--method", "gradient-descent", "--out", str(out), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "--method" in err and "gradient-descent" in err and "cross-entropy" in err and "Traceback" not in err
    assert not out.exists()
    with pytest.raises(ValueError, match="method"):
        search(_geometric_runner(), method="nope")


# ---------------------------------------------------------------------------
# the bench's table


def test_bench_table_counts_falsified_trials_and_their_simulations():
    trials = [Trial("zero-margin", "cross-entropy", s, n, 5, 1.0) for s, n in enumerate([3, 1, None, 8])]
    trials += [Trial("zero-margin", "hypothesis", s, n, 5, 1.0) for s, n in enumerate([2, 4])]
    rows = summarize(trials)
    ce, hyp = rows
    assert (ce["method"], ce["falsified"], ce["trials"]) == ("cross-entropy", 3, 4)
    assert ce["mean_simulations"] == 4.0 and ce["median_simulations"] == 3.0 and ce["max_simulations"] == 8
    assert ce["meets_target"] is False and hyp["meets_target"] is True  # one trial held
    document = {"trials_per_cell": 4, "budget": 60, "rows": rows, "target": {"every_trial_within": 30, "median_at_most": 12},
                "faults": {"zero-margin": {"property": "safety"}}}
    table = markdown_table(document)
    assert "| zero-margin | safety | cross-entropy | 3 | 4.0 | 3.0 | 8 | no |" in table
    assert {f.label for f in SEEDED_FAULTS} == {"no-avoidance", "zero-margin", "thrust-too-small"}
    assert SEEDED_FAULTS[0].controller == {"apf": False, "obstacle_constraints": False}


def test_bench_options_need_falsification(capsys):
    assert main(["bench", "--trials", "3"]) == 2
    assert "--trials needs --falsification" in capsys.readouterr().err
    assert main(["bench", "--falsification", "--methods", "simplex"]) == 2
    assert "simplex" in capsys.readouterr().err


# ---------------------------------------------------------------------------
# closed loops


@pytest.mark.slow  # closed-loop runs and a fresh-process replay
def test_cross_entropy_catches_the_no_avoidance_fault_and_its_counterexample_replays(tmp_path, fmu_path):
    import subprocess
    import sys

    fault = SEEDED_FAULTS[0]
    config = tmp_path / "config.toml"
    config.write_text("[controller]\n" + fault.config_text)
    out = tmp_path / "v"
    argv = ["verify", "--method", "cross-entropy", "--seed", "0", "--max-examples", "2", "--config", str(config),
            "--out", str(out), "--no-progress"]
    proc = subprocess.run([sys.executable, "-m", "odin_cosim.cli", *argv], capture_output=True, text=True, check=False)
    assert proc.returncode == 1, proc.stderr[-2000:]
    summary = json.loads((out / "verification.json").read_text())
    assert summary["method"] == "cross-entropy"
    safety = summary["properties"]["safety"]
    assert safety["held"] is False and safety["worst_margin"] < 0
    assert 1 <= safety["simulations_to_falsify"] <= 2 <= summary["runs"]
    assert all(v["simulations_to_falsify"] is None for k, v in summary["properties"].items() if v["held"])
    assert safety["replay_reproduced"] is True and "odin-cosim run" in safety["replay"]
    assert "first falsified by simulation" in proc.stdout
    page = (out / "verification.html").read_text()
    assert "Simulations to falsify" in page and "cross-entropy" in page


def test_report_shows_simulations_to_falsify_and_the_method():
    import dataclasses
    import re

    from odin_cosim.report.verification_report import render_verification_report
    from test_verification_report import make_search_report  # tests/ is on sys.path (rootdir conftest)

    report = dataclasses.replace(make_search_report(), method="cross-entropy")
    report.outcomes["safety"].simulations_to_falsify = 4
    page = render_verification_report(report)
    table = page[page.index('<table class="verdicts">'):]
    table = table[: table.index("</table>")]
    assert "<th class=\"num\">Simulations to falsify</th>" in table
    rows = dict((kind, row) for kind, row in re.findall(r"<tr class=\"verdict--(\w+)\">(.*?)</tr>", table, flags=re.S)[:2])
    assert '<td class="num">4</td>' in rows["falsified"]
    assert '<td class="num">\u2014</td>' in rows["held"]
    assert "<td>cross-entropy</td>" in page
