"""Build, cache and validate the ODIN plant FMU (FMI 2.0, Model Exchange + Co-Simulation).

The FMU is made from

* the hand-written C sources (the version-neutral FMI glue ``cosimulation.c``
  and ``fmu_state.c`` behind the FMI 2.0 adapter ``fmi2.c``, numerics
  ``model.c``, the FMI 2.0 headers): ``fmus/odin/`` in a source checkout, the package data
  ``odin_cosim/fmu/csrc/`` in an installed wheel (see :func:`sources_dir`);
* a generated ``config.h`` (the variable layout, from the Python model);
* C code that CasADi generates from :func:`odin_cosim.model.dynamics.ode_function`
  (with thruster saturation) and its forward derivative ``f.forward(1)``;
* a generated ``odin_build.h`` (GUID, the ``paper`` defaults) and
  ``modelDescription.xml`` (from the templates in ``odin_cosim/fmu/templates/``).

The binary is compiled with the system C compiler (``$CC``, else ``cc``, else
``gcc``: :mod:`odin_cosim.compiler`) into ``binaries/linux64/ODIN.so``; every
source goes into ``sources/`` with a ``buildDescription.xml`` so that fmpy or
OpenModelica can rebuild it.

``build_fmu(fmi_version=3)`` (``odin-cosim fmu build --fmi 3``) makes the FMI 3.0
variant from the same model instead, ``ODIN3.fmu`` beside ``ODIN.fmu``: the
same build with what :mod:`odin_cosim.fmu._build3` lists for FMI 3.0.

The built FMU lives outside git (by default ``build/fmu/ODIN.fmu`` in a source
checkout, ``$XDG_CACHE_HOME/odin-cosim/ODIN.fmu`` when installed) next to a
``.stamp`` file holding :func:`sources_digest`; :func:`build_fmu` rebuilds
only when that digest changes, in a temporary folder, zipped to a unique
temporary name that is renamed into place, so a failed or interrupted build
leaves the previous FMU untouched.
"""

from __future__ import annotations

import hashlib
import os
import platform
import shutil
import sys
import tempfile
import zipfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import casadi as ca

from odin_cosim.compiler import CompilerError, run_compiler
from odin_cosim.errors import FMUError, InputError
from odin_cosim.files import atomic_write_text, cache_home, temporary_name
from odin_cosim.fmu import _build3, _codegen, _description

__all__ = [
    "MODEL_IDENTIFIER",
    "FMI_VERSIONS",
    "sources_dir",
    "default_fmu_path",
    "sources_digest",
    "build_fmu",
    "ensure_fmu",
    "validate_fmu_file",
]

MODEL_IDENTIFIER = _description.MODEL_IDENTIFIER
"""Model identifier: the binary is ``binaries/linux64/ODIN.so``."""

_PACKAGE_DIR = Path(__file__).resolve().parents[1]  # odin_cosim/
_REPO_ROOT = _PACKAGE_DIR.parent
_INSTALLED_SOURCES = Path(__file__).resolve().parent / "csrc"  # package data of the wheel (pyproject.toml)
_CHECKOUT_SOURCES = _REPO_ROOT / "fmus" / "odin"
_SHARED_HAND_WRITTEN = ("model.h", "model.c", "cosimulation.h", "cosimulation.c", "fmu_state.c")
_FMI2_HAND_WRITTEN = ("fmi2.c",)
_C_SOURCES = ("fmi2.c", "cosimulation.c", "fmu_state.c", "model.c", "odin_casadi.c")
_FMI_HEADERS = ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h")
_COMPILE_FLAGS = ("-O2", "-fPIC", "-shared", "-std=c99", "-fvisibility=hidden")
_DIGEST_FORMAT = "odin-fmu-digest-2"
_ZIP_DATE = (1980, 1, 1, 0, 0, 0)  # fixed timestamps: the same sources give the same archive


def sources_dir() -> Path:
    """The folder of the hand-written C sources.

    ``fmus/odin/`` of a source checkout (also what an editable install uses),
    else the ``odin_cosim/fmu/csrc/`` package data of an installed wheel.

    Raises
    ------
    FMUError
        Neither exists (a broken installation).
    """
    for candidate in (_CHECKOUT_SOURCES, _INSTALLED_SOURCES):
        if (candidate / "fmi2.c").is_file():
            return candidate
    raise FMUError(
        f"the FMU's C sources are missing: neither {_CHECKOUT_SOURCES} nor {_INSTALLED_SOURCES} holds fmi2.c "
        "(reinstall odin-cosim)"
    )


def _is_checkout() -> bool:
    return sources_dir() == _CHECKOUT_SOURCES and (_REPO_ROOT / "pyproject.toml").is_file()


FMI_VERSIONS = (2, 3)
"""FMI versions the FMU can be built for: 2 (``ODIN.fmu``, the default) and 3 (``ODIN3.fmu``)."""


