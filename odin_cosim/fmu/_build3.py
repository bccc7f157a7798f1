"""The FMI 3.0 variant of the ODIN FMU build (``odin-cosim fmu build --fmi 3``).

The same model as the FMI 2.0 FMU -- ``model.c``/``model.h``, ``config.h``
and the CasADi-generated ``odin_casadi.c`` -- and the same version-neutral
glue (``cosimulation.c``, ``fmu_state.c``) behind the FMI 3.0 adapter
``fmi3.c``, plus the generated reverse-mode derivative ``odin_casadi_adj.c``
for ``fmi3GetAdjointDerivative``.  The archive follows the FMI 3.0 layout:
``binaries/x86_64-linux/ODIN.so`` and ``sources/buildDescription.xml``.
The build itself (sources, descriptions, compiling, zipping, caching, the
stamp file and the atomic replacement) is the one of
:mod:`odin_cosim.fmu.build`; this module holds what the FMI 3.0 variant
differs by.  Private to that module.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import casadi as ca

from odin_cosim.errors import FMUError
from odin_cosim.fmu import _codegen

__all__ = ["C_SOURCES", "HAND_WRITTEN", "FMI_HEADERS", "PLATFORM", "digest_3", "generate_adjoint"]

C_SOURCES = ("fmi3.c", "cosimulation.c", "fmu_state.c", "model.c", "odin_casadi.c", "odin_casadi_adj.c")
"""C files compiled into the FMI 3.0 binary (and listed in ``buildDescription.xml``)."""

PLATFORM = "x86_64-linux"
"""FMI 3.0 platform tuple of the binary."""

HAND_WRITTEN = ("fmi3.c",)
"""The FMI 3.0 adapter among the hand-written sources (the rest is shared with FMI 2.0)."""

FMI_HEADERS = ("fmi3Functions.h", "fmi3FunctionTypes.h", "fmi3PlatformTypes.h")
"""The FMI 3.0 headers (from ``include/``)."""

_ADJ_FILE = "odin_casadi_adj.c"


def digest_3(digest: str) -> str:
    """The build digest of the FMI 3.0 FMU, from :func:`odin_cosim.fmu.build.sources_digest`.

    Distinct from the FMI 2.0 digest, so that a 2.0 and a 3.0 build written to
    the same path never take each other for up to date; its GUID form (see
    ``odin_cosim.fmu.build._guid``) is the instantiation token.
    """
    return hashlib.sha256(b"fmi3.0\0" + digest.encode()).hexdigest()


def generate_adjoint(out_dir: Path) -> None:
    """Write ``odin_casadi_adj.c``/``.h`` (CasADi's ``reverse(1)`` of the ODE) into ``out_dir``."""
    f, _ = _codegen._ode()
    adj = f.reverse(1)
    expected_in = ["x", "u", "v_c", "p", "out_xdot", "adj_xdot"]
    expected_out = ["adj_x", "adj_u", "adj_v_c", "adj_p"]
    if adj.name() != "adj1_odin_ode" or adj.name_in() != expected_in or adj.name_out() != expected_out:
        raise FMUError(
            f"CasADi produced {adj.name()} with inputs {adj.name_in()} and outputs {adj.name_out()}; fmi3.c "
            f"expects adj1_odin_ode with inputs {expected_in} and outputs {expected_out}"
        )
    cg = ca.CodeGenerator(_ADJ_FILE, {"with_header": True, "with_export": False})
    cg.add(adj)
    cg.generate(str(out_dir) + "/")
    for name in (_ADJ_FILE, _ADJ_FILE.replace(".c", ".h")):
        if not (out_dir / name).is_file():
            raise FMUError(f"CasADi code generation did not write {name} in {out_dir}")
