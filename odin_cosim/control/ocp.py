"""The NMPC optimal control problems, formulated once in CasADi.

Two formulations share this module:

* :func:`build_tracking_ocp` (our controller): decision variables are the 8
  thruster forces within their limits; multiple shooting with RK4; the
  reference previewed over the horizon; terminal cost from the discrete LQR at
  hover; obstacle constraints on the predicted hull clearance as exact-penalty
  soft constraints (one non-negative slack per stage, L1 + small L2 penalty).
* :func:`build_paper_ocp` (the published algorithm): decision variables are the
  generalized forces tau with the paper's bounds; implicit trapezoidal
  discretization (MATLAB nlmpc's default for a continuous state function);
  one reference point held over the horizon; a penalty on the change of tau
  (nlmpc's default rate weight 0.1); no obstacle constraint.

Both return an :class:`NLPProblem` whose variable vector is ``w`` and whose
parameter vector is assembled by :meth:`NLPProblem.pack`.  Solvers
(:mod:`odin_cosim.control.solvers`) only see the NLP.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from odin_cosim.model.dynamics import (
    N_CURRENT,
    N_PARAMS,
    N_STATES,
    N_THRUSTERS,
    ode_disturbed_function,
    ode_function,
    ode_tau_function,
    rk4_function,
)
from odin_cosim.control.ocp_settings import OCPSettings

__all__ = ["OCPSettings", "NLPProblem", "build_tracking_ocp", "build_paper_ocp", "MAX_OBSTACLES", "FAR_AWAY"]

MAX_OBSTACLES = OCPSettings.obstacle_slots
"""Obstacles the tracking OCP constrains at once by default (the nearest are chosen; see ``OCPSettings.obstacle_slots``)."""
FAR_AWAY = 1.0e4
"""Centre coordinate of an unused obstacle slot (its constraint never binds)."""


@dataclass
class NLPProblem:
    """A parametric NLP ``min f(w, p) s.t. lbg <= g(w, p) <= ubg, lbw <= w <= ubw``.

    Attributes
    ----------
    nlp : dict
        ``{"x": w, "p": p, "f": f, "g": g}`` with CasADi SX expressions.
    lbw, ubw, lbg, ubg : numpy.ndarray
        Bounds.
    layout : dict
        Slices of ``w`` and ``p`` by name.
    n_intervals, n_controls : int
        Horizon and number of free control moves.
    n_input : int
        Size of one control move (8 thrusts or 6 tau components).
    """

    nlp: dict
    lbw: np.ndarray
    ubw: np.ndarray
    lbg: np.ndarray
    ubg: np.ndarray
    layout: dict
    n_intervals: int
    n_controls: int
    n_input: int

    _fingerprint: str | None = field(default=None, init=False, repr=False, compare=False)

    def fingerprint(self) -> str:
        """SHA-256 of everything that defines the NLP: expressions, bounds, layout (computed once)."""
        if self._fingerprint is None:
            fn = ca.Function("nlp", [self.nlp["x"], self.nlp["p"]], [self.nlp["f"], self.nlp["g"]])
            h = hashlib.sha256(fn.serialize().encode())
            for a in (self.lbw, self.ubw, self.lbg, self.ubg):
                h.update(np.ascontiguousarray(a, dtype=float).tobytes())
            h.update(repr((self.layout, self.n_intervals, self.n_controls, self.n_input)).encode())
            self._fingerprint = h.hexdigest()
        return self._fingerprint

    _sizes: tuple | None = field(default=None, init=False, repr=False, compare=False)

    def _size_of(self, which: int) -> int:
        if self._sizes is None:  # asked at every control update: CasADi is asked once
            self._sizes = (int(self.nlp["x"].numel()), int(self.nlp["p"].numel()))
        return self._sizes[which]

    @property
    def n_w(self) -> int:
        """Number of decision variables."""
        return self._size_of(0)

    @property
    def n_p(self) -> int:
        """Number of parameters."""
        return self._size_of(1)

    @property
    def obstacle_slots(self) -> int:
        """Obstacles the problem's parameters hold (the ``radii`` block; 0 without one)."""
        sl = self.layout["p"].get("radii")
        return 0 if sl is None else sl.stop - sl.start

    def pack(self, **values) -> np.ndarray:
        """Parameter vector from named blocks (see ``layout["p"]``)."""
        out = np.zeros(self.n_p)
        for name, sl in self.layout["p"].items():
            if name not in values:
                raise ValueError(f"parameter block {name!r} is missing")
            out[sl] = np.asarray(values[name], dtype=float).ravel()
        return out

    def states(self, w) -> np.ndarray:
        """Predicted states (N+1, 12) from a solution vector."""
        return np.asarray(w)[self.layout["w"]["X"]].reshape((self.n_intervals + 1, N_STATES))

    def controls(self, w) -> np.ndarray:
        """Free control moves (n_controls, n_input) from a solution vector."""
        return np.asarray(w)[self.layout["w"]["U"]].reshape((self.n_controls, self.n_input))

    def shifted(self, w) -> np.ndarray:
        """Warm start: the solution shifted one interval, last entries repeated."""
        w = np.asarray(w, dtype=float)
        out = w.copy()
        lay = self.layout["w"]
        for name, width in (("X", N_STATES), ("U", self.n_input), ("S", 1)):
            block = lay.get(name)
            if block is None:
                continue
            # rows 1.. moved up one row; the last row, repeated, is already the copy's
            out[block.start : block.stop - width] = w[block.start + width : block.stop]
        return out


