"""The reference path in C (fmus/odin_nmpc/reference.c) against the Python ReferencePath, to rounding.

The controller FMU tracks the reference that ``reference.c`` builds; these
tests build the same reference both ways and compare the poses on fine time
grids (and at the controller's sample and horizon instants), the lengths and
the end time, for the built-in scenarios, special paths and random fields,
and check that bad input gives NULL with a message naming it.
"""

from __future__ import annotations

import ctypes
import dataclasses
import math
import shutil
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from odin_cosim.compiler import run_compiler
from odin_cosim.control.reference import DETOUR_MARGIN, ReferencePath
from odin_cosim.model.parameters import HULL_RADIUS
from odin_cosim.scenario.definition import builtin_names, load_scenario
from odin_cosim.verify import strategies
from odin_cosim.verify.campaign.fields import RandomFieldSettings, random_field

SOURCE = Path(__file__).resolve().parents[1] / "fmus" / "odin_nmpc" / "reference.c"
PPOLY = SOURCE.with_name("ppoly.c")  # the PPoly evaluation and numpy's one-double functions reference.c calls
POSITION_TOL = 1e-9
"""Largest position difference (m) C vs Python; measured at most 7e-12 m (1350 random references)."""
YAW_TOL = 1e-9
"""Largest yaw difference (rad) C vs Python; measured at most 2e-11 rad (1350 random references)."""
LENGTH_TOL = 1e-12
"""Relative difference of the lengths and the end time."""
SAMPLES = 400
"""samples_per_segment of ReferencePath (its default)."""
SAMPLE_TIME = 0.1
"""The controller's sample time (s)."""

_DP = ctypes.POINTER(ctypes.c_double)


@pytest.fixture(scope="module")
def clib(tmp_path_factory):
    """reference.c compiled as a shared library (through odin_cosim.compiler) and loaded."""
    out = tmp_path_factory.mktemp("reference_c") / "libodin_reference.so"
    run_compiler(["-O2", "-std=c99", "-Wall", "-Wextra", "-fPIC", "-shared", "-o", str(out), str(SOURCE), str(PPOLY), "-lm"],
                 what="compiling reference.c")
    lib = ctypes.CDLL(str(out))
    lib.odin_reference_create.restype = ctypes.c_void_p
    lib.odin_reference_create.argtypes = [_DP, ctypes.c_int, ctypes.c_double, _DP, _DP, ctypes.c_int,
                                          ctypes.c_double, ctypes.c_double, ctypes.c_int, ctypes.c_char_p,
                                          ctypes.c_size_t]
    lib.odin_reference_free.restype = None
    lib.odin_reference_free.argtypes = [ctypes.c_void_p]
    lib.odin_reference_pose.restype = None
    lib.odin_reference_pose.argtypes = [ctypes.c_void_p, ctypes.c_double, _DP]
    for name in ("end_time", "length", "detoured_length"):
        fn = getattr(lib, f"odin_reference_{name}")
        fn.restype = ctypes.c_double
        fn.argtypes = [ctypes.c_void_p]
    return lib


def _array(values, shape) -> np.ndarray | None:
    return None if values is None else np.ascontiguousarray(np.asarray(values, dtype=float).reshape(shape))


def _pointer(a: np.ndarray | None):
    return None if a is None else a.ctypes.data_as(_DP)


def create(lib, waypoints, speed, centers=None, radii=None, *, n_waypoints=None, n_obstacles=None, keep_out=0.3,
           hull_radius=HULL_RADIUS, samples=SAMPLES, error_size=512):
    """odin_reference_create: (handle or None, error message)."""
    w = _array(waypoints, (-1, 3))
    c = _array(centers, (-1, 3))
    r = _array(radii, (-1,))
    n_w = len(w) if n_waypoints is None else n_waypoints
    n_o = (0 if r is None else len(r)) if n_obstacles is None else n_obstacles
    error = ctypes.create_string_buffer(max(error_size, 1))
    handle = lib.odin_reference_create(_pointer(w), n_w, speed, _pointer(c), _pointer(r), n_o, keep_out, hull_radius,
                                       samples, error, error_size)
    return handle, error.value.decode()


