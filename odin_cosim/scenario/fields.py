"""The random-field generator: paths, obstacle fields, currents and plant/model mismatches.

Three callers draw scenarios from here, each from its own source of random
numbers: the verification's hypothesis strategies
(:mod:`odin_cosim.verify.strategies`, :class:`HypothesisDraws`), the seeded
campaign fields (:mod:`odin_cosim.verify.campaign.fields`, :class:`NumpyDraws`
on a generator seeded from ``(seed, index)``) and the bench's suite
(:mod:`odin_cosim.cosim.bench`, :class:`NumpyDraws` on one seeded generator).

The space (defaults in :class:`odin_cosim.verify.strategies.FieldSettings`, the
campaign's ``[fields]`` table in
:class:`odin_cosim.verify.campaign.fields.RandomFieldSettings`):

* a path of a few waypoints (:func:`draw_path`): each one drawn in a cube,
  consecutive waypoints at least a minimum leg apart (a short leg is pushed
  out along its direction); the first at the origin or drawn too;
* obstacles *near the path*, so they matter (:func:`beside_path`): a sphere
  centred at a point of the waypoint polyline, offset sideways by at most its
  radius plus the hull radius plus 0.3 m, so most of them block the straight
  line.  A candidate is kept only if it leaves the start and the goal free by
  a margin and leaves a passage to every obstacle placed before
  (:func:`admissible`); otherwise it is drawn again, a bounded number of times;
* an ocean current (:func:`current_velocity`) of a drawn heading and a drawn
  share of the strongest current the thrusters can hold while the vehicle
  makes its path speed against it
  (:func:`odin_cosim.verify.currents.current_bound`);
* a plant/model mismatch (:func:`mismatch_parameters`): the plant's mass
  (buoyancy with it, so it stays neutrally buoyant), added mass and damping
  scaled by drawn factors.

The bench draws a narrower space of its own through the same sources and the
same admissibility test: three waypoints a random walk of 3.5 m legs apart,
spheres around points of the legs (see :func:`odin_cosim.cosim.bench.suite_scenarios`).

The verification's optimizers draw through a third source,
:class:`odin_cosim.verify.parameterization.VectorDraws`: each value is a
coordinate of a vector in [0, 1]^D.  The builders call ``draws.begin(block,
item)`` where a part of the scenario starts (the path, the k-th obstacle, the
current, ...): a no-op for the two sources here, the place of that part's
coordinates for the vector.

Every value written into a scenario table is rounded (positions to 1 mm), so
a table read back from its TOML file is the table drawn.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from odin_cosim.model.geometry import VehicleShape
from odin_cosim.model.parameters import PRESETS

KEEP_CLEAR_RADIUS = VehicleShape.of().bounding_radius
"""The whole vehicle's bounding sphere (hull and thruster pods, m): endpoints clear obstacles by their margin beyond it."""

__all__ = [
    "NumpyDraws",
    "HypothesisDraws",
    "LATERAL_MARGIN_M",
    "polyline",
    "point_on",
    "unit_or_x",
    "draw_path",
    "beside_path",
    "admissible",
    "current_velocity",
    "mismatch_parameters",
]

LATERAL_MARGIN_M = 0.3
"""How far beyond touching the path (radius plus hull radius) an obstacle's centre may lie sideways (m)."""


class NumpyDraws:
    """Random numbers from a :class:`numpy.random.Generator` (seeded: the same seed, the same draws).

    Parameters
    ----------
    rng : numpy.random.Generator
    """

    def __init__(self, rng: np.random.Generator) -> None:
        self.rng = rng

    def uniform(self, low: float, high: float) -> float:
        """One float in ``[low, high)``."""
        return float(self.rng.uniform(low, high))

    def uniforms(self, low: float, high: float, size: int) -> np.ndarray:
        """``size`` floats in ``[low, high)``."""
        return self.rng.uniform(low, high, size)

    def integer(self, low: int, high: int) -> int:
        """One integer in ``[low, high]`` (both included)."""
        return int(self.rng.integers(low, high + 1))

    def choice(self, options: Sequence):
        """One of ``options``, uniformly."""
        return options[int(self.rng.integers(len(options)))]

    def normals(self, size: int) -> np.ndarray:
        """``size`` standard normal floats."""
        return self.rng.normal(size=size)

    def begin(self, block: str, item: int = 0) -> None:
        """Mark where the draws of a part of the scenario begin (no effect on a generator's stream)."""


