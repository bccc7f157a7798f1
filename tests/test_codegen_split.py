"""The generated C cut into content-addressed units (codegen_split) and the object store of the cache."""

from __future__ import annotations

import json

import casadi as ca
import numpy as np
import pytest

from odin_cosim.control import codegen_cache, codegen_split


def _chain(name: str, n: int = 400, scale: float = 1.0) -> ca.Function:
    """A straight-line SX function of about ``n`` statements (with its Jacobian: a few hundred)."""
    x = ca.SX.sym("x", 3)
    y = x
    for k in range(n // 8):
        y = ca.vertcat(ca.sin(y[0] * y[1]) + scale, y[2] * ca.cos(y[0]) - 0.1 * k, ca.sqrt(y[1] ** 2 + 1.0))
    return ca.Function(name, [x], [y, ca.jacobian(y, x)], ["x"], ["y", "j"])


def _caller(name: str, inner: ca.Function) -> ca.Function:
    """An MX function calling ``inner`` twice (stays in the first unit)."""
    x = ca.MX.sym("x", 3)
    y, _ = inner(x)
    z, j = inner(y)
    return ca.Function(name, [x], [z, ca.mtimes(j, y)], ["x"], ["z", "v"])


def _generated(*functions: ca.Function) -> str:
    gen = ca.CodeGenerator("t.c", {"with_header": False})
    for fn in functions:
        gen.add(fn)
    return gen.dump()


def test_split_moves_straight_line_functions_and_keeps_the_rest():
    inner = _chain("inner")
    source = _generated(_caller("outer", inner))
    first, units = codegen_split.split_source(source)
    assert len(units) == 1  # inner (called twice, generated once); outer calls it: not straight-line
    unit = units[0]
    assert unit.symbol.startswith("odin_fn_") and unit.symbol in unit.text
    assert f"return {unit.symbol}(arg, res, iw, w, mem);" in first
    assert "outer" in first and "casadi_f" in first
    # the text names the function: the same function gives the same unit, another a different one
    again = codegen_split.split_source(_generated(_caller("outer2", _chain("inner2"))))[1]
    assert [u.symbol for u in again] == [unit.symbol]
    other = codegen_split.split_source(_generated(_caller("outer", _chain("inner", scale=2.0))))[1]
    assert other[0].symbol != unit.symbol


def test_split_leaves_text_without_straight_line_functions_alone():
    x = ca.SX.sym("x", 2)
    small = ca.Function("small", [x], [ca.sumsqr(x)])  # fewer statements than MIN_STATEMENTS
    source = _generated(small)
    assert codegen_split.split_source(source) == (source, [])


def _values(fn, x):
    return [np.array(v).tobytes() for v in fn(x)]


def test_split_library_gives_the_same_doubles_and_shares_objects(tmp_path, monkeypatch):
    monkeypatch.setenv(codegen_cache.PREBUILT_ENV, "none")
    inner = _chain("inner", n=400)
    x = np.array([0.3, -0.7, 1.1])
    built = codegen_cache.load_or_build([_caller("outer", inner)], name="split", cache_dir=tmp_path)
    manifest = json.loads((built.cache.path / "manifest.json").read_text())
    assert len(manifest["objects"]) == 1
    objects = sorted((tmp_path / codegen_cache.OBJECTS_DIR).iterdir())
    assert [p.name for p in objects] == manifest["objects"]
    # the same numbers as CasADi's own evaluation of the functions (no reassociation)
    assert _values(built.functions["outer"], x) == _values(_caller("outer", inner), x)
    # another library with the same inner function links the stored object instead of compiling it
    before, content = objects[0].stat(), objects[0].read_bytes()
    other = codegen_cache.load_or_build([_caller("outer_b", inner)], name="split", cache_dir=tmp_path)
    assert other.cache.compiled
    after = objects[0].stat()  # the same file (a compile would have renamed a new one into place), marked used
    assert after.st_ino == before.st_ino and objects[0].read_bytes() == content
    assert after.st_mtime_ns >= before.st_mtime_ns
    assert json.loads((other.cache.path / "manifest.json").read_text())["objects"] == manifest["objects"]
    assert _values(other.functions["outer_b"], x) == _values(built.functions["outer"], x)


def test_prebuilt_objects_are_installed_and_found(tmp_path, monkeypatch):
    store = tmp_path / "prebuilt"
    monkeypatch.setenv(codegen_cache.PREBUILT_ENV, str(store))
    inner = _chain("inner_p", n=200)
    codegen_cache.load_or_build([_caller("outer_p", inner)], name="pre", cache_dir=tmp_path / "first")
    assert codegen_cache.install_objects() >= 1
    names = {p.name for p in store.iterdir()}
    # an empty cache: the unit comes from the prebuilt folder, nothing is compiled into objects/
    again = codegen_cache.load_or_build([_caller("outer_p", inner)], name="pre", cache_dir=tmp_path / "second")
    assert again.cache.compiled
    assert not (tmp_path / "second" / codegen_cache.OBJECTS_DIR).exists()
    assert set(json.loads((again.cache.path / "manifest.json").read_text())["objects"]) <= names
    monkeypatch.setenv(codegen_cache.PREBUILT_ENV, "none")
    assert codegen_cache.prebuilt_objects_dir() is None


@pytest.mark.parametrize("line", ["  a0=w[3];", "  for (i=0; i<3; ++i) a0+=a1;", "  a0=casadi_unknown_thing(a1);"])
def test_split_refuses_what_is_not_straight_line(line):
    header = "static int casadi_f0(const casadi_real** arg, casadi_real** res, casadi_int* iw, casadi_real* w, int mem) {"
    body = [header,
            "  casadi_real a0, a1;"] + ["  a1=(a0*a0);"] * 250 + [line, "  return 0;", "}"]
    source = "casadi_real casadi_sq(casadi_real x) { return x*x;}\n" + "\n".join(body) + "\n"
    assert codegen_split.split_source(source) == (source, [])


@pytest.mark.slow
def test_obstacle_count_shares_the_dynamics_and_cost_units():
    from odin_cosim.control.codegen_cache import _generate
    from odin_cosim.control.fast_solver import generate_code
    from odin_cosim.control.ocp import build_tracking_ocp
    from odin_cosim.control.ocp_settings import OCPSettings

    symbols = []
    for slots in (2, 4):
        code = generate_code(build_tracking_ocp(OCPSettings(obstacle_slots=slots)))
        symbols.append({u.symbol for u in codegen_split.split_source(_generate(list(code.functions), "t"))[1]})
    shared, only = symbols[0] & symbols[1], symbols[0] ^ symbols[1]
    # shared: the dynamics core and its hoisted terms, the residual core and its terms, the cost and its gradient
    assert len(shared) >= 6
    assert only  # the stage blocks hold the clearance rows: they differ
