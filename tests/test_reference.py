"""The reference path: spline, arc length, time law, yaw, the published sampler."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.interpolate import CubicSpline

from odin_cosim.control.detour import DETOUR_MAX_AMPLITUDE
from odin_cosim.control.reference import PaperProgress, ReferencePath, centripetal_knots
from odin_cosim.scenario.definition import builtin_names, load_scenario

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
    # the reference point moves at exactly `speed` along its (detoured) path, with no jumps
    inside = (t > 0) & (t < path.end_time)
    p = path.reference_point(s[inside])
    v = np.linalg.norm(np.diff(p, axis=0), axis=1) / np.diff(t[inside])
    np.testing.assert_allclose(v, path.speed, rtol=2e-3)
    assert path.end_time == pytest.approx(path.reference_length / path.speed, rel=1e-12)
    ds = np.diff(s[inside]) / np.diff(t[inside])
    dt = t[1] - t[0]
    assert ds.min() > 0  # (ds/dt exceeds speed where the detour takes the inside of a bend)
    assert np.abs(np.diff(ds)).max() < 2.0 * dt  # |d2s/dt2| < 2 m/s^2: continuous progress speed
    assert path.speed_at(path.end_time + 1) == 0.0 and path.speed_at(1.0) == path.speed


def test_no_obstacles_constant_speed():
    path = ReferencePath([[0, 0, 0], [4, 0, 0], [4, 3, 0]], 0.5)
    assert path.end_time == pytest.approx(path.length / 0.5, rel=1e-9)
    assert path.s_at(2.0) == pytest.approx(1.0, rel=1e-9)
    assert path.speed_at(1.0) == pytest.approx(0.5)
    assert path.path_speed_at(1.0) == pytest.approx(0.5, rel=1e-9)
    assert not path.detour.bumps


def _field(seed: int):
    """A seeded 3-D path with spheres near it (none whose keep-out sphere holds the start or goal)."""
    rng = np.random.default_rng(seed)
    w = np.cumsum(np.vstack([np.zeros(3), rng.uniform([2, -2, -1], [5, 2, 1], size=(3, 3))]), axis=0)
    path = ReferencePath(w, 0.5)
    centers, radii = [], []
    while len(centers) < 4:
        s = rng.uniform(0.2, 0.8) * path.length
        r = rng.uniform(0.25, 0.6)
        c = path.point(s) + rng.uniform(-0.5, 0.5, 3)
        ends = np.linalg.norm(np.array([w[0], w[-1]]) - c, axis=1)
        if np.all(ends > r + 0.2 + 0.3 + 0.5):
            centers.append(c)
            radii.append(r)
    return w, np.array(centers), np.array(radii)


@pytest.mark.parametrize("seed", range(6))
def test_detour_keeps_out_of_every_obstacle_and_costs_little_time(seed):
    w, centers, radii = _field(seed)
    path = ReferencePath(w, 0.5, centers=centers, radii=radii, keep_out=0.3)
    assert path.clearance(np.linspace(0, path.length, 2001)).min() < 0.3  # the path itself passes too close
    assert path.detour.bumps
    assert path.reference_clearance() >= 0.3 - 1e-3
    # the ends stay put: the vehicle is sent to the goal
    np.testing.assert_allclose(path.reference_point(0.0), w[0], atol=1e-12)
    np.testing.assert_allclose(path.reference_point(path.length), w[-1], atol=1e-9)
    # slowed only by the detour's extra length
    assert path.length < path.reference_length <= 1.3 * path.length
    assert path.end_time == pytest.approx(path.reference_length / 0.5)
    # same geometry, same detour
    again = ReferencePath(w, 0.5, centers=centers, radii=radii, keep_out=0.3)
    np.testing.assert_array_equal(again.reference_points(300), path.reference_points(300))


def test_detour_only_where_the_path_is_too_close():
    straight = [[0, 0, 0], [20, 0, 0]]
    far = ReferencePath(straight, 1.0, centers=[[10, 1.5, 0]], radii=[0.5], keep_out=0.3)
    assert not far.detour.bumps and far.end_time == pytest.approx(20.0)
    near = ReferencePath(straight, 1.0, centers=[[10, 0.5, 0]], radii=[0.2], keep_out=0.3)
    assert near.clearance(10.0) == pytest.approx(0.1)
    assert near.reference_clearance() == pytest.approx(0.3, abs=1e-3)
    np.testing.assert_allclose(near.reference_point(10.0), [10, -0.2, 0], atol=1e-3)  # away from the centre
    np.testing.assert_allclose(near.reference_point([2.0, 18.0]), near.point([2.0, 18.0]), atol=1e-12)
    # the path progress slows on the bump only: ds/dt = speed / |dP_d/ds|
    assert near.path_speed_at(1.0) == pytest.approx(1.0)
    t_mid = float(np.interp(9.0, near.s_at(np.linspace(0, near.end_time, 20001)), np.linspace(0, near.end_time, 20001)))
    d = near.detour.derivative(9.0)[0]
    assert near.path_speed_at(t_mid) == pytest.approx(1.0 / np.linalg.norm([1.0, 0, 0] + d), rel=1e-3)
    off = ReferencePath(straight, 1.0, centers=[[10, 0.5, 0]], radii=[0.2], keep_out=0.0)
    assert not off.detour.bumps and off.end_time == pytest.approx(20.0)


@pytest.mark.parametrize("offset", [0.0, 1e-13, -1e-13, 1e-9, -1e-7])
def test_head_on_side_is_chosen_by_geometry_not_round_off(offset):
    straight = [[0, 0, 0], [8, 0, 0]]
    path = ReferencePath(straight, 0.5, centers=[[4, offset, 0]], radii=[0.5], keep_out=0.3)
    (s0, _, amplitude, n), = path.detour.bumps
    assert s0 == pytest.approx(4.0, abs=0.01) and amplitude == pytest.approx(1.0, abs=1e-6)
    np.testing.assert_allclose(n, [0, 1, 0], atol=1e-12)  # the fixed tie rule z x t = +y below 1e-6 m
    assert path.reference_clearance() >= 0.3 - 1e-3
    # with another obstacle on the +y side, the head-on one is passed on -y
    crowded = ReferencePath(straight, 0.5, centers=[[4, offset, 0], [4, 2.2, 0]], radii=[0.5, 0.5], keep_out=0.3)
    assert crowded.reference_point(4.0)[1] < -0.9
    # a real offset decides by itself: the side away from the centre
    beside = ReferencePath(straight, 0.5, centers=[[4, 1e-3, 0]], radii=[0.5], keep_out=0.3)
    assert beside.reference_point(4.0)[1] < -0.9
    vertical = ReferencePath([[0, 0, 0], [0, 0, 8]], 0.5, centers=[[0, 0, 4]], radii=[0.5], keep_out=0.3)
    np.testing.assert_allclose(vertical.detour.bumps[0][3], [0, 1, 0], atol=1e-12)  # t x x on a vertical path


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
    np.testing.assert_allclose(pose[:3], path.reference_point(path.s_at(4.0)))  # on the detour
    assert pose[5] == pytest.approx(path.reference_yaw(path.s_at(4.0)))
    assert np.linalg.norm(pose[:3] - path.point(path.s_at(4.0))) > 0.01  # paper-3d detours near t = 4 s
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
        ({"keep_out": -0.1}, "keep_out=-0.1 must be >= 0"),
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


def test_detour_degenerate_geometry_stays_finite_and_bounded():
    # a "closed" path that doubles back on itself (zero spline speed at the turn): no tangent there
    back = ReferencePath([[0, 0, 0], [-4.631, 0.2, 0], [0, 0, 0]], 0.5, centers=[[-1.407, 0.476, -0.838]],
                         radii=[0.55], keep_out=0.3)
    assert np.all(np.isfinite(back.reference_points(400))) and np.isfinite(back.end_time)
    # a sharp bend inside a cluster of three overlapping spheres: no bump above the cap, however bad the fit
    w = [[0, 0, 0], [-3.58, 1.68, -3.23], [-3.47, -0.92, -0.25]]
    centers = [[-2.67, 2.43, -3.55], [-3.74, 1.5, -3.44], [-3.52, 1.1, -1.93]]
    radii = np.array([0.67, 0.75, 0.73])
    path = ReferencePath(w, 0.5, centers=centers, radii=radii, keep_out=0.3)
    cap = DETOUR_MAX_AMPLITUDE * (radii.max() + 0.2 + 0.3)
    assert all(a <= cap + 1e-9 for _, _, a, _ in path.detour.bumps)
    assert path.reference_length < 3.0 * path.length
