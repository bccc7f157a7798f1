"""The reference path: a centripetal cubic spline through the waypoints, by arc length.

Spline
------
Like MATLAB ``cscvn`` (which the published simulation used), the curve is a
parametric cubic spline with Lee's centripetal knots
``t_{i+1} - t_i = |P_{i+1} - P_i|^(1/2)`` and **natural** ("variational",
zero second derivative) end conditions; ``cscvn`` switches to **periodic** end
conditions when the first and last point coincide, and so does
:class:`ReferencePath`.  (``cscvn`` also makes corners at repeated points; a
scenario never has consecutive equal waypoints, but the published sampler
:meth:`ReferencePath.paper_samples` handles them like ``cscvn``.)

Parametrizations
----------------
:class:`ReferencePath` re-parametrizes the spline by arc length ``s`` (m):
the length of each of ``samples_per_segment`` sub-intervals of every spline
piece is integrated with 5-point Gauss-Legendre, and ``t(s)`` / ``s(t)`` are
cubic Hermite interpolants with the exact derivatives ``1/|P'|`` and ``|P'|``
at the nodes, so ``|dP/ds| = 1`` to about 1e-9.

Detour and time law
-------------------
Where the path passes within ``keep_out`` (a hull clearance) of an obstacle,
the reference handed to the controller leaves the path on a smooth bump that
clears the obstacle by ``keep_out`` (:class:`~odin_cosim.control.detour.Detour`):
the side is the one the path already passes on, and for an obstacle centred on
the path (a head-on obstacle, lateral offset below 1e-6 m) the side with more
room to the other obstacles, ties broken by a fixed rule: the side never
depends on round-off.  The time law runs along that detoured reference at
exactly ``speed`` m/s, so the reference is slowed along the path only by the
extra length of the detour (``ds/dt = speed / |dP_d/ds|``), and the time to the
goal is ``detour length / speed``.

The published sampler (``paper`` mode) instead samples the spline through the
waypoints' (x, y) at 10,000 parameter values and lets z grow linearly over the
samples; :class:`PaperProgress` advances along those samples as the published
code does.
"""

from __future__ import annotations

import functools
import math

import numpy as np
from scipy.interpolate import CubicHermiteSpline, CubicSpline

try:  # the routine PPoly.__call__ ends in, called without its per-call checks (the hot path of horizon)
    from scipy.interpolate._ppoly import evaluate as _ppoly_evaluate
except ImportError:  # pragma: no cover - a SciPy that moved it: the public call, same numbers
    _ppoly_evaluate = None

from odin_cosim.control.detour import Detour
from odin_cosim.control.native import ReferenceHorizon, controller_library
from odin_cosim.model.parameters import HULL_RADIUS
from odin_cosim.scenario.controller_settings import ControllerSettings

__all__ = [
    "ReferencePath",
    "TimeShiftedReference",
    "PaperProgress",
    "centripetal_knots",
    "smoothstep",
    "DEFAULT_KEEP_OUT",
    "DETOUR_MARGIN",
    "PAPER_SAMPLES",
]

DEFAULT_KEEP_OUT = 0.3
"""Hull clearance (m) the reference detour keeps from every obstacle (0 disables the detour)."""
DETOUR_MARGIN = 0.1
""":meth:`ReferencePath.for_path`: the detour keeps ``d_safe`` plus this (m)."""
PAPER_SAMPLES = 10_000
"""Number of path samples of the published simulation."""

_GL_X, _GL_W = np.polynomial.legendre.leggauss(5)
_VERTICAL_TOL = 1e-9


def centripetal_knots(points) -> np.ndarray:
    """Lee's centripetal knots: ``t_0 = 0``, ``t_{i+1} - t_i = |P_{i+1} - P_i|^(1/2)``.

    Parameters
    ----------
    points : array_like, shape (m, k)

    Returns
    -------
    numpy.ndarray, shape (m,)
    """
    p = np.asarray(points, dtype=float)
    if p.ndim != 2 or p.shape[0] < 1:
        raise ValueError(f"points of shape {p.shape} must have shape (m, k)")
    chords = np.linalg.norm(np.diff(p, axis=0), axis=1)
    return np.concatenate([[0.0], np.cumsum(np.sqrt(chords))])