def create_like(lib, ref: ReferencePath):
    """The C reference with the inputs of a Python one."""
    handle, error = create(lib, ref.waypoints, ref.speed, ref.centers, ref.radii, keep_out=ref.keep_out,
                           hull_radius=ref.hull_radius)
    assert handle, error
    return handle


def poses(lib, handle, times) -> np.ndarray:
    out = np.zeros((len(times), 6))
    pose = np.zeros(6)
    for i, t in enumerate(times):
        lib.odin_reference_pose(handle, float(t), _pointer(pose))
        out[i] = pose
    return out


def time_grid(end_time: float, *, n_fine: int = 2001, horizon: int = 0) -> np.ndarray:
    """-1 s .. end + 5 s finely, the sample instants k * 0.1 and (``horizon``) each one's horizon instants."""
    k = np.arange(int(math.ceil((end_time + 5.0) / SAMPLE_TIME)) + 1)
    parts = [np.linspace(-1.0, end_time + 5.0, n_fine), k * SAMPLE_TIME, [0.0, end_time, -np.inf, np.inf]]
    if horizon:
        # ReferencePath.horizon(t, Ts, n) = pose_at(t + Ts * arange(n)), as the controller asks it
        parts += [t + SAMPLE_TIME * np.arange(horizon) for t in k[::7] * SAMPLE_TIME]
    return np.concatenate(parts)


def half_turns(ref: ReferencePath) -> np.ndarray:
    """Grid intervals (rows [s_i, s_i+1]) where the detoured tangent's horizontal part reverses: yaw steps by pi.

    There numpy.unwrap adds 2 pi or not by the last bit of the two atan2
    values (exactly pi is left alone), in Python as in C: past the interval the
    two yaws may differ by 2 pi, inside it by up to pi (the half turn
    interpolated the other way round).
    """
    steps = np.abs(np.diff(ref._ref_yaw_grid))
    i = np.flatnonzero(np.abs(steps - np.pi) < 1e-6)
    return np.column_stack([ref._s_grid[i], ref._s_grid[i + 1]])


def assert_matches(lib, ref: ReferencePath, handle, times) -> tuple[float, float]:
    """C poses == Python poses to the tolerances; returns the largest (position, yaw) differences.

    Where the yaw makes a half turn (:func:`half_turns`) yaws are compared
    modulo 2 pi, and not inside the half turn's grid interval.
    """
    assert lib.odin_reference_length(handle) == pytest.approx(ref.length, rel=LENGTH_TOL, abs=0)
    assert lib.odin_reference_detoured_length(handle) == pytest.approx(ref.reference_length, rel=LENGTH_TOL, abs=0)
    assert lib.odin_reference_end_time(handle) == pytest.approx(ref.end_time, rel=LENGTH_TOL, abs=0)
    expected = ref.pose_at(times)
    got = poses(lib, handle, times)
    assert np.all(got[:, 3:5] == 0.0)
    d_pos = float(np.max(np.abs(got[:, :3] - expected[:, :3])))
    yaw_error = got[:, 5] - expected[:, 5]
    turns = half_turns(ref)
    if turns.size:
        yaw_error = np.remainder(yaw_error + np.pi, 2.0 * np.pi) - np.pi
        s = ref.s_at(times)
        inside = np.any((s[:, None] > turns[None, :, 0]) & (s[:, None] < turns[None, :, 1]), axis=1)
        yaw_error = yaw_error[~inside]
    d_yaw = float(np.max(np.abs(yaw_error)))
    assert d_pos <= POSITION_TOL, f"position differs by {d_pos:.3g} m"
    assert d_yaw <= YAW_TOL, f"yaw differs by {d_yaw:.3g} rad"
    return d_pos, d_yaw


