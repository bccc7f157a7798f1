"""Reading and driving FMUs: the ODIN plant FMU (build from model/, validation, the fmpy wrapper), a user's plant and controller FMU.

What exports FMUs and SSP files (built on control/) is :mod:`odin_cosim.exchange`.
"""

from odin_cosim.fmu.build import build_fmu, default_fmu_path, ensure_fmu, sources_digest, validate_fmu_file

__all__ = [
    "build_fmu",
    "default_fmu_path",
    "ensure_fmu",
    "sources_digest",
    "validate_fmu_file",
    "Plant",
    "SavedState",
]


def __getattr__(name: str):
    # the wrapper imports fmpy; load it only when asked for (keeps `odin-cosim fmu build` light)
    if name in ("Plant", "SavedState"):
        from odin_cosim.fmu import plant

        return getattr(plant, name)
    raise AttributeError(f"module 'odin_cosim.fmu' has no attribute {name!r}")
