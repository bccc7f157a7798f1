"""The house: each layer imports only the layers below it, no circle of imports, a user's files checked by their layers.

The contracts are those of ``[tool.importlinter]`` in pyproject.toml (docs/architecture.md draws them);
import-linter reads every import, those inside functions too.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def test_the_import_contracts_hold():
    # in a child process: import-linter configures logging (dictConfig), which would silence this process's loggers
    code = ("import sys; from importlinter.cli import lint_imports; "
            "sys.exit(lint_imports(config_filename=sys.argv[1], no_cache=True, no_logo=True))")
    done = subprocess.run([sys.executable, "-c", code, str(REPO / "pyproject.toml")], cwd=REPO, capture_output=True,
                          text=True, timeout=300)
    assert done.returncode == 0, done.stdout + done.stderr
    assert "2 kept, 0 broken" in done.stdout


def _fresh(code: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, timeout=120)


@pytest.fixture()
def user_scenario(tmp_path) -> Path:
    path = tmp_path / "mine.toml"
    path.write_text('name = "mine"\nduration = 1.0\n[path]\nwaypoints = [[0, 0, 0], [1, 0, 0]]\n'
                    '[controller]\npython = "no_such_module:make"\n')
    return path


def test_a_users_module_is_checked_when_the_scenario_loads(user_scenario):
    code = ("import odin_cosim\n"
            "try:\n"
            f"    odin_cosim.load_scenario({str(user_scenario)!r})\n"
            "except odin_cosim.ScenarioError as exc:\n"
            "    print(exc.field, '|', exc)\n")
    done = _fresh(code)
    assert done.returncode == 0, done.stderr
    field, message = done.stdout.split("|", 1)
    assert field.strip() == "controller.python"
    assert str(user_scenario) in message and "no module 'no_such_module'" in message


def test_the_scenario_layer_alone_refuses_a_users_file_it_cannot_check(user_scenario):
    code = ("from odin_cosim.scenario.definition import load_scenario\n"
            "from odin_cosim.scenario.user_files import CheckNotRegistered\n"
            "try:\n"
            f"    load_scenario({str(user_scenario)!r})\n"
            "except CheckNotRegistered as exc:\n"
            "    print(exc)\n")
    done = _fresh(code)
    assert done.returncode == 0, done.stderr
    assert "odin_cosim.control.user_module" in done.stdout and "odin_cosim.load_scenario" in done.stdout


def test_an_unknown_kind_of_users_file_is_refused():
    from odin_cosim.scenario import user_files

    with pytest.raises(ValueError, match="not a kind of user's file"):
        user_files.register("python plant", print)