def c_inputs_for_controller(scenario, settings_):
    """reference.h's rule (ReferencePath.for_controller) applied on its own: (centers, radii, keep_out, hull)."""
    keep_out = settings_.d_safe + DETOUR_MARGIN
    if settings_.mode == "paper":
        hull, avoids = HULL_RADIUS, True
    else:
        hull = settings_.keep_clear_radius_for(scenario.model_parameters_resolved())
        avoids = bool(settings_.apf) or bool(settings_.obstacle_constraints)
    obstacles = scenario.obstacles if avoids else ()
    return [o.center for o in obstacles], [o.radius for o in obstacles], keep_out, hull


# ---------------------------------------------------------------------------------------------- scenarios

CONTROLLERS = {
    "nmpc": {},
    "paper": {"mode": "paper"},
    "nmpc-no-avoidance": {"apf": False, "obstacle_constraints": False},
}


@pytest.mark.parametrize("controller", list(CONTROLLERS))
@pytest.mark.parametrize("name", builtin_names())
def test_builtin_scenarios_match_python(clib, name, controller):
    scenario = load_scenario(name)
    cfg = dataclasses.replace(scenario.controller, **CONTROLLERS[controller])
    ref = ReferencePath.for_controller(scenario.path, scenario.obstacles, cfg, scenario.model_parameters_resolved())
    centers, radii, keep_out, hull = c_inputs_for_controller(scenario, cfg)
    assert (keep_out, hull, len(radii)) == (ref.keep_out, ref.hull_radius, len(ref.radii))
    if controller != "nmpc-no-avoidance":
        assert ref.detour.bumps, "the built-in scenarios detour around their obstacles"
    handle, error = create(clib, scenario.path.waypoints, scenario.path.speed, centers, radii, keep_out=keep_out,
                           hull_radius=hull)
    assert handle, error
    try:
        assert_matches(clib, ref, handle, time_grid(ref.end_time, n_fine=4001, horizon=cfg.horizon + 1))
    finally:
        clib.odin_reference_free(handle)


# ---------------------------------------------------------------------------------------------- special paths

SPECIAL = {
    "no obstacles": dict(waypoints=[[0, 0, 0], [4, 1, 0], [6, 5, 1], [2, 8, -1]]),
    "two waypoints": dict(waypoints=[[0, 0, 0], [5, 1, -1]]),
    "two waypoints, head-on obstacle": dict(waypoints=[[0, 0, 0], [6, 0, 0]], centers=[[3, 0, 0]], radii=[0.5]),
    "vertical, head-on obstacle": dict(waypoints=[[0, 0, 0], [0, 0, 6]], centers=[[0, 0, 3]], radii=[0.5]),
    "vertical then level": dict(waypoints=[[0, 0, 0], [0, 0, 6], [3, 0, 6]], centers=[[0, 0, 3], [0.1, 0.2, 4.5]],
                                radii=[0.5, 0.4]),
    "doubles back": dict(waypoints=[[0, 0, 0], [4, 0, 0], [1, 0, 0]], centers=[[3, 0.3, 0]], radii=[0.4]),
    "doubles back, then on": dict(waypoints=[[0, 0, 0], [4, 0, 0], [1, 0, 0], [1, 3, 0]], centers=[[2, 0, 0]],
                                  radii=[0.4]),
    "there and back (cusps, periodic of 3)": dict(waypoints=[[0, 0, 0], [4, 0, 0], [0, 0, 0]], centers=[[2, 0.2, 0]],
                                                  radii=[0.4]),
    "closed loop of 4": dict(waypoints=[[0, 0, 0], [4, 0, 0], [4, 4, 0], [0, 0, 0]], centers=[[4, 2, 0]], radii=[0.5]),
    "closed loop of 6": dict(waypoints=[[0, 0, 0], [4, 0, 0], [4, 4, 1], [0, 4, 1], [-1, 2, 0], [0, 0, 0]],
                             centers=[[4, 2, 0.5], [2, 4, 1]], radii=[0.5, 0.3]),
    "head-on cluster": dict(waypoints=[[0, 0, 0], [10, 0, 0]], centers=[[4, 0, 0], [5.2, 0, 0], [6, 0.8, 0]],
                            radii=[0.5, 0.5, 0.4]),
    "goal inside an obstacle": dict(waypoints=[[0, 0, 0], [5, 0, 0]], centers=[[5.2, 0, 0]], radii=[0.5]),
    "sharp bend in a keep-out sphere": dict(waypoints=[[0, 0, 0], [5, 0, 0], [0, 0.5, 0]], centers=[[4.5, 0.25, 0]],
                                            radii=[0.5]),
    "keep_out 0 (no detour)": dict(waypoints=[[0, 0, 0], [5, 0, 0], [5, 5, 0]], centers=[[2.5, 0, 0]], radii=[0.5],
                                   keep_out=0.0),
    "hull radius 0": dict(waypoints=[[0, 0, 0], [5, 0, 0], [5, 5, 0]], centers=[[2.5, 0, 0]], radii=[0.5],
                          hull_radius=0.0),
    "4 samples per segment": dict(waypoints=[[0, 0, 0], [5, 0, 0], [5, 5, 0]], centers=[[2.5, 0, 0]], radii=[0.5],
                                  samples_per_segment=4),
    "steep leg, detour in its vertical plane (yaw half-turns)": dict(
        waypoints=[[0, 0, 0], [0.5, 0, 6]], centers=[[0.25 + 0.1 * 6 / 37**0.5, 0, 3 - 0.1 * 0.5 / 37**0.5]],
        radii=[0.5], keep_out=0.8),
    "a centimetre long": dict(waypoints=[[0, 0, 0], [0.01, 0, 0]], centers=[[0.005, 0, 0]], radii=[0.001]),
}


