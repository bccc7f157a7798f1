"""odin-cosim: FMI co-simulation and verification toolkit for the ODIN vehicle."""

__version__ = "0.1.0"