class HypothesisDraws:
    """Random numbers drawn from hypothesis inside a ``@st.composite`` strategy (they shrink).

    Parameters
    ----------
    draw : callable
        The ``draw`` of a composite strategy.
    """

    def __init__(self, draw) -> None:
        from hypothesis import strategies as st

        self._draw = draw
        self._st = st

    def uniform(self, low: float, high: float) -> float:
        """One float in ``[low, high]`` (shrinks toward ``low``, or 0 inside the range)."""
        return self._draw(self._st.floats(low, high))

    def uniforms(self, low: float, high: float, size: int) -> np.ndarray:
        """``size`` floats in ``[low, high]``."""
        coordinate = self._st.floats(low, high, allow_nan=False, allow_infinity=False)
        return np.array([self._draw(coordinate) for _ in range(size)])

    def integer(self, low: int, high: int) -> int:
        """One integer in ``[low, high]`` (both included)."""
        return self._draw(self._st.integers(low, high))

    def choice(self, options: Sequence):
        """One of ``options`` (shrinks toward the first)."""
        return self._draw(self._st.sampled_from(options))

    def boolean(self) -> bool:
        """True or False (shrinks toward False)."""
        return self._draw(self._st.booleans())

    def begin(self, block: str, item: int = 0) -> None:
        """Mark where the draws of a part of the scenario begin (draws nothing: hypothesis' choices are unchanged)."""


