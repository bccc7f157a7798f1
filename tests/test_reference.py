"""The reference path: spline, arc length, time law, yaw, the published sampler."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.interpolate import CubicSpline

from odin_cosim.control.reference import PaperProgress, ReferencePath, centripetal_knots, smoothstep
from odin_cosim.cosim.scenario import builtin_names, load_scenario

BUILTINS = {name: load_scenario(name) for name in builtin_names()}
PATHS = {name: ReferencePath.from_scenario(s) for name, s in BUILTINS.items()}
RNG_WAYPOINTS = np.random.default_rng(7).uniform(-5, 5, size=(6, 3))


def _all_paths():
    return list(PATHS.values()) + [ReferencePath(RNG_WAYPOINTS, 0.8), ReferencePath([[0, 0, 0], [3, 1, -2]])]


@pytest.mark.parametrize("path", _all_paths(), ids=lambda p: repr(p))
def test_passes_through_every_waypoint(path):
    for w, sw in zip(path.waypoints, path.waypoint_s):
        s = path.closest_s(w)
        assert np.linalg.norm(path.point(s) - w) < 1e-6
        assert s == pytest.approx(sw, abs=1e-6)
    assert path.waypoint_s[0] == 0.0 and path.waypoint_s[-1] == pytest.approx(path.length)


def test_centripetal_knots_and_natural_ends_match_cscvn():
    w = BUILTINS["paper-3d"].path.waypoints
    knots = centripetal_knots(w)
    chords = np.linalg.norm(np.diff(np.asarray(w, float), axis=0), axis=1)
    np.testing.assert_allclose(np.diff(knots), np.sqrt(chords))
    ref = CubicSpline(knots, np.asarray(w, float), bc_type="natural")
    path = PATHS["paper-3d"]
    t = np.linspace(0, knots[-1], 57)
    s = np.array([path.closest_s(p) for p in ref(t)])
    np.testing.assert_allclose(path.point(s), ref(t), atol=1e-9)
    # natural: zero curvature vector (second derivative) at both ends
    np.testing.assert_allclose(ref(knots[[0, -1]], 2), 0, atol=1e-12)


def test_closed_path_is_periodic():
    square = [[0, 0, 0], [2, 0, 0], [2, 2, 0], [0, 2, 0], [0, 0, 0]]
    path = ReferencePath(square)
    np.testing.assert_allclose(path.tangent(0.0), path.tangent(path.length), atol=1e-9)
    np.testing.assert_allclose(path.point(path.length), [0, 0, 0], atol=1e-12)


@pytest.mark.parametrize("path", _all_paths(), ids=lambda p: repr(p))
def test_arc_length_parametrization(path):
    ds = 1e-3
    s = np.linspace(0, path.length - ds, 3001)
    chord = np.linalg.norm(path.point(s + ds) - path.point(s), axis=1)
    np.testing.assert_allclose(chord, ds, rtol=1e-5)  # chord = arc (1 - kappa^2 ds^2 / 24)
    np.testing.assert_allclose(np.linalg.norm(path.tangent(s), axis=1), 1.0, atol=1e-12)
    fd = (path.point(s + 1e-6) - path.point(s)) / 1e-6
    np.testing.assert_allclose(fd, path.tangent(s), atol=1e-4)
    chord_sum = np.linalg.norm(np.diff(path.points(20001), axis=0), axis=1).sum()
    assert chord_sum == pytest.approx(path.length, rel=1e-6)


def test_points_and_clamping():
    path = PATHS["paper-xy"]
    pts = path.points(50)
    assert pts.shape == (50, 3)
    np.testing.assert_allclose(pts[0], path.waypoints[0], atol=1e-12)
    np.testing.assert_allclose(pts[-1], path.waypoints[-1], atol=1e-9)
    np.testing.assert_allclose(path.point(-3.0), path.point(0.0))
    np.testing.assert_allclose(path.point(path.length + 5), path.point(path.length))


@pytest.mark.parametrize("name", sorted(PATHS))
def test_time_law_monotone_reaches_end(name):
    path = PATHS[name]
    t = np.linspace(-1.0, path.end_time + 5.0, 40001)
    s = path.s_at(t)
    assert np.all(np.diff(s) >= 0)
    assert path.s_at(0.0) == 0.0 and path.s_at(-2.0) == 0.0
    assert path.s_at(path.end_time) == pytest.approx(path.length, abs=1e-9)
    assert path.s_at(path.end_time + 100.0) == path.length
    # the speed is between slow_factor * speed and speed, and has no jumps
    inside = (t > 0) & (t < path.end_time)
    v = np.diff(s[inside]) / np.diff(t[inside])
    assert v.min() >= path.slow_factor * path.speed * (1 - 1e-6)
    assert v.max() <= path.speed * (1 + 1e-6)
    dt = t[1] - t[0]
    assert np.abs(np.diff(v)).max() < 2.0 * dt  # |acceleration| < 2 m/s^2: continuous speed
    assert path.speed_at(path.end_time + 1) == 0.0


def test_no_obstacles_constant_speed():
    path = ReferencePath([[0, 0, 0], [4, 0, 0], [4, 3, 0]], 0.5)
    assert path.end_time == pytest.approx(path.length / 0.5, rel=1e-9)
    assert path.s_at(2.0) == pytest.approx(1.0, rel=1e-9)
    assert path.speed_at(1.0) == pytest.approx(0.5)


def test_slows_near_obstacles():
    straight = [[0, 0, 0], [20, 0, 0]]
    free = ReferencePath(straight, 1.0)
    # obstacle 0.5 m beside the line at x = 10: hull clearance 0.5 - 0.2 - 0.2 = 0.1 m
    near = ReferencePath(straight, 1.0, centers=[[10, 0.5, 0]], radii=[0.2], slow_factor=0.5)
    assert near.end_time > free.end_time
    s_mid = 10.0
    assert near.clearance(s_mid) == pytest.approx(0.1)
    assert near.slow_factor_at(s_mid) == pytest.approx(0.5)
    assert near.slow_factor_at(0.5) == pytest.approx(1.0)  # far: clearance > slow_distance + blend
    times = np.linspace(0, near.end_time, 20001)
    t_mid = float(np.interp(s_mid, near.s_at(times), times))
    assert near.speed_at(t_mid) == pytest.approx(0.5, rel=1e-6)
    assert near.speed_at(0.2) == pytest.approx(1.0, rel=1e-6)
    # between the slow zone and full speed the factor rises smoothly
    c = np.linspace(-1, 3, 401)
    f = near.slow_factor + (1 - near.slow_factor) * smoothstep((c - near.slow_distance) / near.slow_blend)
    assert np.all(np.diff(f) >= 0) and np.abs(np.diff(f)).max() < 0.02


@pytest.mark.parametrize("name", sorted(PATHS))
def test_yaw_continuous(name):
    path = PATHS[name]
    s = np.linspace(0, path.length, 20001)
    yaw = path.yaw(s)
    assert np.abs(np.diff(yaw)).max() < 0.01
    tan = path.tangent(s)
    horizontal = np.hypot(tan[:, 0], tan[:, 1]) > 1e-6
    np.testing.assert_allclose(
        np.angle(np.exp(1j * (yaw[horizontal] - np.arctan2(tan[horizontal, 1], tan[horizontal, 0])))), 0, atol=1e-3
    )


def test_yaw_vertical_and_unwrapped():
    climb = PATHS["paper-climb"]
    assert np.all(climb.yaw(np.linspace(0, climb.length, 101)) == 0.0)
    # a helix turning 1.5 times: yaw grows past pi without wrapping
    a = np.linspace(0, 3 * np.pi, 13)
    helix = ReferencePath(np.c_[3 * np.cos(a), 3 * np.sin(a), 0.5 * a])
    yaw = helix.yaw(np.linspace(0, helix.length, 5001))
    assert np.abs(np.diff(yaw)).max() < 0.01
    assert yaw[-1] - yaw[0] > 2.5 * np.pi
    # a vertical tangent keeps the previous yaw, 0 before any horizontal motion
    from odin_cosim.control.reference import _yaw_from_tangents

    tx = np.array([0.0, 0.0, 1.0, 0.0, 0.0, 0.0, -1.0, 0.0, -1.0])
    ty = np.array([0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, -1e-3, -1e-12])
    np.testing.assert_allclose(
        _yaw_from_tangents(tx, ty, unwrap=True),
        [0, 0, 0, np.pi / 2, np.pi / 2, np.pi / 2, np.pi, 3 * np.pi / 2, np.pi],
        atol=1e-9,
    )


def test_pose_and_horizon():
    path = PATHS["paper-3d"]
    pose = path.pose_at(4.0)
    assert pose.shape == (6,) and pose[3] == 0 and pose[4] == 0
    np.testing.assert_allclose(pose[:3], path.point(path.s_at(4.0)))
    assert pose[5] == pytest.approx(path.yaw(path.s_at(4.0)))
    h = path.horizon(4.0, 0.1, 15)
    assert h.shape == (15, 6)
    np.testing.assert_allclose(h[0], pose)
    np.testing.assert_allclose(h[7], path.pose_at(4.7))
    assert np.all(h[:, 3:5] == 0)
    assert path.pose_at(np.array([1.0, 2.0])).shape == (2, 6)
    end = path.horizon(path.end_time + 1, 0.1, 3)
    np.testing.assert_allclose(end[:, :3], np.tile(path.waypoints[-1], (3, 1)), atol=1e-9)


@settings(max_examples=50, deadline=None)
@given(st.floats(-5, 100), st.floats(0.01, 0.5), st.integers(1, 30))
def test_horizon_matches_pose_at(t0, dt, n):
    path = PATHS["paper-xy"]
    h = path.horizon(t0, dt, n)
    assert h.shape == (n, 6)
    np.testing.assert_allclose(h, np.array([path.pose_at(t0 + k * dt) for k in range(n)]), atol=1e-12)


@pytest.mark.parametrize(
    ("kwargs", "words"),
    [
        ({"waypoints": [[0, 0, 0]]}, "shape"),
        ({"waypoints": [[0, 0, 0], [1, 1, 1], [1, 1, 1]]}, "waypoints[2]=[1.0, 1.0, 1.0] equals waypoints[1]"),
        ({"waypoints": [[0, 0, 0], [1, 1]]}, "shape"),
        ({"speed": -0.3}, "speed=-0.3 must be > 0"),
        ({"slow_factor": 0.0}, "slow_factor=0.0 must be > 0"),
        ({"slow_factor": 1.5}, "slow_factor=1.5 must be <= 1"),
        ({"slow_blend": 0.0}, "slow_blend=0.0 must be > 0"),
        ({"slow_distance": -1.0}, "slow_distance=-1.0 must be >= 0"),
    ],
)
def test_invalid_arguments(kwargs, words):
    args = {"waypoints": [[0, 0, 0], [1, 0, 0]], **kwargs}
    with pytest.raises(ValueError) as info:
        ReferencePath(**args)
    assert words in str(info.value)


# ---------------------------------------------------------------- published sampler
def test_paper_samples():
    path = PATHS["paper-3d"]
    samples = path.paper_samples()
    assert samples.shape == (10000, 3)
    np.testing.assert_allclose(samples[0], [0, 0, 0], atol=1e-12)
    np.testing.assert_allclose(samples[-1], [10, 12, 12], atol=1e-9)
    np.testing.assert_allclose(np.diff(samples[:, 2]), 12 / 9999)  # z linear over the samples
    yaw = path.paper_yaw()
    assert yaw.shape == (10000,) and np.all(np.abs(yaw) <= np.pi)
    assert np.abs(np.diff(yaw)).max() < 0.01
    np.testing.assert_allclose(PATHS["paper-xy"].paper_samples()[:, :2], samples[:, :2])
    assert np.all(PATHS["paper-xy"].paper_samples()[:, 2] == 0)
    climb = PATHS["paper-climb"].paper_samples(100)
    assert np.all(climb[:, :2] == 0) and climb[-1, 2] == 12
    assert np.all(PATHS["paper-climb"].paper_yaw(100) == 0)
    spline = path.paper_samples(50, heights="spline")
    np.testing.assert_allclose(spline[[0, -1]], [[0, 0, 0], [10, 12, 12]], atol=1e-9)


def test_paper_samples_corner_at_repeated_points():
    # x, y repeat at the second waypoint (a vertical leg): cscvn makes a corner there
    path = ReferencePath([[0, 0, 0], [1, 0, 0], [1, 0, 2], [2, 1, 3]])
    samples = path.paper_samples(1001)
    assert np.all(np.isfinite(samples))
    np.testing.assert_allclose(samples[-1], [2, 1, 3], atol=1e-9)
    d = np.linalg.norm(samples[:, :2] - [1, 0], axis=1)
    assert d.min() < 2e-3


def test_paper_progress_steps():
    samples = np.c_[np.arange(1000.0), np.zeros(1000), np.zeros(1000)]
    yaw = np.zeros(1000)
    prog = PaperProgress(samples, yaw, centers=[[500.0, 3.0, 0.0]], radii=[0.5])
    far = np.array([0.0, 0.0, 0.0])
    near = np.array([499.0, 1.0, 0.0])  # 2.24 m from the centre < 2 + 0.5
    ref = prog.update(far)
    assert prog.index == 40 and ref[0] == 40.0 and ref.shape == (6,)
    prog.update(near)
    assert prog.index == 60
    prog.update(far)
    assert prog.index == 100
    h = prog.horizon(15)
    assert h.shape == (15, 6) and np.all(h == h[0]) and h[0, 0] == 100.0
    edge = np.array([500.0, 3.0 - 2.5, 0.0])  # exactly 2 m + r: not within
    prog.update(edge)
    assert prog.index == 140
    for _ in range(100):
        prog.update(far)
    assert prog.done and prog.index == 999
    prog.reset()
    assert prog.index == 0 and not prog.done
    assert not PaperProgress(samples, yaw).is_near(near)  # no obstacles: always 40


def test_paper_progress_published_timing():
    """Following its own reference, the 3D run reaches the path end at about 41 s (published: ~42 s)."""
    path = PATHS["paper-3d"]
    prog = PaperProgress.from_path(path)
    steps = 0
    while not prog.done:
        prog.update(prog.reference()[:3])
        steps += 1
    assert 38.0 < steps * 0.1 < 45.0
