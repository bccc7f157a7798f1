"""Package list for setuptools; all other metadata is in pyproject.toml.

``packages.find`` in pyproject.toml cannot add a package whose folder lies
elsewhere, so the list is made here: every ``odin_cosim*`` folder (data-only
ones such as ``report/templates`` included, as setuptools asks), plus
``odin_cosim.fmu.csrc``, the plant FMU's C sources, which stay in ``fmus/odin/``
(``package-dir`` in pyproject.toml maps them) and are what ``odin-cosim fmu
build`` compiles in an installed package, and ``odin_cosim.exchange.csrc_nmpc``, the
controller FMU's (``fmus/odin_nmpc/``, compiled by ``odin-cosim controller export``).
"""

from setuptools import find_namespace_packages, setup

setup(
    packages=[
        *find_namespace_packages(include=["odin_cosim", "odin_cosim.*"], exclude=["*.__pycache__"]),
        "odin_cosim.fmu.csrc",
        "odin_cosim.fmu.csrc.include",
        "odin_cosim.exchange.csrc_nmpc",
    ]
)