def smoothstep(x):
    """C^1 ramp: 0 for ``x <= 0``, ``3x^2 - 2x^3`` on [0, 1], 1 for ``x >= 1``."""
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def _spline(t: np.ndarray, pts: np.ndarray) -> CubicSpline:
    """cscvn's pieces: natural ends, periodic when the curve closes (3+ points)."""
    closed = pts.shape[0] >= 3 and np.array_equal(pts[0], pts[-1])
    return CubicSpline(t, pts, bc_type="periodic" if closed else "natural")


class _Cscvn:
    """MATLAB ``cscvn`` of a point sequence: smooth pieces split at repeated points."""

    def __init__(self, points: np.ndarray) -> None:
        pts = np.asarray(points, dtype=float)
        t = centripetal_knots(pts)
        self.end = float(t[-1])
        self.dim = pts.shape[1]
        self.constant = pts[0].copy()
        cut = np.flatnonzero(np.diff(t) == 0.0) + 1  # a repeated point starts a new piece
        self.pieces: list[tuple[float, float, CubicSpline]] = []
        for idx in np.split(np.arange(pts.shape[0]), cut):
            if idx.size >= 2:
                self.pieces.append((float(t[idx[0]]), float(t[idx[-1]]), _spline(t[idx], pts[idx])))

    def __call__(self, u: np.ndarray, nu: int = 0) -> np.ndarray:
        u = np.asarray(u, dtype=float)
        out = np.zeros((u.size, self.dim)) if nu else np.tile(self.constant, (u.size, 1))
        for k, (a, b, sp) in enumerate(self.pieces):
            mask = (u >= a) & ((u <= b) if k == len(self.pieces) - 1 else (u < b))
            if k == 0:
                mask |= u < a
            if mask.any():
                out[mask] = sp(u[mask], nu)
        return out


def _yaw_from_tangents(tx: np.ndarray, ty: np.ndarray, *, unwrap: bool) -> np.ndarray:
    """atan2 of the tangents; a vertical tangent keeps the previous yaw (0 at the start)."""
    yaw = np.arctan2(ty, tx)
    valid = np.hypot(tx, ty) > _VERTICAL_TOL
    if not valid.all():
        idx = np.where(valid, np.arange(yaw.size), -1)
        idx = np.maximum.accumulate(idx)
        yaw = np.where(idx >= 0, yaw[np.maximum(idx, 0)], 0.0)
    return np.unwrap(yaw) if unwrap else yaw


def _check_number(name: str, value, *, low: float | None = None, low_open: bool = True, high: float | None = None):
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ValueError(f"{name}={value!r} must be a number")
    v = float(value)
    if not math.isfinite(v):
        raise ValueError(f"{name}={value!r} must be finite")
    if low is not None and (v <= low if low_open else v < low):
        raise ValueError(f"{name}={value!r} must be {'>' if low_open else '>='} {low:g}")
    if high is not None and v > high:
        raise ValueError(f"{name}={value!r} must be <= {high:g}")
    return v


def _obstacles(centers, radii) -> tuple[np.ndarray, np.ndarray]:
    if centers is None and radii is None:
        return np.zeros((0, 3)), np.zeros(0)
    c = np.asarray(centers if centers is not None else [], dtype=float).reshape(-1, 3)
    r = np.asarray(radii if radii is not None else [], dtype=float).reshape(-1)
    if c.shape[0] != r.shape[0]:
        raise ValueError(f"centers has {c.shape[0]} rows but radii has {r.shape[0]} entries")
    if not (np.all(np.isfinite(c)) and np.all(np.isfinite(r) & (r > 0))):
        raise ValueError(f"obstacles centers={c.tolist()!r} radii={r.tolist()!r} must be finite with radii > 0")
    return c, r


_clip = np.clip if not hasattr(np, "_core") else getattr(np._core.umath, "clip", np.clip)
"""The ufunc ``np.clip`` ends in, without its Python wrapper (same values)."""


def _as_tuples(rows) -> tuple:
    return tuple(tuple(float(v) for v in row) for row in rows)


@functools.lru_cache(maxsize=8)
def _made_reference(cls, waypoints: tuple, speed, centers: tuple, radii: tuple, options: tuple) -> "ReferencePath":
    """``cls(waypoints, speed, centers=..., radii=..., **options)``, the last few kept (:meth:`ReferencePath.for_path`)."""
    return cls(waypoints, speed, centers=list(centers), radii=list(radii), **dict(options))


