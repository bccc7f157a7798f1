"""Built-in scenario files (package data): ``paper-3d``, ``paper-xy``, ``paper-climb``.

The three scenarios of the published simulation (``docs/published-method.md``).
Load them with :func:`odin_cosim.scenario.definition.load_scenario` by name, list
them with :func:`odin_cosim.scenario.definition.builtin_names`.
"""

from pathlib import Path

__all__ = ["SCENARIO_DIR"]

SCENARIO_DIR = Path(__file__).resolve().parent
"""This folder: one ``NAME.toml`` per built-in scenario."""