def _blocks(sizes: list[tuple[str, int]]) -> dict[str, slice]:
    layout, start = {}, 0
    for name, size in sizes:
        layout[name] = slice(start, start + size)
        start += size
    return layout


def _validate(settings: OCPSettings) -> None:
    if not settings.sample_time > 0:
        raise ValueError(f"sample_time={settings.sample_time!r} must be > 0")
    if not settings.horizon >= settings.control_horizon >= 1:
        raise ValueError(
            f"horizon={settings.horizon!r} >= control_horizon={settings.control_horizon!r} >= 1 must hold"
        )
    if not settings.thrust_limit > 0:
        raise ValueError(f"thrust_limit={settings.thrust_limit!r} must be > 0")
    slots = settings.obstacle_slots
    if isinstance(slots, bool) or not isinstance(slots, (int, np.integer)) or slots < 1:
        raise ValueError(f"obstacle_slots={slots!r} must be an integer >= 1")


def build_tracking_ocp(settings: OCPSettings) -> NLPProblem:
    """Our NMPC: thruster forces, RK4 multiple shooting, soft hull-clearance constraints.

    Variables ``w = [X (N+1)x12, U n_c x 8, S N]`` (row-major blocks).
    Parameters: ``x0`` (12), ``ref`` ((N+1) x 6 poses), ``x_terminal`` (12, the
    terminal target incl. velocity), ``u_ref`` (8, hover thrust), ``u_prev`` (8),
    ``centers`` (obstacle_slots x 3), ``radii`` (obstacle_slots), ``v_c`` (3),
    ``params`` (vehicle model parameters) and, with ``settings.offset_free``, ``tau_d`` (6, the
    estimated generalized body force disturbance, added to ``E u`` over the whole horizon).
    """
    _validate(settings)
    n, n_c = settings.horizon, settings.control_horizon
    nx, nu, m = N_STATES, N_THRUSTERS, int(settings.obstacle_slots)
    w_layout = _blocks([("X", (n + 1) * nx), ("U", n_c * nu), ("S", n)])
    p_layout = _blocks(
        [
            ("x0", nx),
            ("ref", (n + 1) * 6),
            ("x_terminal", nx),
            ("u_ref", nu),
            ("u_prev", nu),
            ("centers", m * 3),
            ("radii", m),
            ("v_c", N_CURRENT),
            ("params", N_PARAMS),
        ]
        + ([("tau_d", 6)] if settings.offset_free else [])
    )
    w = ca.SX.sym("w", w_layout["S"].stop)
    p = ca.SX.sym("p", max(sl.stop for sl in p_layout.values()))
    X = ca.reshape(w[w_layout["X"]], nx, n + 1)
    U = ca.reshape(w[w_layout["U"]], nu, n_c)
    S = w[w_layout["S"]]
    x0 = p[p_layout["x0"]]
    ref = ca.reshape(p[p_layout["ref"]], 6, n + 1)
    x_term = p[p_layout["x_terminal"]]
    u_ref = p[p_layout["u_ref"]]
    u_prev = p[p_layout["u_prev"]]
    centers = ca.reshape(p[p_layout["centers"]], 3, m)
    radii = p[p_layout["radii"]]
    v_c = p[p_layout["v_c"]]
    params = p[p_layout["params"]]

    if settings.offset_free:
        tau_d = p[p_layout["tau_d"]]
        disturbed = rk4_function(ode_disturbed_function(saturate=False), nu + 6)
        step = lambda x_k, u_k, v, par, dt: disturbed(x_k, ca.vertcat(u_k, tau_d), v, par, dt)  # noqa: E731
    else:
        step = rk4_function(ode_function(saturate=False), nu)
    h = settings.sample_time / settings.rk4_substeps
    q = ca.DM(np.diag([settings.position_weight] * 3 + [settings.angle_weight] * 3))
    p_term = settings.terminal_weight
    if p_term is None:
        p_term = np.diag([settings.position_weight] * 3 + [settings.angle_weight] * 3 + [0.0] * 6)
    p_term = ca.DM(np.asarray(p_term))
    required = settings.d_safe + settings.clearance_margin

    cost = 0
    g, lbg, ubg = [X[:, 0] - x0], [0.0] * nx, [0.0] * nx
    u_last = u_prev
    for k in range(n):
        u_k = U[:, min(k, n_c - 1)]
        x_next = X[:, k]
        for _ in range(settings.rk4_substeps):
            x_next = step(x_next, u_k, v_c, params, h)
        g.append(X[:, k + 1] - x_next)
        lbg += [0.0] * nx
        ubg += [0.0] * nx
        e = X[0:6, k + 1] - ref[:, k + 1]
        du = u_k - u_last
        cost += ca.bilin(q, e, e) + settings.input_weight * ca.sumsqr(u_k - u_ref)
        cost += settings.rate_weight * ca.sumsqr(du)
        u_last = u_k
        cost += settings.slack_l1 * S[k] + settings.slack_l2 * S[k] ** 2
        if settings.obstacle_constraints:
            pos = X[0:3, k + 1]
            for j in range(m):
                dist = ca.sqrt(ca.sumsqr(pos - centers[:, j]) + 1e-9)
                g.append(dist - radii[j] - settings.vehicle_radius - required + S[k])
                lbg.append(0.0)
                ubg.append(ca.inf)
    e_n = X[:, n] - x_term
    cost += ca.bilin(p_term, e_n, e_n)

    lbw = np.full(w.numel(), -np.inf)
    ubw = np.full(w.numel(), np.inf)
    lbw[w_layout["U"]] = -settings.thrust_limit
    ubw[w_layout["U"]] = settings.thrust_limit
    lbw[w_layout["S"]] = 0.0
    return NLPProblem(
        nlp={"x": w, "p": p, "f": cost, "g": ca.vertcat(*g)},
        lbw=lbw,
        ubw=ubw,
        lbg=np.array(lbg, dtype=float),
        ubg=np.array(ubg, dtype=float),
        layout={"w": w_layout, "p": p_layout},
        n_intervals=n,
        n_controls=n_c,
        n_input=nu,
    )


