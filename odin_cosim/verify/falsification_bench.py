"""The falsification benchmark: simulations each search method needs to catch each seeded fault.

After ARCH-COMP's falsification category: every seeded fault
(:data:`~odin_cosim.verify.seeded_faults.SEEDED_FAULTS`) x ``trials`` seeds
(0, 1, ...) x every method, each trial a search of the fault's property
alone with a budget of closed-loop runs and no shrinking; a trial's figure
is its ``simulations_to_falsify`` (the 1-based index of the first run that
falsified the property; None when the budget ran out first).  Per fault and
method the table gives the trials falsified, and the mean and median
simulations over the falsified trials.

The property searched alone is how ``verify`` meets it for the faults here:
safety is the first property it searches, and the tracking fault (a 0.05 N
thrust limit) fails on any run, so no earlier search changes the count.
"""

from __future__ import annotations

import statistics
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
import multiprocessing

from odin_cosim.verify.search import METHODS
from odin_cosim.verify.seeded_faults import SEEDED_FAULTS

__all__ = [
    "BENCH_BUDGET",
    "BENCH_TRIALS",
    "TARGET_WITHIN",
    "TARGET_MEDIAN",
    "Trial",
    "run_trial",
    "summarize",
    "falsification_bench",
    "markdown_table",
]

BENCH_BUDGET = 60
"""Closed-loop runs a trial may make."""
BENCH_TRIALS = 10
"""Seeds per fault and method (0 .. BENCH_TRIALS - 1)."""
TARGET_WITHIN = 30
"""The issue's target: every trial falsified within this many simulations ..."""
TARGET_MEDIAN = 12
"""... and the median at most this many."""


@dataclass(frozen=True)
class Trial:
    """One search of one fault's property."""

    fault: str
    method: str
    seed: int
    simulations_to_falsify: int | None
    """1-based index of the first falsifying run; None: held within the budget."""
    runs: int
    """Closed-loop runs the trial made."""
    wall_s: float

    def to_dict(self) -> dict:
        """The trial as JSON."""
        return {
            "fault": self.fault, "method": self.method, "seed": self.seed,
            "simulations_to_falsify": self.simulations_to_falsify, "runs": self.runs, "wall_s": self.wall_s,
        }


def run_trial(label: str, method: str, seed: int, budget: int = BENCH_BUDGET) -> Trial:
    """Search seeded fault ``label``'s property with ``method`` and ``seed``, at most ``budget`` runs."""
    from odin_cosim.cosim.master import run_scenario
    from odin_cosim.verify.search import search

    fault = {f.label: f for f in SEEDED_FAULTS}[label]
    start = time.perf_counter()
    report = search(
        run_scenario, controller=fault.controller, max_examples=budget, seed_value=seed, method=method,
        properties=[fault.prop], shrink=False,
    )
    index = report.outcomes[fault.prop].simulations_to_falsify
    falsified = index if index is not None and index <= budget else None
    return Trial(label, method, seed, falsified, report.runs, time.perf_counter() - start)


def summarize(trials, *, within: int = TARGET_WITHIN, median_at_most: int = TARGET_MEDIAN) -> list[dict]:
    """The table's rows: per (fault, method), in first-seen order, falsified of n, mean and median simulations.

    A row ``meets_target`` when every trial was falsified within ``within``
    simulations and the median is at most ``median_at_most``.
    """
    groups: dict[tuple[str, str], list[Trial]] = {}
    for trial in trials:
        groups.setdefault((trial.fault, trial.method), []).append(trial)
    rows = []
    for (fault, method), group in groups.items():
        counts = sorted(t.simulations_to_falsify for t in group if t.simulations_to_falsify is not None)
        median = float(statistics.median(counts)) if counts else None
        rows.append({
            "fault": fault,
            "method": method,
            "trials": len(group),
            "falsified": len(counts),
            "mean_simulations": float(statistics.fmean(counts)) if counts else None,
            "median_simulations": median,
            "max_simulations": counts[-1] if counts else None,
            "meets_target": len(counts) == len(group) and counts[-1] <= within and median <= median_at_most,
        })
    return rows