def polyline(waypoints: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The legs' lengths and the arc length at each waypoint (from 0) of a waypoint polyline."""
    legs = np.linalg.norm(np.diff(waypoints, axis=0), axis=1)
    return legs, np.concatenate([[0.0], np.cumsum(legs)])


def point_on(waypoints: np.ndarray, s: float) -> tuple[np.ndarray, np.ndarray]:
    """The point at arc length ``s`` of the polyline and the unit direction of its leg."""
    legs, cum = polyline(waypoints)
    i = int(np.clip(np.searchsorted(cum, s, side="right") - 1, 0, len(legs) - 1))
    direction = (waypoints[i + 1] - waypoints[i]) / legs[i]
    return waypoints[i] + direction * (s - cum[i]), direction


def unit_or_x(vector: np.ndarray) -> np.ndarray:
    """``vector`` scaled to length 1, or +x when it has (almost) none."""
    norm = np.linalg.norm(vector)
    return vector / norm if norm > 1e-9 else np.array([1.0, 0.0, 0.0])


def draw_path(
    draws,
    count: int,
    first: np.ndarray,
    box_m: float,
    min_leg_m: float,
    *,
    centre: np.ndarray | None = None,
    keep_legs_after_rounding: bool = False,
) -> np.ndarray:
    """``count`` waypoints from ``first``: each next one drawn in a cube, legs at least ``min_leg_m``.

    Parameters
    ----------
    draws : NumpyDraws or HypothesisDraws
    count : int
        Waypoints, ``first`` included.
    first : (3,) array
        The first waypoint (rounded to 1 mm here).
    box_m : float
        Half-width of the cube (m).
    min_leg_m : float
        Shortest leg (m): a shorter one is pushed out along its direction (or +x).
    centre : (3,) array, optional
        Centre of the cube; default the origin.
    keep_legs_after_rounding : bool
        Lengthen a leg by 1 % where rounding to 1 mm made it shorter than ``min_leg_m`` by more than 1 mm.

    Returns
    -------
    (count, 3) array
    """
    points = [np.round(first, 3)]
    for _ in range(count - 1):
        drawn = draws.uniforms(-box_m, box_m, 3)
        nxt = drawn if centre is None else centre + drawn
        if np.linalg.norm(nxt - points[-1]) < min_leg_m:
            nxt = points[-1] + unit_or_x(nxt - points[-1]) * min_leg_m
        nxt = np.round(nxt, 3)
        if keep_legs_after_rounding and np.linalg.norm(nxt - points[-1]) < min_leg_m - 1e-3:
            nxt = np.round(points[-1] + (nxt - points[-1]) * 1.01, 3)
        points.append(nxt)
    return np.array(points)


def beside_path(waypoints: np.ndarray, s: float, lateral: float, angle: float) -> np.ndarray:
    """The point ``lateral`` metres beside the polyline at arc length ``s``, at ``angle`` around its leg (1 mm)."""
    point, direction = point_on(waypoints, s)
    helper = np.array([0.0, 0.0, 1.0]) if abs(direction[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    e1 = np.cross(direction, helper)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(direction, e1)
    return np.round(point + lateral * (np.cos(angle) * e1 + np.sin(angle) * e2), 3)


def admissible(center: np.ndarray, radius: float, keep_free, placed, endpoint_clearance_m: float, passage_m: float) -> bool:
    """Whether an obstacle leaves every point of ``keep_free`` and a passage to every ``placed`` one.

    Parameters
    ----------
    center : (3,) array
    radius : float
    keep_free : sequence of (3,) arrays
        Points (start, goal) the whole vehicle (its bounding sphere) must clear by ``endpoint_clearance_m``.
    placed : sequence of (center, radius)
        Obstacles already in the field.
    endpoint_clearance_m : float
        Vehicle clearance from each point of ``keep_free`` (m).
    passage_m : float
        Smallest gap between two obstacle surfaces (m).
    """
    need = radius + KEEP_CLEAR_RADIUS + endpoint_clearance_m
    if any(np.linalg.norm(center - p) < need for p in keep_free):
        return False
    return not any(np.linalg.norm(center - c) - radius - r < passage_m for c, r in placed)


def current_velocity(heading: float, magnitude: float) -> list[float]:
    """A horizontal current of ``magnitude`` m/s toward ``heading`` (rad from +x), to 0.1 mm/s."""
    return [round(magnitude * math.cos(heading), 4), round(magnitude * math.sin(heading), 4), 0.0]


def mismatch_parameters(vehicle: str, mass: float, added: float, damping: float, *, drop_zero: bool = False) -> dict[str, float]:
    """The ``vehicle_parameters`` of a plant whose mass, added mass and damping differ from the preset's.

    Parameters
    ----------
    vehicle : str
        The preset.
    mass, added, damping : float
        Factors of the mass (and buoyancy: the plant stays neutrally buoyant), the added
        masses and the linear and quadratic damping.
    drop_zero : bool
        Leave out the parameters the preset has at 0 (a factor does not change them).

    Returns
    -------
    dict
        Parameter name to value, rounded to 6 decimals.
    """
    base = PRESETS[vehicle]
    out = {"mass": base.mass * mass, "buoyancy": base.buoyancy * mass}
    for axis in ("x", "y", "z"):
        out[f"added_mass_{axis}"] = getattr(base, f"added_mass_{axis}") * added
    for axis in ("x", "y", "z", "roll", "pitch", "yaw"):
        out[f"damping_linear_{axis}"] = getattr(base, f"damping_linear_{axis}") * damping
        out[f"damping_quadratic_{axis}"] = getattr(base, f"damping_quadratic_{axis}") * damping
    return {k: round(float(v), 6) for k, v in out.items() if not drop_zero or getattr(base, k) != 0}
