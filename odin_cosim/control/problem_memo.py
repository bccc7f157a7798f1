"""What a process needs of a tracking OCP it has built before, kept on disk: its NLP is built only when asked.

A controller needs of its :class:`~odin_cosim.control.ocp.NLPProblem` the bounds, the
layout, the sizes and the fingerprint (the fast solver's compiled library is found by
it); the CasADi expressions are needed only to generate that library (once per machine),
for an IPOPT rescue or the controller FMU's export.  Building the expressions and
serializing them for the fingerprint costs 80-90 ms per problem shape and process, paid
by every campaign worker for each shape it meets (10 shapes in the default fields: about
0.9 s per worker).  :func:`tracking_problem` keeps those facts in the solver cache
(``problems/KEY.npz``) the first time and hands later processes a
:class:`DeferredNLPProblem` with the same facts, whose ``nlp`` is built on first use.

The key is the SHA-256 of every field of the settings, the terminal weight's bytes, the
source of the whole ``odin_cosim`` package and the CasADi and NumPy versions: a change to
any of them makes a new entry.  A file that cannot be read is ignored (the problem is
built as without it).
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import io
import json
import logging
from collections.abc import Callable
from pathlib import Path

import numpy as np

from odin_cosim.caches import mark_used
from odin_cosim.control.codegen_cache import cache_root
from odin_cosim.control.ocp import NLPProblem
from odin_cosim.files import atomic_write_bytes

__all__ = ["DeferredNLPProblem", "tracking_problem", "PROBLEMS_DIR"]

LOG = logging.getLogger(__name__)

PROBLEMS_DIR = "problems"
"""The folder of the kept problems in the solver cache (:func:`~odin_cosim.control.codegen_cache.cache_root`)."""


class DeferredNLPProblem(NLPProblem):
    """An :class:`~odin_cosim.control.ocp.NLPProblem` whose ``nlp`` is built the first time it is read.

    Parameters
    ----------
    build : callable
        Returns the problem itself (:func:`~odin_cosim.control.ocp.build_tracking_ocp` of its settings).
    facts : dict
        Bounds, layout, sizes, dimensions and fingerprint, as :func:`tracking_problem` keeps them.
    """

    def __init__(self, build: Callable[[], NLPProblem], facts: dict) -> None:
        self._build = build
        self._built_nlp = None
        super().__init__(
            nlp=None, lbw=facts["lbw"], ubw=facts["ubw"], lbg=facts["lbg"], ubg=facts["ubg"], layout=facts["layout"],
            n_intervals=facts["n_intervals"], n_controls=facts["n_controls"], n_input=facts["n_input"],
        )
        self._fingerprint = facts["fingerprint"]
        self._sizes = facts["sizes"]

    @property
    def nlp(self) -> dict:
        """``{"x", "p", "f", "g"}``: the CasADi expressions, built now if not yet."""
        if self._built_nlp is None:
            self._built_nlp = self._build().nlp
        return self._built_nlp

    @nlp.setter
    def nlp(self, value) -> None:
        self._built_nlp = value


@functools.lru_cache(maxsize=1)
def _source_digest() -> str:
    """SHA-256 of every ``.py`` file of the installed ``odin_cosim`` package (paths and contents)."""
    import casadi

    root = Path(__file__).resolve().parent.parent
    h = hashlib.sha256(f"casadi {casadi.__version__}\0numpy {np.__version__}\0".encode())
    for path in sorted(root.rglob("*.py")):
        h.update(str(path.relative_to(root)).encode() + b"\0")
        h.update(path.read_bytes())
    return h.hexdigest()


def _key(settings, terminal_key: bytes) -> str:
    h = hashlib.sha256(_source_digest().encode())
    for f in dataclasses.fields(settings):
        value = getattr(settings, f.name)
        text = np.asarray(value, dtype=float).tobytes().hex() if isinstance(value, np.ndarray) else repr(value)
        h.update(f"{f.name}={text}\0".encode())
    h.update(terminal_key)
    return h.hexdigest()[:32]


def _layout_json(layout: dict) -> str:
    return json.dumps({part: [[name, s.start, s.stop] for name, s in blocks.items()] for part, blocks in layout.items()})


def _layout_of(text: str) -> dict:
    return {part: {name: slice(start, stop) for name, start, stop in blocks} for part, blocks in json.loads(text).items()}


def _facts_of(problem: NLPProblem) -> dict:
    return {
        "lbw": problem.lbw, "ubw": problem.ubw, "lbg": problem.lbg, "ubg": problem.ubg, "layout": problem.layout,
        "n_intervals": problem.n_intervals, "n_controls": problem.n_controls, "n_input": problem.n_input,
        "fingerprint": problem.fingerprint(), "sizes": (problem.n_w, problem.n_p),
    }


def _write(path: Path, facts: dict) -> None:
    buffer = io.BytesIO()
    np.savez(
        buffer, lbw=facts["lbw"], ubw=facts["ubw"], lbg=facts["lbg"], ubg=facts["ubg"],
        meta=np.array(json.dumps({
            "layout": _layout_json(facts["layout"]), "n_intervals": facts["n_intervals"],
            "n_controls": facts["n_controls"], "n_input": facts["n_input"], "fingerprint": facts["fingerprint"],
            "sizes": list(facts["sizes"]),
        })),
    )
    atomic_write_bytes(path, buffer.getvalue())


def _read(path: Path) -> dict:
    with np.load(path, allow_pickle=False) as data:
        meta = json.loads(str(data["meta"]))
        return {
            "lbw": data["lbw"], "ubw": data["ubw"], "lbg": data["lbg"], "ubg": data["ubg"],
            "layout": _layout_of(meta["layout"]), "n_intervals": int(meta["n_intervals"]),
            "n_controls": int(meta["n_controls"]), "n_input": int(meta["n_input"]),
            "fingerprint": str(meta["fingerprint"]), "sizes": tuple(int(v) for v in meta["sizes"]),
        }


def tracking_problem(settings, terminal_key: bytes, build: Callable[[], NLPProblem], cache_dir=None) -> NLPProblem:
    """The problem ``build()`` makes: built (and its facts kept) the first time on this machine, later deferred.

    Parameters
    ----------
    settings : OCPSettings
        The problem's settings (every field is part of the key).
    terminal_key : bytes
        The terminal weight's bytes (not part of the settings' hash).
    build : callable
        Builds the problem.
    cache_dir : path, optional
        The solver cache (default :func:`~odin_cosim.control.codegen_cache.cache_root`).
    """
    path = cache_root(cache_dir) / PROBLEMS_DIR / f"{_key(settings, terminal_key)}.npz"
    try:
        deferred = DeferredNLPProblem(build, _read(path))
    except (OSError, ValueError, KeyError, TypeError):  # none kept yet, or unreadable: built as without it
        pass
    else:
        mark_used(path)  # its last use, for odin-cosim cache prune
        return deferred
    problem = build()
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        _write(path, _facts_of(problem))
    except OSError as exc:  # a read-only cache: the next process builds it again
        LOG.debug("cannot keep the problem's facts in %s: %s", path, exc)
    return problem