def build_paper_ocp(
    *,
    sample_time: float = 0.1,
    horizon: int = 15,
    control_horizon: int = 10,
    output_weights=(5.0, 5.0, 5.0, 1.0, 1.0, 1.0),
    rate_weight: float = 0.1,
    tau_limit: float | None = None,
) -> NLPProblem:
    """The published nlmpc problem (``docs/published-method.md``), flaws included.

    Variables ``w = [X (N+1)x12, U n_c x 6]``; parameters ``x0`` (12), ``ref``
    (6, one point held over the horizon), ``u_prev`` (6), ``v_c`` (3), ``params``.
    """
    if not horizon >= control_horizon >= 1:
        raise ValueError(f"horizon={horizon!r} >= control_horizon={control_horizon!r} >= 1 must hold")
    if tau_limit is not None and not tau_limit > 0:
        raise ValueError(f"tau_limit={tau_limit!r} must be > 0")
    n, n_c, nx, nu = horizon, control_horizon, N_STATES, 6
    w_layout = _blocks([("X", (n + 1) * nx), ("U", n_c * nu)])
    p_layout = _blocks([("x0", nx), ("ref", 6), ("u_prev", nu), ("v_c", N_CURRENT), ("params", N_PARAMS)])
    w = ca.SX.sym("w", w_layout["U"].stop)
    p = ca.SX.sym("p", p_layout["params"].stop)
    X = ca.reshape(w[w_layout["X"]], nx, n + 1)
    U = ca.reshape(w[w_layout["U"]], nu, n_c)
    x0, ref = p[p_layout["x0"]], p[p_layout["ref"]]
    u_prev, v_c, params = p[p_layout["u_prev"]], p[p_layout["v_c"]], p[p_layout["params"]]
    f = ode_tau_function()
    q = ca.DM(np.diag(np.asarray(output_weights, dtype=float)))
    cost = 0
    g = [X[:, 0] - x0]
    u_last = u_prev
    for k in range(n):
        u_k = U[:, min(k, n_c - 1)]
        f_k = f(X[:, k], u_k, v_c, params)
        f_next = f(X[:, k + 1], u_k, v_c, params)
        g.append(X[:, k + 1] - X[:, k] - sample_time / 2 * (f_k + f_next))
        e = X[0:6, k + 1] - ref
        cost += ca.bilin(q, e, e) + rate_weight * ca.sumsqr(u_k - u_last)
        u_last = u_k
    lbw = np.full(w.numel(), -np.inf)
    ubw = np.full(w.numel(), np.inf)
    if tau_limit is not None:
        lbw[w_layout["U"]] = -tau_limit
        ubw[w_layout["U"]] = tau_limit
    n_g = nx * (n + 1)
    return NLPProblem(
        nlp={"x": w, "p": p, "f": cost, "g": ca.vertcat(*g)},
        lbw=lbw,
        ubw=ubw,
        lbg=np.zeros(n_g),
        ubg=np.zeros(n_g),
        layout={"w": w_layout, "p": p_layout},
        n_intervals=n,
        n_controls=n_c,
        n_input=nu,
    )