class _HermiteEvaluator:
    """``spline(x)`` of a 1-D float array ``x`` for a :class:`~scipy.interpolate.CubicHermiteSpline`, as a 2-D
    ``(len(x), k)`` array: the routine ``PPoly.__call__`` calls, without its per-call conversions."""

    def __init__(self, spline: CubicHermiteSpline) -> None:
        self.spline = spline
        c = np.ascontiguousarray(spline.c, dtype=float)
        self._c = c.reshape(c.shape[0], c.shape[1], -1)
        self._x = np.ascontiguousarray(spline.x, dtype=float)
        self._extrapolate = bool(spline.extrapolate)

    def __call__(self, x: np.ndarray) -> np.ndarray:
        if _ppoly_evaluate is None:  # pragma: no cover - see the import
            return np.asarray(self.spline(x)).reshape(len(x), -1)
        x = np.ascontiguousarray(x, dtype=float)
        out = np.empty((x.size, self._c.shape[2]))
        _ppoly_evaluate(self._c, self._x, x, 0, self._extrapolate, out)
        return out


class ReferencePath:
    """Arc-length parametrized centripetal cubic spline, its obstacle detour and its time law.

    Parameters
    ----------
    waypoints : array_like, shape (m, 3)
        At least 2 points (m, inertial), no two consecutive ones equal.
    speed : float, optional
        Speed (m/s) of the reference along its (detoured) path, > 0.
    centers, radii : array_like, optional
        Obstacles (shapes (n, 3), (n,)) the reference detours around.
    keep_out : float, optional
        Hull clearance (m) the detour keeps from every obstacle, >= 0; 0 turns
        the detour off (the reference is then the path itself).
    hull_radius : float, optional
        Vehicle hull radius (m).
    samples_per_segment : int, optional
        Sub-intervals per spline piece of the arc-length and time tables.

    Attributes
    ----------
    length : float
        Arc length of the path (m).
    reference_length : float
        Arc length of the detoured reference (m), >= ``length``.
    end_time : float
        Time (s) at which the reference reaches the end: ``reference_length / speed``.
    waypoint_s : numpy.ndarray
        Arc length at each waypoint (m).
    detour : Detour
        The bumps around the obstacles.
    """

    def __init__(
        self,
        waypoints,
        speed: float = 0.5,
        *,
        centers=None,
        radii=None,
        keep_out: float = DEFAULT_KEEP_OUT,
        hull_radius: float = HULL_RADIUS,
        samples_per_segment: int = 400,
    ) -> None:
        pts = np.asarray(waypoints, dtype=float)
        if pts.ndim != 2 or pts.shape[1] != 3 or pts.shape[0] < 2:
            raise ValueError(f"waypoints of shape {pts.shape} must have shape (m, 3) with m >= 2")
        if not np.all(np.isfinite(pts)):
            raise ValueError(f"waypoints={pts.tolist()!r} must be finite")
        chords = np.linalg.norm(np.diff(pts, axis=0), axis=1)
        if np.any(chords == 0.0):
            i = int(np.flatnonzero(chords == 0.0)[0]) + 1
            raise ValueError(f"waypoints[{i}]={pts[i].tolist()!r} equals waypoints[{i - 1}]")
        self.speed = _check_number("speed", speed, low=0.0)
        self.keep_out = _check_number("keep_out", keep_out, low=0.0, low_open=False)
        self.hull_radius = _check_number("hull_radius", hull_radius, low=0.0, low_open=False)
        if isinstance(samples_per_segment, bool) or not isinstance(samples_per_segment, (int, np.integer)):
            raise ValueError(f"samples_per_segment={samples_per_segment!r} must be an integer")
        if samples_per_segment < 4:
            raise ValueError(f"samples_per_segment={samples_per_segment!r} must be >= 4")
        self.centers, self.radii = _obstacles(centers, radii)
        self.waypoints = pts

        knots = centripetal_knots(pts)
        self._spline = _spline(knots, pts)
        self._dspline = self._spline.derivative(1)
        self._d2spline = self._spline.derivative(2)

        # Parameter grid, uniform within each spline piece; Gauss-Legendre arc length.
        k = int(samples_per_segment)
        tg = np.concatenate(
            [np.linspace(a, b, k, endpoint=False) for a, b in zip(knots[:-1], knots[1:])] + [knots[-1:]]
        )
        lo, hi = tg[:-1], tg[1:]
        half = 0.5 * (hi - lo)
        nodes = (lo + half)[:, None] + half[:, None] * _GL_X[None, :]
        sp = np.linalg.norm(self._dspline(nodes.ravel()), axis=1).reshape(nodes.shape)
        seg_len = half * (sp @ _GL_W)
        sg = np.concatenate([[0.0], np.cumsum(seg_len)])
        speed_t = np.maximum(np.linalg.norm(self._dspline(tg), axis=1), 1e-12)
        self._t_grid = tg
        self._s_grid = sg
        self._t_of_s = CubicHermiteSpline(sg, tg, 1.0 / speed_t)
        self._s_of_t = CubicHermiteSpline(tg, sg, speed_t)
        self.length = float(sg[-1])
        self.waypoint_s = sg[::k].copy()
        self._node_points = self._spline(tg)

        tangents = self._dspline(tg) / speed_t[:, None]
        self._yaw_grid = _yaw_from_tangents(tangents[:, 0], tangents[:, 1], unwrap=True)

        # Detour around the obstacles, on a grid fine enough for its bumps.
        keep = self.radii + self.hull_radius + self.keep_out
        on = self.keep_out > 0
        def finite(f):  # a cusp (zero spline speed, e.g. a path that doubles back) has no tangent: 0 there
            def g(s_):
                with np.errstate(invalid="ignore", divide="ignore"):
                    return np.nan_to_num(f(s_), nan=0.0, posinf=0.0, neginf=0.0)

            return g

        self.detour = Detour(sg, self._node_points, finite(self.tangent), finite(self.curvature),
                             self.centers if on else np.zeros((0, 3)), keep if on else np.zeros(0))
        ref_tangents = tangents + self.detour.derivative(sg)
        # One cubic Hermite through the detoured points with their exact slopes: the fast path of pose_at.
        self._reference_of_s = CubicHermiteSpline(sg, self._node_points + self.detour.offset(sg), ref_tangents)
        self._ref_yaw_grid = _yaw_from_tangents(ref_tangents[:, 0], ref_tangents[:, 1], unwrap=True)

        # Time law: the detoured reference at `speed`, i.e. dt/ds = |dP_d/ds| / speed (Gauss-Legendre).
        gl_s = (0.5 * (sg[:-1] + sg[1:]))[:, None] + (0.5 * np.diff(sg))[:, None] * _GL_X[None, :]
        dpd = np.linalg.norm(finite(self.tangent)(gl_s.ravel()) + self.detour.derivative(gl_s.ravel()), axis=1)
        ref_len = 0.5 * np.diff(sg) * (dpd.reshape(gl_s.shape) @ _GL_W)
        self._ref_s_grid = np.concatenate([[0.0], np.cumsum(ref_len)])
        self.reference_length = float(self._ref_s_grid[-1])
        self._time_grid = self._ref_s_grid / self.speed
        self.end_time = float(self._time_grid[-1])
        # C^1 in time: Hermite with the exact ds/dt at the nodes.
        stretch = np.maximum(np.linalg.norm(ref_tangents, axis=1), 1e-12)
        self._s_of_time = CubicHermiteSpline(self._time_grid, sg, self.speed / stretch)
        self._s_of_time_fast = _HermiteEvaluator(self._s_of_time)
        self._horizon_offsets: tuple | None = None  # ((type(dt), dt, n), dt * arange(n)) of the last horizon
        self._horizon_in_c = None  # the horizon in C (native.ReferenceHorizon), made at the first; False: numpy
        self._reference_of_s_fast = _HermiteEvaluator(self._reference_of_s)

    @classmethod
    def for_path(cls, path, obstacles=(), d_safe: float = ControllerSettings.d_safe, **kwargs) -> "ReferencePath":
        """The reference along ``path``, detouring around ``obstacles`` by ``d_safe +`` :data:`DETOUR_MARGIN`.

        Parameters
        ----------
        path : odin_cosim.scenario.definition.PathSpec
            The waypoints and the speed.
        obstacles : sequence of Obstacle, optional
            Each with ``center`` (m) and ``radius`` (m).
        d_safe : float, optional
            The controller's safety distance (m); the detour keeps it plus
            :data:`DETOUR_MARGIN` of hull clearance unless ``keep_out`` is given.
        **kwargs
            Further arguments of :class:`ReferencePath` (``keep_out``, ...).
        """
        centers = [o.center for o in obstacles]
        radii = [o.radius for o in obstacles]
        kwargs.setdefault("keep_out", float(d_safe) + DETOUR_MARGIN)
        # the same reference is asked for more than once per run (a campaign's field sets its duration from
        # it, then the controller tracks it): made once (it is immutable), by its arguments as plain numbers
        return _made_reference(cls, _as_tuples(path.waypoints), path.speed, _as_tuples(centers), tuple(radii),
                               tuple(sorted(kwargs.items())))

    @classmethod
    def for_controller(cls, path, obstacles, settings, model, **kwargs) -> "ReferencePath":
        """The reference the controller of ``settings`` tracks along ``path`` (the one rule for it).

        ``paper`` mode: :meth:`for_path` around the hull sphere, as published.
        ``nmpc``: around the vehicle's keep-clear radius
        (:meth:`~odin_cosim.scenario.controller_settings.ControllerSettings.keep_clear_radius_for`
        the prediction model ``model``), and with neither the APF nor the
        obstacle constraints no detour at all (nothing of the avoidance left).
        """
        if settings.mode == "paper":
            return cls.for_path(path, obstacles, settings.d_safe, **kwargs)
        avoids = bool(settings.apf) or bool(settings.obstacle_constraints)
        kwargs.setdefault("hull_radius", settings.keep_clear_radius_for(model))
        return cls.for_path(path, obstacles if avoids else (), settings.d_safe, **kwargs)

    @classmethod
    def from_scenario(cls, scenario, **kwargs) -> "ReferencePath":
        """:meth:`for_controller` of a scenario's path, obstacles, controller and prediction model (a convenience)."""
        return cls.for_controller(scenario.path, scenario.obstacles, scenario.controller,
                                  scenario.model_parameters_resolved(), **kwargs)

    def __repr__(self) -> str:
        return (
            f"ReferencePath({len(self.waypoints)} waypoints, length={self.length:.3f} m, "
            f"detour={self.reference_length - self.length:.3f} m, end_time={self.end_time:.2f} s)"
        )

    # ------------------------------------------------------------------ geometry
    def _t(self, s):
        return self._t_of_s(np.clip(s, 0.0, self.length))

    def point(self, s):
        """Path point(s) at arc length ``s`` (clamped to [0, length]): (3,) or (m, 3)."""
        return self._spline(self._t(s))

    def tangent(self, s):
        """Unit tangent(s) at arc length ``s``: (3,) or (m, 3)."""
        d = self._dspline(self._t(s))
        return d / np.linalg.norm(d, axis=-1, keepdims=True)

    def curvature(self, s):
        """Curvature vector ``dt/ds`` (1/m) at arc length ``s``: (3,) or (m, 3)."""
        u = self._t(s)
        d1, d2 = self._dspline(u), self._d2spline(u)
        n2 = np.sum(d1 * d1, axis=-1, keepdims=True)
        return (d2 - np.sum(d2 * d1, axis=-1, keepdims=True) / n2 * d1) / n2

    def yaw(self, s):
        """Yaw ``atan2(t_y, t_x)`` of the tangent at ``s``, unwrapped (continuous).

        Where the tangent is vertical the previous yaw is kept (0 at the start).
        """
        return np.interp(np.clip(s, 0.0, self.length), self._s_grid, self._yaw_grid)

    def points(self, n: int = 500) -> np.ndarray:
        """``n`` points evenly spaced in arc length, for plots: (n, 3)."""
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 2:
            raise ValueError(f"n={n!r} must be an integer >= 2")
        return self.point(np.linspace(0.0, self.length, int(n)))

    def clearance(self, s):
        """Hull clearance (m) of the path point at ``s`` to the nearest obstacle (inf if none)."""
        p = np.atleast_2d(self.point(s))
        if self.radii.size == 0:
            out = np.full(p.shape[0], np.inf)
        else:
            d = np.linalg.norm(p[:, None, :] - self.centers[None, :, :], axis=2)
            out = np.min(d - self.radii - self.hull_radius, axis=1)
        return out if np.ndim(s) else float(out[0])

    def closest_s(self, p) -> float:
        """Arc length of the path point closest to ``p`` (3,).

        A search over the table nodes, refined by Newton's method on the spline
        parameter.
        """
        p = np.asarray(p, dtype=float).reshape(3)
        if not np.all(np.isfinite(p)):
            raise ValueError(f"p={p.tolist()!r} must be finite")
        diff = self._node_points - p
        k = int(np.argmin(np.einsum("ij,ij->i", diff, diff)))
        tg = self._t_grid
        a, b = tg[max(k - 1, 0)], tg[min(k + 1, tg.size - 1)]
        t = tg[k]
        d2 = self._d2spline
        for _ in range(30):
            r = self._spline(t) - p
            d1 = self._dspline(t)
            g = r @ d1
            h = d1 @ d1 + r @ d2(t)
            step = g / h if h > 0 else g / (d1 @ d1)
            t_new = min(max(t - step, a), b)
            if abs(t_new - t) < 1e-13:
                t = t_new
                break
            t = t_new
        return float(self._s_of_t(t))

    # ------------------------------------------------------------------ detour
    def reference_point(self, s):
        """Reference point(s) at path arc length ``s``: the path point plus the detour offset.

        Interpolated (cubic Hermite on the arc-length table, exact values and
        slopes at its nodes; within about 1e-6 m of the exact sum).
        """
        s1 = np.clip(np.atleast_1d(np.asarray(s, dtype=float)), 0.0, self.length)
        out = self._reference_of_s(s1)
        return out if np.ndim(s) else out[0]

    def reference_yaw(self, s):
        """Yaw (unwrapped) of the detoured reference's tangent at path arc length ``s``."""
        return np.interp(np.clip(s, 0.0, self.length), self._s_grid, self._ref_yaw_grid)

    def reference_points(self, n: int = 500) -> np.ndarray:
        """``n`` points of the detoured reference, evenly spaced in path arc length: (n, 3)."""
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 2:
            raise ValueError(f"n={n!r} must be an integer >= 2")
        return self.reference_point(np.linspace(0.0, self.length, int(n)))

    def reference_clearance(self) -> float:
        """Smallest hull clearance (m) of the detoured reference to any obstacle (inf if none)."""
        if self.radii.size == 0:
            return math.inf
        p = self.reference_point(self._s_grid)
        d = np.linalg.norm(p[:, None, :] - self.centers[None], axis=2) - self.radii[None] - self.hull_radius
        return float(d.min())

    # ------------------------------------------------------------------ time law
    def s_at(self, t):
        """Path arc length at time ``t`` (s): 0 before 0, the end after :attr:`end_time`.

        The reference moves along its detoured path at :attr:`speed`;
        continuously differentiable in ``t`` (cubic Hermite through the time table).
        """
        s = self._s_of_time(np.clip(t, 0.0, self.end_time))
        return np.clip(s, 0.0, self.length) if np.ndim(s) else float(min(max(s, 0.0), self.length))

    def speed_at(self, t):
        """Speed (m/s) of the reference along its detoured path: :attr:`speed`, 0 before 0 and after the end."""
        t = np.asarray(t, dtype=float)
        v = np.where((t < 0) | (t > self.end_time), 0.0, self.speed)
        return v if t.ndim else float(v)

    def path_speed_at(self, t):
        """Progress speed ``ds/dt`` (m/s) along the path itself; below :attr:`speed` on a detour."""
        t = np.asarray(t, dtype=float)
        tc = np.clip(t, 0.0, self.end_time)
        v = self._s_of_time(tc, 1)
        v = np.where((t < 0) | (t > self.end_time), 0.0, v)
        return v if t.ndim else float(v)

    def pose_at(self, t) -> np.ndarray:
        """Reference pose ``[x, y, z, 0, 0, yaw]`` at time ``t`` (on the detour): (6,) or (m, 6)."""
        s = self.s_at(t)
        s1 = np.atleast_1d(s)
        out = np.zeros((s1.size, 6))
        out[:, :3] = self.reference_point(s1)
        out[:, 5] = self.reference_yaw(s1)
        return out if np.ndim(t) else out[0]

    def horizon_kernel(self):
        """:meth:`horizon`'s C (:class:`~odin_cosim.control.native.ReferenceHorizon`), or None where it cannot be."""
        kernel = self._horizon_in_c
        if kernel is None:
            kernel = self._horizon_in_c = self._c_horizon()
        return kernel or None

    def _c_horizon(self):
        """:meth:`horizon`'s C (planning.c, the same numbers: scipy's and numpy's operations), or False."""
        library = controller_library()
        if library is None:
            return False
        try:
            return ReferenceHorizon(library, self._s_of_time, self._reference_of_s, self._s_grid,
                                    self._ref_yaw_grid, self.end_time, self.length)
        except ValueError:
            return False

    def horizon(self, t0: float, dt: float, n: int) -> np.ndarray:
        """Reference poses at ``t0 + k dt`` for ``k = 0 .. n-1``: (n, 6).

        Pass ``t0 = t + Ts`` for the states ``x_1 .. x_N`` of a horizon that
        starts at ``t``.  The same numbers as :meth:`pose_at` of those times,
        bit for bit, with fewer calls (the controller's hot path).
        """
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
            raise ValueError(f"n={n!r} must be an integer >= 1")
        offsets = self._horizon_offsets
        if offsets is None or offsets[0] != (type(dt), dt, n):  # dt * arange(n), made once for the controller's (dt, n)
            _check_number("dt", dt, low=0.0)
            offsets = self._horizon_offsets = ((type(dt), dt, n), dt * np.arange(int(n)))
        kernel = self.horizon_kernel()
        if kernel is not None:
            return kernel(t0, offsets[1])
        t = t0 + offsets[1]
        # pose_at(t) step by step: s_at clips t and s, reference_point and reference_yaw clip s again (a no-op)
        s = _clip(self._s_of_time_fast(_clip(t, 0.0, self.end_time)).reshape(-1), 0.0, self.length)
        out = np.zeros((s.size, 6))
        out[:, :3] = self._reference_of_s_fast(s)
        out[:, 5] = np.interp(s, self._s_grid, self._ref_yaw_grid)
        return out

    # ------------------------------------------------------------------ published sampler
    def _paper_curve(self, heights: str) -> _Cscvn:
        if heights not in ("linear", "spline"):
            raise ValueError(f"heights={heights!r} must be 'linear' or 'spline'")
        return _Cscvn(self.waypoints[:, :2] if heights == "linear" else self.waypoints)

    def paper_samples(self, n: int = PAPER_SAMPLES, *, heights: str = "linear") -> np.ndarray:
        """The published path samples: (n, 3).

        ``cscvn`` through the waypoints' (x, y), evaluated at ``n`` parameter
        values evenly spaced (not evenly in arc length); z grows linearly over
        the samples from the first waypoint's height to the last's
        (``heights="linear"``, the published rule, which ignores intermediate
        heights).  ``heights="spline"`` uses ``cscvn`` of the 3-D waypoints.
        """
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 2:
            raise ValueError(f"n={n!r} must be an integer >= 2")
        curve = self._paper_curve(heights)
        u = np.linspace(0.0, curve.end, int(n))
        if heights == "spline":
            return curve(u)
        out = np.empty((int(n), 3))
        out[:, :2] = curve(u)
        out[:, 2] = np.linspace(self.waypoints[0, 2], self.waypoints[-1, 2], int(n))
        return out

    def paper_yaw(self, n: int = PAPER_SAMPLES, *, heights: str = "linear", unwrap: bool = False) -> np.ndarray:
        """Yaw reference at the :meth:`paper_samples`: ``atan2(dy, dx)`` of the tangent, (n,).

        Wrapped to (-pi, pi] as published unless ``unwrap``; a vertical tangent
        keeps the previous yaw (0 at the start).
        """
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 2:
            raise ValueError(f"n={n!r} must be an integer >= 2")
        curve = self._paper_curve(heights)
        d = curve(np.linspace(0.0, curve.end, int(n)), 1)
        return _yaw_from_tangents(d[:, 0], d[:, 1], unwrap=unwrap)


