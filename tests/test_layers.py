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


def test_the_scenario_layer_alone_finds_the_check_by_its_module(user_scenario):
    code = ("import sys\n"
            "from odin_cosim.scenario.definition import load_scenario\n"
            "assert 'odin_cosim.control.user_module' not in sys.modules\n"
            "try:\n"
            f"    load_scenario({str(user_scenario)!r})\n"
            "except Exception as exc:\n"
            "    print(type(exc).__name__, '|', getattr(exc, 'field', ''), '|', exc)\n")
    done = _fresh(code)
    assert done.returncode == 0, done.stderr
    kind, field, message = done.stdout.split("|", 2)
    assert kind.strip() == "ScenarioError" and field.strip() == "controller.python"
    assert "no module 'no_such_module'" in message


def test_a_check_that_its_module_does_not_register_is_refused(monkeypatch):
    from odin_cosim.scenario import user_files

    monkeypatch.setitem(user_files._GIVERS, "python controller", "odin_cosim.errors")
    monkeypatch.delitem(user_files._CHECKS, "python controller", raising=False)
    with pytest.raises(user_files.CheckNotRegistered, match="odin_cosim.errors"):
        user_files.checker("python controller")


def test_an_unknown_kind_of_users_file_is_refused():
    from odin_cosim.scenario import user_files

    with pytest.raises(ValueError, match="not a kind of user's file"):
        user_files.register("python plant", print)