@pytest.mark.parametrize("case", list(SPECIAL))
def test_special_paths_match_python(clib, case):
    kw = dict(SPECIAL[case])
    samples = kw.pop("samples_per_segment", SAMPLES)
    ref = ReferencePath(kw.pop("waypoints"), 0.4, samples_per_segment=samples, **kw)
    handle, error = create(clib, ref.waypoints, ref.speed, ref.centers, ref.radii, keep_out=ref.keep_out,
                           hull_radius=ref.hull_radius, samples=samples)
    assert handle, error
    try:
        assert_matches(clib, ref, handle, time_grid(ref.end_time, horizon=21))
        # NaN in, NaN out (like pose_at), the attitude entries 0
        pose = poses(clib, handle, [math.nan])[0]
        np.testing.assert_array_equal(pose, ref.pose_at(math.nan))
    finally:
        clib.odin_reference_free(handle)


# ---------------------------------------------------------------------------------------------- random fields

CROWDED = strategies.FieldSettings(max_waypoints=5, min_leg_m=2.0, max_obstacles=12, min_radius_m=0.2,
                                   max_radius_m=0.8, passage_m=0.2)
"""Fields of the verification's generator, crowded so that keep-out spheres overlap and clusters merge."""


@settings(max_examples=20, derandomize=True, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_random_fields_match_python(clib, data):
    waypoints = data.draw(strategies.waypoint_paths(CROWDED, from_origin=False), label="waypoints")
    field = data.draw(strategies.obstacle_fields(waypoints, CROWDED), label="obstacles")
    speed = data.draw(st.sampled_from([0.3, 0.4, 0.5]), label="speed")
    centers = [c for c, _ in field]
    radii = [r for _, r in field]
    for hull, keep_out in ((0.408, 0.3), (HULL_RADIUS, 0.3), (0.408, 0.8)):
        ref = ReferencePath(waypoints, speed, centers=centers, radii=radii, keep_out=keep_out, hull_radius=hull)
        handle = create_like(clib, ref)
        try:
            assert_matches(clib, ref, handle, time_grid(ref.end_time, n_fine=501))
        finally:
            clib.odin_reference_free(handle)


def _crowded_field(index: int, n: int = 20):
    cfg = RandomFieldSettings(min_obstacles=n, max_obstacles=n, passage_m=0.1, min_waypoints=4, max_waypoints=5)
    table = random_field(11, index, cfg)
    centers = [o["center"] for o in table["obstacles"]]
    radii = [o["radius"] for o in table["obstacles"]]
    return np.array(table["path"]["waypoints"]), table["path"]["speed"], centers, radii


@pytest.mark.parametrize("index", range(4))
def test_campaign_fields_of_20_obstacles_match_python(clib, index):
    waypoints, speed, centers, radii = _crowded_field(index)
    ref = ReferencePath(waypoints, speed, centers=centers, radii=radii, keep_out=0.3, hull_radius=0.408)
    sides = {tuple(b[3]) for b in ref.detour.bumps}
    assert len(ref.detour.bumps) > len(sides), "some obstacles are passed together, on one side (a cluster)"
    handle = create_like(clib, ref)
    try:
        assert_matches(clib, ref, handle, time_grid(ref.end_time, horizon=21))
    finally:
        clib.odin_reference_free(handle)


def test_a_half_turn_of_the_yaw_matches_modulo_2_pi(clib):
    """A campaign field whose detour reverses the tangent's horizontal part (here Python and C unwrap it apart)."""
    cfg = RandomFieldSettings(min_obstacles=5, max_obstacles=20, passage_m=0.1, max_waypoints=5)
    table = random_field(7, 84, cfg)
    ref = ReferencePath(table["path"]["waypoints"], table["path"]["speed"],
                        centers=[o["center"] for o in table["obstacles"]],
                        radii=[o["radius"] for o in table["obstacles"]], keep_out=0.8, hull_radius=0.408)
    assert half_turns(ref).size
    handle = create_like(clib, ref)
    try:
        assert_matches(clib, ref, handle, time_grid(ref.end_time, n_fine=4001, horizon=21))
    finally:
        clib.odin_reference_free(handle)


def test_creation_times(clib):
    """The C and Python creation times of paper-3d and of a 20-obstacle field (printed, not asserted)."""
    scenario = load_scenario("paper-3d")
    inputs = c_inputs_for_controller(scenario, scenario.controller)
    cases = {"paper-3d": (scenario.path.waypoints, scenario.path.speed, *inputs)}
    waypoints, speed, centers, radii = _crowded_field(0)
    cases["20-obstacle field"] = (waypoints, speed, centers, radii, 0.3, 0.408)
    for name, (w, v, c, r, keep_out, hull) in cases.items():
        c_times, py_times = [], []
        for _ in range(5):
            t0 = time.perf_counter()
            handle, error = create(clib, w, v, c, r, keep_out=keep_out, hull_radius=hull)
            c_times.append(time.perf_counter() - t0)
            assert handle, error
            clib.odin_reference_free(handle)
            t0 = time.perf_counter()
            ReferencePath(w, v, centers=c, radii=r, keep_out=keep_out, hull_radius=hull)
            py_times.append(time.perf_counter() - t0)
        print(f"{name}: C {1e3 * min(c_times):.2f} ms, Python {1e3 * min(py_times):.2f} ms")


# ---------------------------------------------------------------------------------------------- bad input

GOOD = dict(waypoints=[[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 2.0, 0.0]], speed=0.5, centers=[[0.5, 0.0, 0.0]],
            radii=[0.3])
BAD = {  # change of GOOD, C's message, whether it is word for word Python's
    "one waypoint": (dict(waypoints=[[0.0, 0.0, 0.0]]), "waypoints of shape (1, 3) must have shape (m, 3) with m >= 2",
                     True),
    "NaN waypoint": (dict(waypoints=[[0.0, 0.0, 0.0], [1.0, math.nan, 0.0]]),
                     "waypoints[1]=[1.0, nan, 0.0] must be finite", False),
    "repeated waypoint": (dict(waypoints=[[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 0.0, 0.0]]),
                          "waypoints[2]=[1.0, 0.0, 0.0] equals waypoints[1]", True),
    "speed 0": (dict(speed=0.0), "speed=0.0 must be > 0", True),
    "speed inf": (dict(speed=math.inf), "speed=inf must be finite", True),
    "negative keep_out": (dict(keep_out=-0.1), "keep_out=-0.1 must be >= 0", True),
    "NaN keep_out": (dict(keep_out=math.nan), "keep_out=nan must be finite", True),
    "negative hull_radius": (dict(hull_radius=-1.0), "hull_radius=-1.0 must be >= 0", True),
    "3 samples per segment": (dict(samples=3), "samples_per_segment=3 must be >= 4", True),
    "radius 0": (dict(radii=[0.0]), "obstacles: radii[0]=0.0 must be finite and > 0", False),
    "NaN centre": (dict(centers=[[0.5, math.nan, 0.0]]), "obstacles: centers[0]=[0.5, nan, 0.0] must be finite", False),
}


@pytest.mark.parametrize("case", list(BAD))
def test_bad_input_gives_null_and_names_it(clib, case):
    change, message, same_as_python = BAD[case]
    kw = {**GOOD, **change}
    waypoints, speed, centers, radii = kw.pop("waypoints"), kw.pop("speed"), kw.pop("centers"), kw.pop("radii")
    handle, error = create(clib, waypoints, speed, centers, radii, **kw)
    assert not handle
    assert error == message
    # the Python constructor refuses the same input (the same check first)
    with pytest.raises(ValueError) as refused:
        ReferencePath(waypoints, speed, centers=centers, radii=radii, keep_out=kw.get("keep_out", 0.3),
                      hull_radius=kw.get("hull_radius", HULL_RADIUS), samples_per_segment=kw.get("samples", SAMPLES))
    if same_as_python:
        assert str(refused.value) == error


def test_checks_of_the_c_interface(clib):
    good = (GOOD["waypoints"], GOOD["speed"], GOOD["centers"], GOOD["radii"])
    handle, error = create(clib, None, 0.5, n_waypoints=3)
    assert not handle and "waypoints" in error
    handle, error = create(clib, *good, n_obstacles=-1)
    assert not handle and error == "n_obstacles=-1 must be >= 0"
    handle, error = create(clib, GOOD["waypoints"], 0.5, None, GOOD["radii"], n_obstacles=1)
    assert not handle and error == "obstacles: centers is NULL but n_obstacles=1"
    handle, error = create(clib, *good, samples=2**30)
    assert not handle and "samples_per_segment=1073741824 is too large" in error
    # a short buffer gets the start of the message, terminated; no buffer at all is fine
    handle, error = create(clib, *good, keep_out=-1.0, error_size=9)
    assert not handle and error == "keep_out"
    w = _array(GOOD["waypoints"], (-1, 3))
    assert not clib.odin_reference_create(_pointer(w), 3, -1.0, None, None, 0, 0.3, 0.2, 400, None, 0)
    clib.odin_reference_free(None)


@pytest.mark.skipif(shutil.which("nm") is None, reason="needs nm")
@pytest.mark.parametrize("name", ["reference.c", "ppoly.c", "planning.c", "actuation.c", "observer.c"])
def test_no_global_state(tmp_path, name):
    """The object file has no writable data (no globals, no static locals but constants): the controller FMU's
    instances, and the Python controllers that call the same C, share nothing."""
    obj = tmp_path / "unit.o"
    run_compiler(["-O2", "-std=c99", "-c", "-o", str(obj), str(SOURCE.with_name(name))], what=f"compiling {name}")
    symbols = subprocess.run(["nm", str(obj)], capture_output=True, text=True, check=True).stdout.splitlines()
    writable = [line for line in symbols if line.split()[-2:-1] and line.split()[-2] in "bBdDcCgGsS"]
    assert not writable, writable
