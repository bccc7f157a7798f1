"""The first run: solvers compiled at fmu build time, a word while compiling, caches under XDG_CACHE_HOME."""

from __future__ import annotations

import logging
from pathlib import Path

import casadi as ca
import pytest

from odin_cosim.cli import main
from odin_cosim.control import codegen_cache
from odin_cosim.files import cache_home


def test_caches_follow_xdg_cache_home(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    monkeypatch.delenv("ODIN_COSIM_CACHE", raising=False)
    assert cache_home() == tmp_path / "xdg" / "odin-cosim"
    assert codegen_cache.cache_root() == tmp_path / "xdg" / "odin-cosim" / "nmpc"
    monkeypatch.setenv("XDG_CACHE_HOME", "relative/path")  # not absolute: ignored, as the XDG rule says
    assert cache_home() == Path.home() / ".cache" / "odin-cosim"


def test_a_compile_says_so_once(tmp_path, caplog):
    x = ca.SX.sym("x")
    functions = [ca.Function("first_run_square", [x], [x * x])]
    with caplog.at_level(logging.INFO, logger="odin_cosim.notice"):
        codegen_cache.load_or_build(functions, name="first_run", cache_dir=tmp_path)
        codegen_cache.load_or_build(functions, name="first_run", cache_dir=tmp_path)  # cached: no word
    notices = [r.getMessage() for r in caplog.records if r.name == "odin_cosim.notice"]
    assert len(notices) == 1 and "compiling the NMPC solver" in notices[0] and str(tmp_path) in notices[0]


def test_fmu_build_prepares_the_builtin_solvers(monkeypatch, tmp_path, capsys, fmu_path):
    seen = []
    monkeypatch.setattr("odin_cosim.control.controller.prepare_solvers", lambda scenarios: seen.extend(s.name for s in scenarios))
    assert main(["fmu", "build"]) == 0
    assert sorted(seen) == ["paper-3d", "paper-climb", "paper-xy"]
    seen.clear()
    assert main(["fmu", "build", "--no-solvers"]) == 0
    assert seen == []


def test_a_prebuilt_helper_is_copied_not_compiled(tmp_path, monkeypatch):
    """cached_library takes a library of the same key from the prebuilt folder (what odin-cosim fmu build installs
    beside the plant FMU) instead of running the compiler."""
    from odin_cosim import compiler
    from odin_cosim.compiler import cached_library

    source = tmp_path / "one.c"
    source.write_text("double odin_one(void) { return 1.0; }\n")
    flags = ("-O1", "-fPIC", "-shared")
    built = cached_library(source, tmp_path / "first", "odin_one", flags, what="building one")
    prebuilt = tmp_path / "prebuilt"
    prebuilt.mkdir()
    (prebuilt / built.name).write_bytes(built.read_bytes())

    def no_compiler(*args, **kwargs):
        raise AssertionError("the compiler ran although the library was prebuilt")

    monkeypatch.setattr(compiler, "run_compiler", no_compiler)
    copied = cached_library(source, tmp_path / "second", "odin_one", flags, what="building one", prebuilt=prebuilt)
    assert copied.name == built.name and copied.read_bytes() == built.read_bytes()
    source.write_text("double odin_one(void) { return 2.0; }\n")  # another source, another key: compiled
    with pytest.raises(AssertionError, match="the compiler ran"):
        cached_library(source, tmp_path / "second", "odin_one", flags, what="building one", prebuilt=prebuilt)
