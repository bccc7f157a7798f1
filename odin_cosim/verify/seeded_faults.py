"""The seeded faults: weakened controllers the verification must catch.

One table read by the verification tests (``verification/test_verify_cli.py``,
each fault through ``odin-cosim verify --config`` in the quick profile) and by
the falsification benchmark (:mod:`odin_cosim.verify.falsification_bench`,
each fault x 10 seeds x each method, counting simulations to falsify).
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass

__all__ = ["SeededFault", "SEEDED_FAULTS"]


@dataclass(frozen=True)
class SeededFault:
    """A weakened controller and the property that must catch it."""

    label: str
    """Short name (test id, bench row)."""
    config_text: str
    """The body of the ``[controller]`` table of a ``--config`` file (TOML)."""
    prop: str
    """The property the fault falsifies."""
    seed: int
    """Seed of the tests' hypothesis search."""
    examples: int
    """Examples per property of the tests' search: the fewest that still falsify with ``seed``."""

    @property
    def controller(self) -> dict:
        """The ``[controller]`` table as a dict."""
        return tomllib.loads(self.config_text)


SEEDED_FAULTS = (
    # Seed and budget of the tests are the fewest examples that still falsify: the properties that hold run
    # every example they are given (closed loops of up to ~100 s), and the falsified one adds the quick
    # profile's shrink runs.  Found by running the search seed by seed with 2 examples: without APF and
    # constraints (and so without the reference's detour) seed 0's field collides (safety margin -0.84 m); with
    # d_safe = 0 the controller lets the vehicle's bounding sphere touch, and seed 1's field brings a thruster
    # pod 0.028 m inside the 0.2 m requirement; with a 0.05 N thrust limit the first (simplest) field misses
    # the goal.
    SeededFault("no-avoidance", "apf = false\nobstacle_constraints = false\n", "safety", 0, 2),
    SeededFault("zero-margin", "d_safe = 0.0\n", "safety", 1, 2),
    SeededFault("thrust-too-small", "thrust_limit = 0.05\n", "tracking", 0, 1),
)
"""The seeded faults, in test and bench order."""
