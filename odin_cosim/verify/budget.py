"""The closed-loop runs one property's search has spent: :class:`Budget`.

Kept by the hypothesis search (:mod:`odin_cosim.verify.search`) and by the
optimizers (:mod:`odin_cosim.verify.optimize`) alike, and read by the search's
shared cache of runs, which refuses a new run once a falsified property's
shrinking has spent its share.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["Budget"]


@dataclass
class Budget:
    """Closed-loop runs of one property's search."""

    examples: int = 0
    """Examples evaluated until the property was falsified (a run taken from the cache counts too)."""
    shrink_runs: int = 0
    """New closed loops run while shrinking a falsifying example."""
    failed: bool = False
    """Whether the property has been falsified (from then on, runs are shrink runs)."""
