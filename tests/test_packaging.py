"""The wheel: it carries the FMU's C sources, and an installed copy builds the FMU and runs a scenario."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import sysconfig
import venv
import zipfile
from email.parser import Parser
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
_SKIP = {".git", ".venv", "build", "reports", "dist", "__pycache__", ".pytest_cache", ".hypothesis"}


def _env_without_checkout(**extra: str) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV")}
    env.update(extra)
    return env


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> tuple[Path, str]:
    """The wheel built from a copy of the checkout (no build/ or egg-info left in the tree), and pip's output."""
    pytest.importorskip("setuptools", minversion="77")
    root = tmp_path_factory.mktemp("wheel")
    src = root / "src"
    shutil.copytree(REPO, src, ignore=lambda d, names: [n for n in names if n in _SKIP or n.endswith(".egg-info")])
    proc = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-w", str(root / "dist"), str(src)],
        capture_output=True, text=True, timeout=600, env=_env_without_checkout(),
    )
    output = proc.stdout + proc.stderr
    assert proc.returncode == 0, output
    (path,) = (root / "dist").glob("odin_cosim-*.whl")
    return path, output


def test_wheel_carries_the_c_sources_and_license_metadata(wheel):
    path, output = wheel
    with zipfile.ZipFile(path) as zf:
        names = set(zf.namelist())
        (metadata_name,) = [n for n in names if n.endswith(".dist-info/METADATA")]
        metadata = Parser().parsestr(zf.read(metadata_name).decode())
    sources = REPO / "fmus" / "odin"
    expected = {f"odin_cosim/fmu/csrc/{p.relative_to(sources).as_posix()}" for p in sources.rglob("*") if p.is_file()}
    assert expected and expected <= names, sorted(expected - names)
    assert {"odin_cosim/fmu/csrc/fmi2.c", "odin_cosim/fmu/csrc/include/fmi2Functions.h"} <= names
    nmpc = REPO / "fmus" / "odin_nmpc"
    expected_nmpc = {f"odin_cosim/exchange/csrc_nmpc/{p.name}" for p in nmpc.iterdir() if p.is_file()}
    assert "odin_cosim/exchange/csrc_nmpc/controller.c" in expected_nmpc and expected_nmpc <= names
    assert {"odin_cosim/control/odin_sqp.c", "odin_cosim/cosim/csv_format.c", "odin_cosim/fmu/plant_loop.c"} <= names
    assert not any(n.endswith("/config.h") for n in names)  # generated at build time
    assert "odin_cosim/scenario/builtin/paper-xy.toml" in names
    assert "odin_cosim/report/templates/run_report.html" in names
    templates = REPO / "odin_cosim" / "fmu" / "templates"
    expected_templates = {f"odin_cosim/fmu/templates/{p.name}" for p in templates.glob("*.xml")}
    assert expected_templates and expected_templates <= names, sorted(expected_templates - names)
    assert not any("__pycache__" in n or n.startswith(("tests/", "fmus/")) for n in names)
    assert metadata["License-Expression"] == "MIT AND BSD-2-Clause"
    assert any(n.endswith(".dist-info/licenses/LICENSE") for n in names)
    # the metadata is in the current form: no deprecated license table, no ignored package folders
    assert "Deprecat" not in output and "is absent from the `packages` configuration" not in output, output


@pytest.mark.slow
def test_installed_wheel_builds_the_fmu_and_runs_a_scenario_from_any_folder(wheel, tmp_path):
    """A fresh venv with only the wheel (its dependencies come from this environment's site-packages)."""
    path, _ = wheel
    env_dir = tmp_path / "venv"
    venv.EnvBuilder(with_pip=True).create(env_dir)
    python = env_dir / "bin" / "python"
    purelib = Path(subprocess.run([str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                                  capture_output=True, text=True, check=True).stdout.strip())
    # the dependencies, without this checkout: a plain path line (no .pth of that folder is run,
    # so the checkout's editable-install hook is not)
    deps = {sysconfig.get_paths()["purelib"], sysconfig.get_paths()["platlib"]}
    (purelib / "zz_test_dependencies.pth").write_text("\n".join(sorted(deps)) + "\n")
    env = _env_without_checkout(XDG_CACHE_HOME=str(tmp_path / "cache"), HOME=str(tmp_path / "home"))
    install = subprocess.run([str(python), "-m", "pip", "install", "--no-deps", "--no-index", str(path)],
                             capture_output=True, text=True, timeout=300, env=env)
    assert install.returncode == 0, install.stdout + install.stderr
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    where = subprocess.run([str(python), "-c", "import odin_cosim.fmu.build as b; print(b.__file__, b.sources_dir())"],
                           capture_output=True, text=True, cwd=elsewhere, env=env, check=True).stdout
    assert str(purelib) in where and str(REPO) not in where, where
    cli = env_dir / "bin" / "odin-cosim"
    build = subprocess.run([str(cli), "fmu", "build", "--no-solvers"], capture_output=True, text=True, cwd=elsewhere, env=env,
                           timeout=600)
    assert build.returncode == 0, build.stdout + build.stderr
    fmu = tmp_path / "cache" / "odin-cosim" / "ODIN.fmu"
    assert build.stdout.strip() == str(fmu) and fmu.is_file()
    validate = subprocess.run([str(cli), "fmu", "validate", str(fmu)], capture_output=True, text=True, env=env)
    assert validate.returncode == 0, validate.stdout + validate.stderr
    out = tmp_path / "run"
    run = subprocess.run([str(cli), "run", "paper-xy", "--out", str(out), "--no-progress"], capture_output=True,
                         text=True, cwd=elsewhere, env=env, timeout=900)
    assert run.returncode == 0, run.stdout + run.stderr
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["goal_reached"] is True
    controller = tmp_path / "controller"
    export = subprocess.run([str(cli), "controller", "export", "paper-xy", "--out", str(controller)],
                            capture_output=True, text=True, cwd=elsewhere, env=env, timeout=900)
    assert export.returncode == 0, export.stdout + export.stderr
    validate = subprocess.run([str(cli), "fmu", "validate", str(controller / "ODIN_NMPC.fmu")], capture_output=True,
                              text=True, env=env)
    assert validate.returncode == 0, validate.stdout + validate.stderr
    assert not (elsewhere / "build").exists()  # nothing built into the working folder
