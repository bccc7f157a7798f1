"""Campaigns: many scenarios times controller configurations, on Dask, into SQLite, with statistical verdicts.

Modules
-------
spec
    The campaign file: validation, scenario ``i`` of the source, configurations.
fields
    Seeded random obstacle fields (scenario ``i`` is a pure function of ``(seed, i)``).
store
    The SQLite ``runs`` table, written as rows arrive; resume.
executor
    Running tasks serially or on Dask distributed (FMU shipped to workers as bytes).
verdicts
    Rates with exact Clopper-Pearson intervals, clearance quantiles, paired tables, the acceptance gate.
runner
    Running a whole campaign and judging it (``odin-cosim campaign`` writes the result).
"""

__all__ = ["spec", "fields", "store", "executor", "verdicts", "runner"]