class TimeShiftedReference:
    """A :class:`ReferencePath` run ``offset`` seconds late: its pose at ``t`` is the path's at ``t - offset``.

    What a controller tracks after its known obstacles change mid-run
    (:meth:`continuing`): the new detours' reference, shifted in time so that
    its arc length at the switch is the old one's (the time law continues
    where it was; the point may move onto the new detour).  Every other
    attribute is the inner path's.

    Parameters
    ----------
    path : ReferencePath
        The reference with the new detours.
    offset : float
        Time shift (s).
    """

    def __init__(self, path: "ReferencePath", offset: float) -> None:
        self.path = path
        self.offset = float(offset)

    @classmethod
    def continuing(cls, old, new: "ReferencePath", t: float) -> "TimeShiftedReference":
        """``new`` shifted so that its arc length at ``t`` is ``old``'s (``old`` a path or a shifted one)."""
        s_now = float(old.s_at(t))
        t_new = float(np.interp(s_now, new._s_grid, new._time_grid))
        return cls(new, float(t) - t_new)

    @property
    def end_time(self) -> float:
        """Time (s) the reference reaches the goal."""
        return self.path.end_time + self.offset

    def s_at(self, t):
        """Path arc length at ``t`` (s)."""
        return self.path.s_at(np.asarray(t, dtype=float) - self.offset if np.ndim(t) else t - self.offset)

    def pose_at(self, t) -> np.ndarray:
        """Reference pose at ``t``."""
        return self.path.pose_at(np.asarray(t, dtype=float) - self.offset if np.ndim(t) else t - self.offset)

    def horizon(self, t0: float, dt: float, n: int) -> np.ndarray:
        """Reference poses at ``t0 + k dt`` (see :meth:`ReferencePath.horizon`)."""
        return self.path.horizon(t0 - self.offset, dt, n)

    def __getattr__(self, name):
        return getattr(self.__dict__["path"], name)