def _check_fmi_version(fmi_version) -> int:
    if isinstance(fmi_version, bool) or fmi_version not in FMI_VERSIONS:
        raise InputError(f"fmi_version={fmi_version!r} must be 2 or 3")
    return int(fmi_version)


def default_fmu_path(fmi_version: int = 2) -> Path:
    """Where the FMU is built and cached.

    ``<repo root>/build/fmu/ODIN.fmu`` in a source checkout; else
    ``$XDG_CACHE_HOME/odin-cosim/ODIN.fmu`` (``~/.cache/odin-cosim/ODIN.fmu``
    when ``XDG_CACHE_HOME`` is unset or not absolute).  FMI 3: ``ODIN3.fmu``
    in the same folder.
    """
    name = f"{MODEL_IDENTIFIER}3.fmu" if _check_fmi_version(fmi_version) == 3 else f"{MODEL_IDENTIFIER}.fmu"
    if _is_checkout():
        return _REPO_ROOT / "build" / "fmu" / name
    return cache_home() / name


def _digest_inputs() -> list[tuple[str, Path]]:
    """(label, file) of every input; labels do not depend on where the package lives."""
    src = sources_dir()
    files = [(f"c/{p.relative_to(src).as_posix()}", p) for p in sorted(src.rglob("*")) if p.is_file()]
    files += [(f"model/{p.name}", p) for p in sorted((_PACKAGE_DIR / "model").glob("*.py"))]
    fmu_dir = Path(__file__).resolve().parent
    names = ("build.py", "_codegen.py", "_description.py", "_build3.py")
    files += [(f"fmu/{name}", fmu_dir / name) for name in names]
    files += [(f"fmu/templates/{p.name}", p) for p in sorted((fmu_dir / "templates").glob("*.xml"))]
    return files


def sources_digest() -> str:
    """SHA-256 over everything the FMU is made from.

    That is the C sources (:func:`sources_dir`), the model modules
    ``odin_cosim/model/*.py``, this module, its helpers and the
    ``modelDescription.xml`` templates, and the CasADi
    version (it writes the code).  A checkout and an installed wheel of the
    same sources give the same digest.
    """
    h = hashlib.sha256()
    h.update(_DIGEST_FORMAT.encode())
    h.update(f"casadi {ca.__version__}".encode())
    for label, path in _digest_inputs():
        h.update(b"\0" + label.encode() + b"\0")
        h.update(path.read_bytes())
    return h.hexdigest()


def _guid(digest: str) -> str:
    d = digest[:32]
    return "{" + f"{d[0:8]}-{d[8:12]}-{d[12:16]}-{d[16:20]}-{d[20:32]}" + "}"


def _stamp_path(fmu: Path) -> Path:
    return fmu.with_name(fmu.name + ".stamp")


def _check_platform() -> None:
    if not (sys.platform.startswith("linux") and platform.machine() in ("x86_64", "AMD64")):
        raise FMUError(
            f"the ODIN FMU is built for linux64 only; this is {sys.platform} {platform.machine()}"
        )


@dataclass(frozen=True)
class _Variant:
    """What one FMI version of the FMU adds to the sources both share (model, config, CasADi code)."""

    fmi_version: int
    """2 or 3."""
    platform: str
    """The folder of the binary under ``binaries/``."""
    c_sources: tuple[str, ...]
    """The C files compiled into the binary (and listed in ``buildDescription.xml``)."""
    hand_written: tuple[str, ...]
    """The version's glue files from :func:`sources_dir`."""
    fmi_headers: tuple[str, ...]
    """The FMI headers from ``include/``, copied flat into ``sources/``."""
    generate: Callable[[Path], None] | None
    """Writes further generated sources into ``sources/`` (FMI 3.0: the adjoint), or None."""
    what: str
    """The FMU, as messages name it."""


_VARIANTS = {
    2: _Variant(2, "linux64", _C_SOURCES, _FMI2_HAND_WRITTEN, _FMI_HEADERS, None, "the FMU"),
    3: _Variant(3, _build3.PLATFORM, _build3.C_SOURCES, _build3.HAND_WRITTEN, _build3.FMI_HEADERS,
                _build3.generate_adjoint, "the FMI 3.0 FMU"),
}


def _compile(sources_dir: Path, library: Path, variant: _Variant) -> None:
    args = [*_COMPILE_FLAGS, "-I", str(sources_dir), "-o", str(library),
            *[str(sources_dir / name) for name in variant.c_sources], "-lm"]
    try:
        run_compiler(args, what=f"compiling {variant.what}", timeout=300)
    except CompilerError as exc:
        raise FMUError(str(exc)) from exc


