"""Campaigns: many scenarios times controller configurations, on Dask, into SQLite, with statistical verdicts.

Modules
-------
spec
    The campaign file: validation, scenario ``i`` of the source, configurations.
fields
    Seeded random obstacle fields (scenario ``i`` is a pure function of ``(seed, i)``).
store
    The SQLite ``runs`` table, written as rows arrive (commits batched); resume; rows streamed.
columns
    The stored runs' outcomes as a few numeric columns (what the end of a campaign reads).
rows
    The stored rows and the failing runs as sequences read from the store on demand.
executor
    Running tasks serially or on Dask distributed (FMU shipped to workers as bytes).
verdicts
    Rates with exact Clopper-Pearson intervals, clearance quantiles, paired tables, the acceptance gate.
runner
    Running a whole campaign and judging it (``odin-cosim campaign`` writes the result).
synthetic
    Rows of a campaign's shape made without running anything (the campaign benchmarks' data).
throughput
    The store's write rate and the scheduler's task rate (``odin-cosim bench --campaign-rates``).
"""

__all__ = ["spec", "fields", "store", "executor", "verdicts", "runner", "columns", "rows", "synthetic", "throughput"]
