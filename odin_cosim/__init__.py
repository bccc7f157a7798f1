"""odin-cosim: FMI co-simulation and verification toolkit for the ODIN vehicle.

The Python API for scripts and notebooks::

    import odin_cosim

    scenario = odin_cosim.load_scenario("paper-3d")        # a built-in, a .toml path or a dict
    closer = scenario.replace(duration=30.0)                # a changed copy (Scenario is frozen)
    result = odin_cosim.run_scenario("paper-xy")            # a Scenario, a name, a path or a dict -> RunResult
    result.metrics["min_clearance_m"], result.trajectory    # dict, pandas.DataFrame
    result.passed, result.failures()                         # judged against the scenario's requirements
    result.write("reports/mine")                             # trajectory.csv, metrics.json, scenario.toml
    odin_cosim.RunResult.read("reports/mine")                # ... and back
    odin_cosim.write_run_outputs(result, "reports/mine")     # the same files and report.html
    odin_cosim.verify(max_examples=5, seed=0)                # the property search -> VerificationResult
    odin_cosim.run_campaign("campaigns/fields-200.toml", out="reports/c", runs=10)   # -> CampaignResult
    odin_cosim.METRICS["min_clearance_m"].unit               # what a metrics.json key means: "m"

The names are imported on first use, so ``import odin_cosim`` stays cheap.
"""

from __future__ import annotations

import importlib

from odin_cosim.provenance import VERSION

__version__ = VERSION

__all__ = [
    "__version__",
    "load_scenario",
    "scenario_from_dict",
    "run_scenario",
    "RunResult",
    "Scenario",
    "Requirements",
    "write_run_outputs",
    "Metric",
    "METRICS",
    "verify",
    "run_campaign",
    "ScenarioError",
    "InputError",
]

_LAZY = {
    "load_scenario": ("odin_cosim.cosim.loading", "load_scenario"),
    "scenario_from_dict": ("odin_cosim.cosim.loading", "scenario_from_dict"),
    "Scenario": ("odin_cosim.scenario.definition", "Scenario"),
    "run_scenario": ("odin_cosim.cosim.master", "run_scenario"),
    "RunResult": ("odin_cosim.cosim.results", "RunResult"),
    "Requirements": ("odin_cosim.scenario.requirements", "Requirements"),
    "write_run_outputs": ("odin_cosim.report.run_report", "write_run_outputs"),
    "Metric": ("odin_cosim.cosim.metric_definitions", "Metric"),
    "METRICS": ("odin_cosim.cosim.metric_definitions", "METRICS"),
    "run_campaign": ("odin_cosim.api", "run_campaign"),
    "ScenarioError": ("odin_cosim.errors", "ScenarioError"),
    "InputError": ("odin_cosim.errors", "InputError"),
}


def __getattr__(name: str):
    if name == "verify":  # the subpackage, whose module object is callable (odin_cosim.api.verify)
        return importlib.import_module("odin_cosim.verify")
    if name in _LAZY:
        module, attr = _LAZY[name]
        value = getattr(importlib.import_module(module), attr)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'odin_cosim' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(__all__)