def _write_sources(out: Path, guid: str, variant: _Variant) -> None:
    src = sources_dir()
    out.mkdir(parents=True)
    for name in (*_SHARED_HAND_WRITTEN, *variant.hand_written):
        shutil.copyfile(src / name, out / name)
    for name in variant.fmi_headers:  # flat: importers add sources/ as the only include directory
        shutil.copyfile(src / "include" / name, out / name)
    _codegen.generate_config(out)
    _codegen.generate_casadi(out)
    _codegen.generate_build_header(out, guid)
    if variant.generate is not None:
        variant.generate(out)
    (out / "buildDescription.xml").write_text(_description.build_description(variant.c_sources), encoding="utf-8")


def _zip(root: Path, archive: Path) -> None:
    files = sorted(p for p in root.rglob("*") if p.is_file())
    with zipfile.ZipFile(archive, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        for path in files:
            info = zipfile.ZipInfo(path.relative_to(root).as_posix(), date_time=_ZIP_DATE)
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = 0o644 << 16
            zf.writestr(info, path.read_bytes())


def _build_into(work: Path, archive: Path, digest: str, fmi_version: int) -> None:
    """Make the FMU's folder in ``work`` and zip it into ``archive``."""
    variant = _VARIANTS[fmi_version]
    guid = _guid(digest)  # FMI 3.0: the instantiation token
    root = work / "fmu"
    sources = root / "sources"
    _write_sources(sources, guid, variant)
    variables = _codegen.variables()
    runtime_deps, initial_deps = _codegen.structural_dependencies()
    listed = variant.c_sources if fmi_version == 2 else ()  # FMI 3.0 lists them in buildDescription.xml only
    (root / "modelDescription.xml").write_text(
        _description.model_description(fmi_version, variables, guid, runtime_deps, initial_deps, listed),
        encoding="utf-8",
    )
    binaries = root / "binaries" / variant.platform
    binaries.mkdir(parents=True)
    _compile(sources, binaries / f"{MODEL_IDENTIFIER}.so", variant)
    _zip(root, archive)


def build_fmu(out: Path | None = None, *, force: bool = False, fmi_version: int = 2) -> Path:
    """Build ``ODIN.fmu`` unless the one at ``out`` is up to date.

    Parameters
    ----------
    out : Path, optional
        Where to write the FMU (a path ending in ``.fmu``); default
        :func:`default_fmu_path`.  Its folder is created.
    force : bool
        Rebuild even when the stamp next to ``out`` matches :func:`sources_digest`.
    fmi_version : int
        2 (default) or 3: the FMI version of the FMU (see ``odin_cosim/fmu/_build3.py``).

    Returns
    -------
    Path
        The absolute path of the FMU.

    Raises
    ------
    InputError
        ``out`` does not end in ``.fmu`` or is a directory, or ``fmi_version`` is not 2 or 3.
    FMUError
        The sources disagree with the model, no C compiler, or compiling failed
        (the previous FMU, if any, is left untouched).
    """
    fmi_version = _check_fmi_version(fmi_version)
    out = default_fmu_path(fmi_version) if out is None else Path(out)
    if out.suffix != ".fmu":
        raise InputError(f"FMU path {str(out)!r} must end in .fmu")
    if out.is_dir():
        raise InputError(f"FMU path {str(out)!r} is a directory; give a file name ending in .fmu")
    out = out.resolve()
    digest = sources_digest()
    if fmi_version == 3:
        digest = _build3.digest_3(digest)
    stamp = _stamp_path(out)
    if not force and out.is_file() and stamp.is_file() and stamp.read_text(encoding="utf-8").strip() == digest:
        return out
    _check_platform()
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"cannot create the folder {str(out.parent)!r} for the FMU: {exc.strerror}") from exc
    work = Path(tempfile.mkdtemp(prefix=".odin-fmu-build-", dir=out.parent))
    archive = temporary_name(out)
    try:
        _build_into(work, archive, digest, fmi_version)
        os.replace(archive, out)
        atomic_write_text(stamp, digest + "\n")
    finally:
        archive.unlink(missing_ok=True)
        shutil.rmtree(work, ignore_errors=True)
    return out


def ensure_fmu(fmi_version: int = 2) -> Path:
    """The FMU at :func:`default_fmu_path`, built first if missing or stale."""
    return build_fmu(None, fmi_version=fmi_version)


def validate_fmu_file(path) -> list[str]:
    """Problems fmpy finds in the FMU at ``path`` (empty list: valid).

    A missing file, a directory or a file that is not a ZIP archive gives a
    one-item list naming the file instead of a traceback.
    """
    from fmpy.validation import validate_fmu

    p = Path(path)
    if not p.exists():
        return [f"{p}: no such file"]
    if p.is_dir():
        return [f"{p}: is a directory, not an .fmu file"]
    if not zipfile.is_zipfile(p):
        return [f"{p}: not an FMU (an FMU is a ZIP archive; this file is not one)"]
    try:
        return [str(m) for m in validate_fmu(str(p))]
    except (zipfile.BadZipFile, OSError) as exc:
        return [f"{p}: {exc}"]
