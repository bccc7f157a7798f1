"""The reference's detour around obstacles: smooth lateral bumps on the path (see :class:`Detour`).

:class:`~odin_cosim.control.reference.ReferencePath` builds one and runs its
time law along the detoured points; the side of every detour is decided by the
geometry (with a fixed tie rule for a head-on obstacle), never by round-off.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["Detour", "DETOUR_HALF_WIDTH", "DETOUR_MAX_AMPLITUDE", "HEAD_ON_TOLERANCE"]

DETOUR_HALF_WIDTH = 3.0
"""Half-width of a detour bump along the path, in keep-out radii (obstacle + hull + keep_out)."""
DETOUR_MAX_AMPLITUDE = 2.0
"""Largest bump height, in keep-out radii: beyond it the detour gives up (the NMPC's constraint stays)."""
HEAD_ON_TOLERANCE = 1e-6
"""Lateral offset (m) of an obstacle centre from the path below which the obstacle is head-on."""
def _bump(u):
    """The detour bump ``(1 - u^2)^2`` on ``|u| < 1`` (0 outside, C^1) and its derivative."""
    u = np.asarray(u, dtype=float)
    w = np.where(np.abs(u) < 1.0, 1.0 - u * u, 0.0)
    return w * w, -4.0 * u * w


def _defined_tangent(tan: np.ndarray, k: int) -> np.ndarray:
    """The unit tangent at grid index ``k``, or, where the path has none there (a cusp, e.g. a path that doubles
    back exactly onto itself: the tangent is 0), the nearest grid point's that is defined (the earlier one on a
    tie); the x axis where none is."""
    norms = np.linalg.norm(tan, axis=1)
    if norms[k] > 0.5:
        return tan[k]
    defined = np.flatnonzero(norms > 0.5)
    if defined.size == 0:
        return np.array([1.0, 0.0, 0.0])
    nearest = defined[np.argmin(np.abs(defined - k))]
    return tan[nearest] / norms[nearest]


def _runs(mask: np.ndarray) -> list[np.ndarray]:
    """Index arrays of the contiguous True runs of ``mask``."""
    idx = np.flatnonzero(mask)
    if idx.size == 0:
        return []
    return np.split(idx, np.flatnonzero(np.diff(idx) > 1) + 1)


class Detour:
    """Smooth lateral bumps that take the reference around obstacles.

    The offset from the path point ``P(s)`` is
    ``D(s) = taper(s) * sum_i A_i phi((s - s_i) / W_i) (n_i - (n_i . t(s)) t(s))``
    with ``phi(u) = (1 - u^2)^2`` on ``|u| < 1`` and ``t(s)`` the path's unit
    tangent: every bump is across the path where it is, also on a bend.

    For every stretch where the path comes within ``keep_radii[j]`` of obstacle
    ``j``'s centre, one bump is centred at the path point closest to the centre,
    with half-width :data:`DETOUR_HALF_WIDTH` keep-out radii (wide enough that on
    a straight path it clears the whole sphere).  Stretches of obstacles whose
    keep-out spheres overlap (and whose bumps meet) form a cluster that is passed
    on one side: the side is chosen among the directions away from each member
    centre (the part of closest point - centre across the path, where that is
    at least :data:`HEAD_ON_TOLERANCE`) and ``+-n0``, ``+-t x n0`` with
    ``n0 = z x t`` (``t x x`` on a vertical tangent): the one needing the
    smallest bump that keeps out of the other obstacles, then the one with most
    room to them, then the first in that fixed order.  A head-on obstacle (all
    candidates equal) is therefore passed on ``n0`` unless another obstacle is
    there: never a choice left to round-off.  Each member's amplitude lifts its
    closest point onto its keep-out sphere along that side, less what the bumps
    before it already lift there.  Where clusters' bumps meet and the detour
    still enters an obstacle, the clusters are merged and planned again; repair
    passes then raise the bump of whichever obstacle the detoured points still
    enter (or add one), up to ``max_passes`` times.  No bump grows beyond
    :data:`DETOUR_MAX_AMPLITUDE` keep-out radii: where that is not enough (e.g.
    a sharp bend inside a cluster) the detour stays partial and the controller's
    own avoidance does the rest.
    ``taper`` (a smoothstep over the first and last ``min(1 m, length / 4)``)
    keeps the ends of the path in place.

    Parameters
    ----------
    s_grid : numpy.ndarray, shape (m,)
        Increasing arc lengths covering the path, fine enough to resolve the bumps.
    points : numpy.ndarray, shape (m, 3)
        Path points at ``s_grid``.
    tangent, curvature : callable
        ``s (m,) -> (m, 3)``: the path's unit tangent ``t(s)`` and ``dt/ds``.
    centers : numpy.ndarray, shape (n, 3)
        Obstacle centres.
    keep_radii : numpy.ndarray, shape (n,)
        Radius (m) of the sphere around each centre the detour stays out of.
    max_passes : int, optional
        Repair passes.

    Attributes
    ----------
    bumps : list of tuple
        ``(s_i, W_i, A_i, n_i)`` per bump.
    min_margin : float
        Smallest ``|P(s) + D(s) - c_j| - keep_radii[j]`` on the grid (m, inf without
        obstacles); negative where no detour could clear an obstacle (e.g. the goal
        inside a keep-out sphere).
    """

    def __init__(self, s_grid, points, tangent, curvature, centers, keep_radii, *, max_passes: int = 8) -> None:
        sg = np.asarray(s_grid, dtype=float)
        pts = np.asarray(points, dtype=float)
        self._tangent, self._curvature = tangent, curvature
        tan = tangent(sg)
        self.centers = np.asarray(centers, dtype=float).reshape(-1, 3)
        self.keep_radii = np.asarray(keep_radii, dtype=float).reshape(-1)
        self.length = float(sg[-1])
        self.taper_length = min(1.0, self.length / 4.0)
        self.bumps: list[tuple[float, float, float, np.ndarray]] = []
        owners: list[int] = []  # obstacle of each bump
        # Every stretch of the path inside a keep-out sphere: (obstacle, grid index of closest approach).
        entries = []
        for j, (c, rho) in enumerate(zip(self.centers, self.keep_radii)):
            dist = np.linalg.norm(pts - c, axis=1)
            entries += [(j, int(run[np.argmin(dist[run])])) for run in _runs(dist < rho)]
        # Sides chosen per cluster; clusters whose bumps meet where the detour still enters an
        # obstacle are merged (one side for all of them, that obstacle included) and planned again.
        clusters = self._clusters(entries, sg)
        for _ in range(len(entries) + 1):
            self.bumps, owners = [], []
            for cluster in clusters:
                self._add_cluster(cluster, sg, pts, tan, owners)
            worst, j, k = self._worst(sg, pts)
            if worst >= -1e-4:
                break
            near = [i for i, cl in enumerate(clusters)
                    if any(jj == j or abs(sg[kk] - sg[k]) < DETOUR_HALF_WIDTH * self.keep_radii[jj] for jj, kk in cl)]
            merged = [e for i in near for e in clusters[i]]
            if not any(jj == j for jj, _ in merged):
                merged.append((j, k))
            elif len(near) < 2:
                break
            clusters = [cl for i, cl in enumerate(clusters) if i not in near]
            clusters.append(sorted(merged, key=lambda e: (e[1], e[0])))
        self.min_margin = math.inf
        for done in range(max_passes + 1):
            worst, j, k = self._worst(sg, pts)
            self.min_margin = worst
            if worst >= -1e-4 or done == max_passes:
                break
            mine = [b for b, o in enumerate(owners) if o == j and abs(sg[k] - self.bumps[b][0]) < self.bumps[b][1]]
            if mine:
                b = min(mine, key=lambda b: abs(sg[k] - self.bumps[b][0]))
                s0, w, amp, n = self.bumps[b]
                cap = DETOUR_MAX_AMPLITUDE * self.keep_radii[j]
                if amp >= cap:
                    break  # no bump of sensible size clears it (e.g. a sharp bend inside a cluster)
                self.bumps[b] = (s0, w, min(amp - 1.2 * worst, cap), n)
            else:
                self._add_cluster([(j, k)], sg, pts + self.offset(sg), tan, owners)

    def _clusters(self, entries: list[tuple[int, int]], sg: np.ndarray) -> list[list[tuple[int, int]]]:
        """Entries whose keep-out spheres overlap and whose bumps overlap along the path, grouped."""
        parent = list(range(len(entries)))

        def root(a: int) -> int:
            while parent[a] != a:
                parent[a] = parent[parent[a]]
                a = parent[a]
            return a

        for a, (ja, ka) in enumerate(entries):
            for b in range(a + 1, len(entries)):
                jb, kb = entries[b]
                reach = self.keep_radii[ja] + self.keep_radii[jb]
                touching = np.linalg.norm(self.centers[ja] - self.centers[jb]) < reach
                along = abs(sg[ka] - sg[kb]) < DETOUR_HALF_WIDTH * reach
                if touching and along:
                    parent[root(b)] = root(a)
        groups: dict[int, list[tuple[int, int]]] = {}
        for a, entry in enumerate(entries):
            groups.setdefault(root(a), []).append(entry)
        return [sorted(g, key=lambda e: (e[1], e[0])) for g in groups.values()]

    def _add_cluster(self, cluster, sg, pts, tan, owners) -> None:
        """One side for the whole cluster; a bump per member lifting it out of its keep-out sphere."""
        rows = [k for _, k in cluster]
        t_first = _defined_tangent(tan, cluster[0][1])
        offsets = []
        for j, k in cluster:
            e = pts[k] - self.centers[j]
            e = e - (e @ tan[k]) * tan[k]
            offsets.append(e if np.linalg.norm(e) >= HEAD_ON_TOLERANCE else np.zeros(3))  # head-on: exactly 0
        candidates = [e / np.linalg.norm(e) for e in offsets if np.linalg.norm(e) >= HEAD_ON_TOLERANCE]
        n0 = np.cross([0.0, 0.0, 1.0], t_first)
        if np.linalg.norm(n0) < 0.1:
            n0 = np.cross(t_first, [1.0, 0.0, 0.0])
        n0 = n0 / np.linalg.norm(n0)
        b0 = np.cross(t_first, n0)
        candidates += [n0, -n0, b0, -b0]
        members = {j for j, _ in cluster}
        others = np.array([i not in members for i in range(self.keep_radii.size)])

        def plan(n):
            amps = []
            for (j, k), e in zip(cluster, offsets):
                nk = n - (n @ tan[k]) * tan[k]
                norm = np.linalg.norm(nk)
                if norm < 1e-9:
                    return math.inf, -math.inf, []
                nk = nk / norm
                en = float(e @ nk)
                need = -en + math.sqrt(max(self.keep_radii[j] ** 2 - float(e @ e) + en * en, 0.0))
                amps.append(max(need, 0.0))
            room = math.inf
            if others.any():
                for row, amp in zip(rows, amps):
                    q = pts[row] + amp * n
                    gap = np.linalg.norm(self.centers[others] - q, axis=1) - self.keep_radii[others]
                    room = min(room, float(gap.min()))
            return max(amps), room, amps

        best = None
        for order, n in enumerate(candidates):
            peak, room, amps = plan(n)
            if not amps:
                continue
            # the smallest detour that does not run into another obstacle; more room next; then the fixed order
            key = (round(peak - min(room, 0.0), 6), -round(min(room, 1e3), 6), order)
            if best is None or key < best[0]:
                best = (key, n, amps)
        if best is None:
            return
        _, n, amps = best
        placed: list[tuple[float, float, float]] = []
        for (j, k), amp in zip(cluster, amps):
            s0, w = float(sg[k]), DETOUR_HALF_WIDTH * float(self.keep_radii[j])
            # what the members before it already lift here (same side): only the rest is added
            amp -= sum(a * float(_bump((s0 - sp) / wp)[0]) for sp, wp, a in placed)
            amp = min(amp, DETOUR_MAX_AMPLITUDE * float(self.keep_radii[j]))
            if amp > 0.0:
                self.bumps.append((s0, w, float(amp), n))
                owners.append(j)
                placed.append((s0, w, float(amp)))

    def _worst(self, sg: np.ndarray, pts: np.ndarray) -> tuple[float, int, int]:
        if self.keep_radii.size == 0:
            return math.inf, -1, -1
        shifted = pts + self.offset(sg)
        margin = np.linalg.norm(shifted[:, None, :] - self.centers[None], axis=2) - self.keep_radii[None]
        k, j = np.unravel_index(int(np.argmin(margin)), margin.shape)
        return float(margin[k, j]), int(j), int(k)

    def _taper(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        ell = self.taper_length
        a = np.clip(s / ell, 0.0, 1.0)
        b = np.clip((self.length - s) / ell, 0.0, 1.0)
        fa, fb = a * a * (3 - 2 * a), b * b * (3 - 2 * b)
        da = np.where((s > 0) & (s < ell), 6 * a * (1 - a) / ell, 0.0)
        db = np.where((self.length - s > 0) & (self.length - s < ell), -6 * b * (1 - b) / ell, 0.0)
        return fa * fb, da * fb + fa * db

    def _support(self, s: np.ndarray) -> np.ndarray:
        """Indices of ``s`` inside some bump (everywhere else ``D`` and ``dD/ds`` are exactly 0)."""
        inside = np.zeros(s.size, dtype=bool)
        for s0, w, _, _ in self.bumps:
            inside |= np.abs((s - s0) / w) < 1.0
        return np.flatnonzero(inside)

    def _on_support(self, s, inside) -> np.ndarray:
        """``inside(s_in)`` (m, 3) at the arc lengths ``s`` inside some bump, 0 elsewhere: (m, 3)."""
        s = np.atleast_1d(np.asarray(s, dtype=float))
        out = np.zeros((s.size, 3))
        idx = self._support(s)
        if idx.size:
            out[idx] = inside(s[idx])
        return out

    def offset(self, s) -> np.ndarray:
        """``D(s)`` (m, inertial) at arc lengths ``s``: (m, 3)."""
        return self._on_support(s, self._offset_inside)

    def _offset_inside(self, s: np.ndarray) -> np.ndarray:
        t = self._tangent(s)
        acc = np.zeros((s.size, 3))
        for s0, w, a, n in self.bumps:
            phi, _ = _bump((s - s0) / w)
            across = n - (t @ n)[:, None] * t
            acc += (a * phi)[:, None] * across
        return acc * self._taper(s)[0][:, None]

    def derivative(self, s) -> np.ndarray:
        """``dD/ds`` at arc lengths ``s``: (m, 3)."""
        return self._on_support(s, self._derivative_inside)

    def _derivative_inside(self, s: np.ndarray) -> np.ndarray:
        t = self._tangent(s)
        k = self._curvature(s)
        raw = np.zeros((s.size, 3))
        draw = np.zeros((s.size, 3))
        for s0, w, a, n in self.bumps:
            phi, dphi = _bump((s - s0) / w)
            tn, kn = t @ n, k @ n
            across = n - tn[:, None] * t
            d_across = -(kn[:, None] * t + tn[:, None] * k)
            raw += (a * phi)[:, None] * across
            draw += (a * dphi / w)[:, None] * across + (a * phi)[:, None] * d_across
        tau, dtau = self._taper(s)
        return dtau[:, None] * raw + tau[:, None] * draw
