"""The seeds of a scenario's world: one rule for every table that draws random numbers.

A world table (``[navigation]``, ``[perception]``, ``[disturbance]``, the drawn
``[[faults]]``) takes its own ``seed`` when given, else :func:`content_seed`, a
seed derived from the scenario's content, so that the same scenario gives the
same noise in any process and on any number of workers.
"""

from __future__ import annotations

import hashlib
import json

import numpy as np

__all__ = ["WORLD_STREAMS", "content_seed", "world_seed_sequence"]

WORLD_STREAMS = {"navigation": 1, "perception": 2, "disturbance": 3, "faults": 4}
"""The random stream of each world table (one SeedSequence entry, so that the streams never share numbers)."""


def content_seed(scenario) -> int:
    """The default noise seed of a scenario: 63 bits of the SHA-256 of its content.

    The same scenario gives the same seed in any process (never Python's ``hash()``).  Left out:
    the world tables' own seeds, the name (a renamed copy, e.g. a written counterexample, meets the
    same noise) and the ``[controller]`` table (two controllers on one scenario meet the same
    noise).  One rule for every world table: navigation, perception, disturbance and faults.
    """
    data = scenario.to_dict()
    data.pop("name", None)
    data.pop("controller", None)
    for table in ("navigation", "disturbance", "perception"):
        if table in data:
            data[table] = {k: v for k, v in data[table].items() if k != "seed"}
    text = json.dumps(data, sort_keys=True, default=repr)
    return int.from_bytes(hashlib.sha256(text.encode()).digest()[:8], "big") >> 1


def world_seed_sequence(scenario, stream: str, seed: int | None = None) -> np.random.SeedSequence:
    """The SeedSequence of one world table's randomness in ``scenario``.

    ``SeedSequence([seed, stream])`` with the table's own ``seed``, or :func:`content_seed`
    without one; the stream (:data:`WORLD_STREAMS`) keeps the tables' numbers apart.

    Parameters
    ----------
    scenario : Scenario
        The run's scenario.
    stream : str
        A key of :data:`WORLD_STREAMS`.
    seed : int, optional
        The table's own seed.
    """
    code = WORLD_STREAMS[stream]
    return np.random.SeedSequence([int(content_seed(scenario) if seed is None else seed), code])
