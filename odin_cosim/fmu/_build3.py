"""The FMI 3.0 variant of the ODIN FMU build (``odin-cosim fmu build --fmi 3``).

The same model as the FMI 2.0 FMU -- ``model.c``/``model.h``, ``config.h``
and the CasADi-generated ``odin_casadi.c`` -- behind the FMI 3.0 glue
``fmi3.c``, ``fmi3_state.c``, ``fmi3_modes.c`` (``fmi3_glue.h``), plus the
generated reverse-mode derivative ``odin_casadi_adj.c`` for
``fmi3GetAdjointDerivative``.  The archive follows the FMI 3.0 layout:
``binaries/x86_64-linux/ODIN.so`` and ``sources/buildDescription.xml``.
Everything shared with the FMI 2.0 FMU (the config check, the common
sources, the variables and their dependencies), the caching, the stamp file
and the atomic replacement stay in :mod:`odin_cosim.fmu.build`; this module
adds what differs (:func:`finish`).  Private to that module.
"""

from __future__ import annotations

import hashlib
import shutil
import subprocess
from pathlib import Path

import casadi as ca

from odin_cosim.errors import FMUError
from odin_cosim.fmu import _codegen, _description

__all__ = ["C_SOURCES", "PLATFORM", "digest_3", "finish"]

C_SOURCES = ("fmi3.c", "fmi3_state.c", "fmi3_modes.c", "model.c", "odin_casadi.c", "odin_casadi_adj.c")
"""C files compiled into the FMI 3.0 binary (and listed in ``buildDescription.xml``)."""

PLATFORM = "x86_64-linux"
"""FMI 3.0 platform tuple of the binary."""

_FMI3_HAND_WRITTEN = ("fmi3_glue.h", "fmi3.c", "fmi3_state.c", "fmi3_modes.c")
_FMI3_HEADERS = ("fmi3Functions.h", "fmi3FunctionTypes.h", "fmi3PlatformTypes.h")
# the FMI 2.0 glue the shared sources step wrote; model.h still needs the FMI 2.0 headers for its types
_FMI2_GLUE = ("fmi2_glue.h", "fmi2.c", "fmi2_state.c", "fmi2_modes.c")
_ADJ_FILE = "odin_casadi_adj.c"


def digest_3(digest: str) -> str:
    """The build digest of the FMI 3.0 FMU, from :func:`odin_cosim.fmu.build.sources_digest`.

    Distinct from the FMI 2.0 digest, so that a 2.0 and a 3.0 build written to
    the same path never take each other for up to date; its GUID form (see
    ``odin_cosim.fmu.build._guid``) is the instantiation token.
    """
    return hashlib.sha256(b"fmi3.0\0" + digest.encode()).hexdigest()


def _generate_adjoint(out_dir: Path) -> None:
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


def _compile(compiler: str, sources_dir: Path, library: Path) -> None:
    cmd = [
        compiler,
        "-O2",
        "-fPIC",
        "-shared",
        "-std=c99",
        "-fvisibility=hidden",
        "-I",
        str(sources_dir),
        "-o",
        str(library),
        *[str(sources_dir / name) for name in C_SOURCES],
        "-lm",
    ]
    try:
        result = subprocess.run(cmd, capture_output=True, text=True, check=False, timeout=300)
    except (OSError, subprocess.TimeoutExpired) as exc:
        raise FMUError(f"compiling the FMI 3.0 FMU failed: {' '.join(cmd)}: {exc}") from exc
    if result.returncode != 0:
        raise FMUError(f"compiling the FMI 3.0 FMU failed ({' '.join(cmd)}):\n{result.stderr.strip()}")


def finish(work: Path, root: Path, token: str, variables, runtime_deps, initial_deps, *, fmu_sources: Path,
           compiler: str, zip_dir) -> Path:
    """Turn the shared FMU folder ``root`` into the FMI 3.0 FMU; return the archive ``work/ODIN.fmu``.

    Parameters
    ----------
    work : Path
        The temporary build folder.
    root : Path
        ``work/fmu`` with ``sources/`` written by the shared step of
        :mod:`odin_cosim.fmu.build` (model, ``config.h``, CasADi code,
        ``odin_build.h`` holding ``token`` as the GUID, FMI 2.0 glue and headers).
    token : str
        The instantiation token (the GUID compiled into the binary).
    variables, runtime_deps, initial_deps
        As for :func:`odin_cosim.fmu._description.model_description`.
    fmu_sources : Path
        The hand-written C sources (``fmus/odin``).
    compiler : str
        The C compiler to run.
    zip_dir : callable
        ``zip_dir(root, archive)`` writes the folder ``root`` as the ZIP ``archive``.
    """
    sources = root / "sources"
    for name in _FMI2_GLUE:
        (sources / name).unlink(missing_ok=True)
    for name in _FMI3_HAND_WRITTEN:
        shutil.copyfile(fmu_sources / name, sources / name)
    for name in _FMI3_HEADERS:  # flat: importers add sources/ as the only include directory
        shutil.copyfile(fmu_sources / "include" / name, sources / name)
    _generate_adjoint(sources)
    (sources / "buildDescription.xml").write_text(_description.build_description(C_SOURCES), encoding="utf-8")
    (root / "modelDescription.xml").write_text(
        _description.model_description(3, variables, token, runtime_deps, initial_deps), encoding="utf-8"
    )
    binaries = root / "binaries" / PLATFORM
    binaries.mkdir(parents=True)
    _compile(compiler, sources, binaries / f"{_description.MODEL_IDENTIFIER}.so")
    archive = work / f"{_description.MODEL_IDENTIFIER}.fmu"
    zip_dir(root, archive)
    return archive