def _trial_args(methods, trials: int, budget: int) -> list[tuple]:
    return [(f.label, m, s, budget) for f in SEEDED_FAULTS for m in methods for s in range(trials)]


def _run_trial_args(args: tuple) -> Trial:
    return run_trial(*args)


def falsification_bench(
    *, methods=METHODS, trials: int = BENCH_TRIALS, budget: int = BENCH_BUDGET, workers: int = 1, progress=None
) -> dict:
    """Run every seeded fault x ``trials`` seeds x each of ``methods``; the benchmark document.

    Parameters
    ----------
    methods : sequence of str
        Search methods (:data:`~odin_cosim.verify.search.METHODS`).
    trials : int
        Seeds per fault and method.
    budget : int
        Closed-loop runs a trial may make.
    workers : int
        Processes the trials are spread over (each compiles nothing new: the solvers are cached).
    progress : callable, optional
        Called with each finished :class:`Trial`.

    Returns
    -------
    dict
        ``budget``, ``trials_per_cell``, ``target``, ``rows`` (see :func:`summarize`),
        ``methods_meeting_target`` and every trial.
    """
    unknown = [m for m in methods if m not in METHODS]
    if unknown or not methods:
        raise ValueError(f"methods={list(methods)!r}: choose from {list(METHODS)}")
    if trials < 1 or budget < 1 or workers < 1:
        raise ValueError(f"trials={trials!r}, budget={budget!r}, workers={workers!r} must each be >= 1")
    jobs = _trial_args(methods, trials, budget)
    start = time.perf_counter()
    done: list[Trial] = []
    if workers == 1:
        for args in jobs:
            done.append(run_trial(*args))
            if progress is not None:
                progress(done[-1])
    else:
        with ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn")) as pool:
            for trial in pool.map(_run_trial_args, jobs):
                done.append(trial)
                if progress is not None:
                    progress(trial)
    rows = summarize(done)
    meeting = [m for m in methods if all(r["meets_target"] for r in rows if r["method"] == m)]
    return {
        "budget": budget,
        "trials_per_cell": trials,
        "target": {"every_trial_within": TARGET_WITHIN, "median_at_most": TARGET_MEDIAN},
        "faults": {f.label: {"controller": f.controller, "property": f.prop} for f in SEEDED_FAULTS},
        "rows": rows,
        "methods_meeting_target": meeting,
        "wall_s": time.perf_counter() - start,
        "workers": workers,
        "trials": [t.to_dict() for t in done],
    }


def _number(value, digits: int = 1) -> str:
    return "-" if value is None else f"{value:.{digits}f}"


def markdown_table(document: dict) -> str:
    """The ARCH-COMP-style table of a :func:`falsification_bench` document, as Markdown."""
    lines = [
        f"| fault | property | method | falsified (of {document['trials_per_cell']}) | mean simulations | "
        "median simulations | max | target met |",
        "|---|---|---|---:|---:|---:|---:|---|",
    ]
    for row in document["rows"]:
        prop = document["faults"].get(row["fault"], {}).get("property", "")
        lines.append(
            f"| {row['fault']} | {prop} | {row['method']} | {row['falsified']} | {_number(row['mean_simulations'])} | "
            f"{_number(row['median_simulations'])} | {row['max_simulations'] if row['max_simulations'] is not None else '-'} "
            f"| {'yes' if row['meets_target'] else 'no'} |"
        )
    target = document["target"]
    lines.append("")
    lines.append(
        f"Budget {document['budget']} closed-loop runs per trial; seeds 0-{document['trials_per_cell'] - 1}; "
        f"mean and median over the falsified trials. Target: every trial within {target['every_trial_within']} "
        f"simulations, median <= {target['median_at_most']}."
    )
    return "\n".join(lines) + "\n"
