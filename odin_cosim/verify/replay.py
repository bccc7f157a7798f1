"""Replay a counterexample in a fresh Python process and judge it there.

A counterexample is only worth its file if it fails again when run on its
own: ``odin-cosim run FILE`` in a new process, with nothing that ran before
it.  :func:`replay_in_fresh_process` does exactly that for one property and
returns the verdict, so the verification report can say whether each
counterexample reproduced.  Run as a module it is the child process::

    python -m odin_cosim.verify.replay FILE PROPERTY '{"min_clearance_m": 0.2}'

which prints one JSON line ``{"held": ..., "margin": ..., "unit": ...}``.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

from odin_cosim.scenario.requirements import Requirements

__all__ = ["ReplayOutcome", "replay_in_fresh_process", "main"]

DEFAULT_TIMEOUT_S = 900.0
"""Longest a replay may take (s) before it is reported as not reproduced."""


@dataclass(frozen=True)
class ReplayOutcome:
    """What the fresh-process replay of one counterexample gave."""

    reproduced: bool
    """The property failed again."""
    margin: float | None
    """The replay's margin (None when it has none or the replay failed)."""
    message: str
    """One line for the report and the terminal."""


def replay_in_fresh_process(
    path, prop: str, requirements: Requirements, *, timeout_s: float = DEFAULT_TIMEOUT_S
) -> ReplayOutcome:
    """Run the scenario file ``path`` in a new interpreter and evaluate property ``prop`` there.

    Parameters
    ----------
    path : str or Path
        A counterexample scenario file.
    prop : str
        A key of :data:`odin_cosim.cosim.properties.PROPERTIES`, or ``stl.NAME`` for a formula of ``requirements``.
    requirements : Requirements
        What the replay is judged against (the search's requirements).
    timeout_s : float
        Seconds before the child is stopped (then: not reproduced, saying so).
    """
    from odin_cosim.cosim.properties import property_names

    if not isinstance(requirements, Requirements):
        raise TypeError(f"requirements={requirements!r} must be a Requirements")
    if prop not in property_names(requirements):
        raise ValueError(f"prop={prop!r} is unknown; choose one of {list(property_names(requirements))}")
    if not (math.isfinite(timeout_s) and timeout_s > 0):
        raise ValueError(f"timeout_s={timeout_s!r} must be a finite number > 0")
    command = [sys.executable, "-m", "odin_cosim.verify.replay", str(path), prop, json.dumps(requirements.to_dict())]
    try:
        proc = subprocess.run(command, capture_output=True, text=True, timeout=timeout_s, check=False)
    except subprocess.TimeoutExpired:
        return ReplayOutcome(False, None, f"replay in a fresh process timed out after {timeout_s:g} s")
    lines = [line for line in proc.stdout.splitlines() if line.startswith("{")]
    if proc.returncode != 0 or not lines:
        tail = (proc.stderr.strip().splitlines() or ["no message"])[-1]
        return ReplayOutcome(False, None, f"replay in a fresh process failed (exit {proc.returncode}): {tail}")
    verdict = json.loads(lines[-1])
    margin = verdict.get("margin")
    shown = "no margin" if margin is None else f"margin {margin:.4g} {verdict.get('unit', '')}".rstrip()
    if verdict["held"]:
        return ReplayOutcome(
            False, margin, f"NOT reproduced in a fresh process ({shown}): the search's run depended on what ran before it"
        )
    return ReplayOutcome(True, margin, f"reproduced in a fresh process ({shown})")


def main(argv: list[str] | None = None) -> int:
    """Child process: run FILE, evaluate PROPERTY against the REQUIREMENTS JSON, print the verdict."""
    from odin_cosim.cosim.master import run_scenario
    from odin_cosim.cosim.loading import load_scenario
    from odin_cosim.cosim.properties import check_property

    args = sys.argv[1:] if argv is None else argv
    if len(args) != 3:
        print("usage: python -m odin_cosim.verify.replay FILE PROPERTY REQUIREMENTS_JSON", file=sys.stderr)
        return 2
    path, prop, req_json = args
    requirements = Requirements.from_dict(json.loads(req_json))
    result = run_scenario(load_scenario(str(Path(path))))
    verdict = check_property(prop, result, requirements)
    margin = verdict.margin if verdict.margin is None or math.isfinite(verdict.margin) else None
    print(json.dumps({"held": bool(verdict.held), "margin": margin, "unit": verdict.unit}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
