"""The tracking OCP's facts kept on disk (odin_cosim.control.problem_memo): the same problem, its NLP built on demand."""

from __future__ import annotations

import functools

import numpy as np
import pytest

from odin_cosim.control import controller as ctl
from odin_cosim.control.ocp import build_tracking_ocp
from odin_cosim.control.problem_memo import PROBLEMS_DIR, DeferredNLPProblem, tracking_problem
from odin_cosim.scenario.definition import load_scenario


@pytest.fixture(scope="module")
def design():
    scenario = load_scenario("paper-3d")
    return ctl.tracking_design(scenario.model_parameters_resolved(), scenario.controller, len(scenario.obstacles))


def _kept(design, folder):
    builds = []

    def build():
        builds.append(1)
        return build_tracking_ocp(design.settings)

    return tracking_problem(*design.solver_key, build, cache_dir=folder), builds


def test_the_second_process_gets_the_same_facts_without_building(design, tmp_path):
    first, builds = _kept(design, tmp_path)
    assert builds == [1] and not isinstance(first, DeferredNLPProblem)
    assert len(list((tmp_path / PROBLEMS_DIR).glob("*.npz"))) == 1
    again, builds = _kept(design, tmp_path)
    assert isinstance(again, DeferredNLPProblem) and builds == []  # nothing built yet
    for name in ("lbw", "ubw", "lbg", "ubg"):
        assert np.array_equal(getattr(again, name), getattr(first, name))
    assert again.layout == first.layout and list(again.layout["p"]) == list(first.layout["p"])
    assert (again.n_w, again.n_p, again.n_intervals, again.n_controls, again.n_input) == (
        first.n_w, first.n_p, first.n_intervals, first.n_controls, first.n_input)
    assert again.fingerprint() == first.fingerprint() and builds == []
    assert again.nlp["x"].numel() == first.n_w and builds == [1]  # asked for: built, once
    again.nlp
    assert builds == [1]


def test_other_settings_are_another_entry(design, tmp_path):
    _kept(design, tmp_path)
    other = ctl.OCPSettings(**{**{f: getattr(design.settings, f) for f in ("horizon", "control_horizon")},
                               "sample_time": design.settings.sample_time})
    tracking_problem(other, b"", functools.partial(build_tracking_ocp, other), cache_dir=tmp_path)
    assert len(list((tmp_path / PROBLEMS_DIR).glob("*.npz"))) == 2


def test_an_unreadable_entry_is_built_again(design, tmp_path):
    _kept(design, tmp_path)
    (entry,) = (tmp_path / PROBLEMS_DIR).glob("*.npz")
    entry.write_bytes(b"not an npz archive")
    problem, builds = _kept(design, tmp_path)
    assert builds == [1] and not isinstance(problem, DeferredNLPProblem)
    problem, builds = _kept(design, tmp_path)  # and kept again
    assert builds == [] and isinstance(problem, DeferredNLPProblem)


def test_a_controller_on_a_deferred_problem_decides_the_same(design, tmp_path, monkeypatch):
    scenario = load_scenario("paper-3d")
    built = ctl.make_controller(scenario)
    _kept(design, tmp_path)
    deferred, _ = _kept(design, tmp_path)
    monkeypatch.setattr(ctl, "_tracking_problem", lambda settings, key: deferred)
    again = ctl.make_controller(scenario)
    assert again.problem is deferred
    x = np.asarray(scenario.start_state, dtype=float)
    for k in range(5):
        a, b = built.update(0.1 * k, x), again.update(0.1 * k, x)
        assert np.array_equal(a.thrust, b.thrust) and a.status == b.status and a.solver_status == b.solver_status
        x = x + np.r_[0.02, 0.01, 0.0, np.zeros(9)]
    assert deferred._built_nlp is None  # the updates never needed the expressions
