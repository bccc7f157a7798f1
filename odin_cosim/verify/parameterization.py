"""A fixed parameterization of the verification's scenario space: a scenario is a pure function of u in [0, 1]^D.

The optimizers of :mod:`odin_cosim.verify.optimize` search over vectors,
not over hypothesis' choice sequences.  :class:`VectorDraws` is a source of
draws (the interface of :mod:`odin_cosim.scenario.fields`) that takes every
value from a coordinate of ``u``, and :class:`ScenarioSpace` hands it to the
same builder as the hypothesis strategy
(:func:`odin_cosim.verify.strategies.build_scenario`), so both search the
same space with the same validation.

The coordinates are laid out in fixed blocks, one per part of a scenario
(:data:`~odin_cosim.verify.strategies.BLOCK_SIZES`): the plant preset, the
path (waypoint count, then the waypoints), the start offset, the obstacle
count, then one block per obstacle slot (three placement tries of four
values), the path speed, the current, the mismatch.  A coordinate therefore
means the same thing in every vector (the k-th obstacle's radius is always
the same coordinate, whatever the path): what an optimizer learns about a
coordinate stays true when another part changes.  Coordinates a scenario
does not use (the waypoints beyond its count, the obstacles beyond its
count, an absent current) are ignored.

How a coordinate becomes a value: ``uniform(low, high)`` is
``low + u (high - low)``; ``integer(low, high)`` and ``choice`` split [0, 1]
into equal cells (u = 1 is the last); ``boolean`` is ``u >= 0.5``.  Each
draw records the coordinate's *simplest* value (what hypothesis shrinks
toward: 0 inside a range, else its low end; the first choice; False), so a
minimizer can move coordinates there.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from odin_cosim.scenario.requirements import Requirements
from odin_cosim.verify.strategies import BLOCK_SIZES, FieldSettings, build_scenario

__all__ = ["Block", "layout", "VectorDraws", "ScenarioSpace"]


@dataclass(frozen=True)
class Block:
    """Where one part of a scenario takes its coordinates."""

    offset: int
    """First coordinate of the block's first item."""
    size: int
    """Coordinates of one item."""
    items: int = 1
    """Items (obstacle slots; 1 for every other part)."""


def layout(settings: FieldSettings | None = None) -> dict[str, Block]:
    """The blocks of the vector for ``settings``, in draw order; the dimension D is the end of the last one."""
    cfg = settings or FieldSettings()
    blocks, offset = {}, 0
    for name, size_of in BLOCK_SIZES.items():
        items = max(cfg.max_obstacles, 1) if name == "obstacle" else 1
        blocks[name] = Block(offset, size_of(cfg), items)
        offset += blocks[name].size * items
    return blocks


class VectorDraws:
    """Draws taken from the coordinates of a vector ``u`` in [0, 1]^D, block by block.

    Parameters
    ----------
    u : (D,) array
        Values in [0, 1] (clipped).
    blocks : dict of Block
        From :func:`layout`.

    Attributes
    ----------
    simplest : dict
        Coordinate index to the value that makes its draw simplest, for every coordinate drawn.
    """

    def __init__(self, u, blocks: dict[str, Block]) -> None:
        self.u = np.clip(np.asarray(u, dtype=float), 0.0, 1.0)
        self.blocks = blocks
        dimension = max(b.offset + b.size * b.items for b in blocks.values())
        if self.u.shape != (dimension,):
            raise ValueError(f"u has shape {self.u.shape}; this space has dimension {dimension}")
        self.simplest: dict[int, float] = {}
        self._next, self._end, self._block = 0, 0, None

    def begin(self, block: str, item: int = 0) -> None:
        """Take the next draws from item ``item`` of ``block``."""
        where = self.blocks[block]
        if not 0 <= item < where.items:
            raise ValueError(f"{block} item {item} is outside the layout's {where.items}")
        self._next = where.offset + item * where.size
        self._end = self._next + where.size
        self._block = block

    def _take(self, simplest: float) -> float:
        if self._next >= self._end:
            raise ValueError(f"the scenario drew more values in block {self._block!r} than its layout holds")
        index = self._next
        self._next += 1
        self.simplest[index] = simplest
        return float(self.u[index])

    def uniform(self, low: float, high: float) -> float:
        """One float in ``[low, high]``."""
        simplest = (0.0 - low) / (high - low) if low < 0.0 < high else 0.0
        return low + self._take(simplest) * (high - low)

    def uniforms(self, low: float, high: float, size: int) -> np.ndarray:
        """``size`` floats in ``[low, high]``."""
        return np.array([self.uniform(low, high) for _ in range(size)])

    def integer(self, low: int, high: int) -> int:
        """One integer in ``[low, high]`` (both included)."""
        cells = high - low + 1
        return low + min(int(math.floor(self._take(0.0) * cells)), cells - 1)

    def choice(self, options: Sequence):
        """One of ``options``."""
        return options[min(int(math.floor(self._take(0.0) * len(options))), len(options) - 1)]

    def boolean(self) -> bool:
        """True when the coordinate is at least 0.5."""
        return self._take(0.0) >= 0.5


@dataclass(frozen=True)
class ScenarioSpace:
    """The verification's scenario space as a function of u in [0, 1]^D (``[controller]`` and plant fixed)."""

    controller: dict | None = None
    """``[controller]`` table of every scenario."""
    vehicle: str | None = None
    """Plant preset of every scenario; None draws it (the first coordinate)."""
    settings: FieldSettings = FieldSettings()
    """The space's shape (as for the hypothesis strategy)."""
    requirements: Requirements | None = None
    """Written into each scenario's ``[requirements]`` table."""

    @property
    def blocks(self) -> dict[str, Block]:
        """The coordinate layout."""
        return layout(self.settings)

    @property
    def dimension(self) -> int:
        """D, the number of coordinates."""
        return max(b.offset + b.size * b.items for b in self.blocks.values())

    def draw(self, u) -> tuple[object, dict[int, float]]:
        """The scenario of ``u`` and, for each coordinate it used, that coordinate's simplest value."""
        draws = VectorDraws(u, self.blocks)
        scenario = build_scenario(
            draws, self.controller, vehicle=self.vehicle, settings=self.settings, requirements=self.requirements,
            source="<optimizer example>",
        )
        return scenario, draws.simplest

    def scenario(self, u):
        """The scenario of ``u`` (a pure function: the same u, the same scenario)."""
        return self.draw(u)[0]