class PaperProgress:
    """The published progress along the path samples (``docs/published-method.md``, flaw 6).

    Every control step advances ``step`` samples, or ``slow_step`` while the
    vehicle is within ``near_distance + r`` of the centre of its nearest
    obstacle (nearest by centre distance, ``r`` its radius); the reference is
    that one sample, held constant over the horizon.

    Parameters
    ----------
    samples : array_like, shape (n, 3)
        Path samples, e.g. :meth:`ReferencePath.paper_samples`.
    yaw : array_like, shape (n,)
        Yaw at each sample.
    centers, radii : array_like, optional
        Obstacles, shapes (k, 3) and (k,).
    step, slow_step : int, optional
        Samples per control step, far from and near an obstacle.
    near_distance : float, optional
        The 2 m of the published rule.

    Notes
    -----
    Order (an assumption): :meth:`update` first picks the increment from the
    vehicle's current position, advances (clamped at the last sample), then
    returns the new reference.  The index starts at sample 0.
    """

    def __init__(self, samples, yaw, centers=None, radii=None, *, step: int = 40, slow_step: int = 20,
                 near_distance: float = 2.0) -> None:
        pts = np.asarray(samples, dtype=float)
        if pts.ndim != 2 or pts.shape[1] != 3 or pts.shape[0] < 1:
            raise ValueError(f"samples of shape {pts.shape} must have shape (n, 3)")
        y = np.asarray(yaw, dtype=float).reshape(-1)
        if y.size != pts.shape[0]:
            raise ValueError(f"yaw has {y.size} entries but samples has {pts.shape[0]} rows")
        for name, v in (("step", step), ("slow_step", slow_step)):
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 0:
                raise ValueError(f"{name}={v!r} must be an integer >= 0")
        self.near_distance = _check_number("near_distance", near_distance, low=0.0, low_open=False)
        self.centers, self.radii = _obstacles(centers, radii)
        self.step, self.slow_step = int(step), int(slow_step)
        self._poses = np.zeros((pts.shape[0], 6))
        self._poses[:, :3] = pts
        self._poses[:, 5] = y
        self.index = 0

    @classmethod
    def from_path(cls, path: ReferencePath, n: int = PAPER_SAMPLES, **kwargs) -> "PaperProgress":
        """Progress over ``path.paper_samples(n)`` with ``path``'s obstacles."""
        return cls(path.paper_samples(n), path.paper_yaw(n), path.centers, path.radii, **kwargs)

    @property
    def n_samples(self) -> int:
        """Number of samples."""
        return self._poses.shape[0]

    @property
    def done(self) -> bool:
        """True once the last sample is the reference."""
        return self.index >= self.n_samples - 1

    def reset(self) -> None:
        """Back to sample 0."""
        self.index = 0

    def is_near(self, position) -> bool:
        """Whether ``position`` is within ``near_distance + r`` of its nearest obstacle centre."""
        if self.radii.size == 0:
            return False
        p = np.asarray(position, dtype=float).reshape(-1)[:3]
        d = np.linalg.norm(self.centers - p, axis=1)
        i = int(np.argmin(d))
        return bool(d[i] < self.near_distance + self.radii[i])

    def update(self, position) -> np.ndarray:
        """Advance by one control step from the vehicle ``position`` and return the reference (6,)."""
        inc = self.slow_step if self.is_near(position) else self.step
        self.index = min(self.index + inc, self.n_samples - 1)
        return self.reference()

    def reference(self) -> np.ndarray:
        """The current reference pose ``[x, y, z, 0, 0, yaw]`` (6,)."""
        return self._poses[self.index].copy()

    def horizon(self, n: int) -> np.ndarray:
        """The current reference held constant over ``n`` steps: (n, 6)."""
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
            raise ValueError(f"n={n!r} must be an integer >= 1")
        return np.tile(self._poses[self.index], (int(n), 1))
