"""Export our NMPC-APF controller as a Co-Simulation FMU (``odin-cosim controller export``).

:func:`export_controller` writes ``ODIN_NMPC.fmu`` (FMI 2.0 or 3.0,
linux64) for a scenario's ``[controller]`` table, path and obstacles: native
C, no Python inside.  The FMU is made from

* the hand-written C of ``fmus/odin_nmpc/`` (package data
  ``odin_cosim/exchange/csrc_nmpc/`` in a wheel): the controller core
  ``controller.c`` (``NMPCController.update`` with the fast solver),
  ``actuation.c`` (saturation, APF, allocation), ``planning.c`` (the
  parameter vector, the warm start, the rows in reach), ``observer.c`` (the
  disturbance observer of offset-free control) -- these three also compiled
  for the Python controller (:mod:`odin_cosim.control.native`) --,
  ``resources.c`` (the CSV files),
  ``reference.c`` (the reference path and its detours), the
  version-neutral FMI core ``cosimulation.c`` and the adapters ``fmi2.c`` /
  ``fmi3.c``, ``solver.c`` (the driver's translation unit), ``solver_loader.c``
  (the BLASFEO for the CPU, then the solver library);
* the fast solver's code exactly as :class:`~odin_cosim.control.fast_solver.FastSolver`
  compiles it: the CasADi-generated OCP functions (``odin_nmpc_casadi.c``),
  the problem tables (``odin_nmpc_tables.h``), both from
  :func:`~odin_cosim.control.fast_solver.generate_code`, and the driver
  ``odin_sqp.c`` unchanged;
* the generated ``odin_nmpc_design.h`` (:mod:`odin_cosim.exchange._controller_design`):
  dimensions, layouts, settings, tables, the variables;
* CasADi's HPIPM and BLASFEO: their headers in ``sources/``, the shared
  libraries ``libhpipm.so`` and ``libblasfeo.so.0`` in ``binaries/<platform>/``
  beside ``ODIN_NMPC.so`` and the solver library ``libodin_nmpc_solver.so``
  (found through its run path ``$ORIGIN``), and the installed Haswell BLASFEO
  (:mod:`odin_cosim.control.blasfeo`) as ``libblasfeo-haswell.so`` where there
  is one: ``ODIN_NMPC.so`` links no HPIPM, and at its first instantiation loads
  the BLASFEO for the CPU into the global scope, then the solver library
  (``solver_loader.h``), so the FMU runs on AVX2 kernels in any importer;
* ``resources/obstacles.csv`` and ``resources/path.csv`` (read at
  instantiation, so a user edits them without exporting again) and the
  licenses in ``documentation/licenses/``.

The compiled libraries are cached (``$XDG_CACHE_HOME/odin-cosim/controller-fmu/``)
under the SHA-256 of its sources, flags and compiler, so a second export of
the same design only zips.  Everything is built in a temporary folder and the
archive moved into place: a failed export leaves nothing behind.
"""

from __future__ import annotations

import hashlib
import os
import re
import shutil
import tempfile
import time
import zipfile
from dataclasses import dataclass
from pathlib import Path

import casadi as ca

from odin_cosim.compiler import CompilerError, compiler_command, compiler_version, run_compiler
from odin_cosim.control import blasfeo
from odin_cosim.control._hpipm_driver import driver_source
from odin_cosim.control.estimator import observer_step_function
from odin_cosim.control.fast_solver import generate_code
from odin_cosim.errors import FMUError, InputError, ScenarioError
from odin_cosim.files import atomic_write_bytes, cache_home, temporary_name
from odin_cosim.control.native import SOURCE_CANDIDATES, nmpc_sources_dir
from odin_cosim.exchange import _controller_design as design_mod
from odin_cosim.fmu import _description
from odin_cosim.fmu.build import FMI_VERSIONS, _check_platform
from odin_cosim.provenance import VERSION

__all__ = ["FMU_NAME", "MODEL_IDENTIFIER", "LICENSE_ATTRIBUTE", "EXPORTABLE_SOLVERS", "ExportResult",
           "export_controller", "export_controller_result", "controller_sources_dir", "check_exportable"]

MODEL_IDENTIFIER = design_mod.MODEL_IDENTIFIER
"""Model identifier of the controller FMU."""
FMU_NAME = f"{MODEL_IDENTIFIER}.fmu"
"""File name of the exported FMU in the output folder."""
EXPORTABLE_SOLVERS = ("fast", "rti")
"""The ``[controller] solver`` values the FMU runs: the fast SQP in full at every update, or its real-time
iteration (``NMPC_RTI``: the preparation after an update's command, the feedback at the next update)."""

_PACKAGE_DIR = Path(__file__).resolve().parents[1]
_CHECKOUT_INCLUDE = _PACKAGE_DIR.parent / "fmus" / "odin" / "include"
_INSTALLED_INCLUDE = _PACKAGE_DIR / "fmu" / "csrc" / "include"
_HAND_WRITTEN = ("controller.h", "controller.c", "actuation.h", "actuation.c", "planning.h", "planning.c",
                 "observer.h", "observer.c", "ppoly.h", "ppoly.c", "resources.h", "resources.c", "reference.h",
                 "reference.c", "cosimulation.h", "cosimulation.c", "solver.h", "solver.c", "solver_loader.h", "solver_loader.c")
_C_SOURCES = ("cosimulation.c", "controller.c", "actuation.c", "planning.c", "observer.c", "resources.c",
              "reference.c", "ppoly.c", "solver_loader.c", "odin_nmpc_observer.c", "solver.c", "odin_nmpc_casadi.c")
"""What a build from ``sources/`` compiles into the one library (``buildDescription.xml``), after ``fmiN.c``."""
_GLUE_SOURCES = ("cosimulation.c", "controller.c", "actuation.c", "planning.c", "observer.c", "resources.c",
                 "reference.c", "ppoly.c", "solver_loader.c", "odin_nmpc_observer.c")
"""What the binary's ``ODIN_NMPC.so`` is compiled from, after ``fmiN.c`` (with ``NMPC_SPLIT_SOLVER``)."""
_SOLVER_SOURCES = ("solver.c", "odin_nmpc_casadi.c")
"""What the binary's ``libodin_nmpc_solver.so`` is compiled from (with ``NMPC_SOLVER_LIBRARY``)."""
SOLVER_LIBRARY = "libodin_nmpc_solver.so"
"""The binary's solver library (``solver_loader.h``'s ``NMPC_SOLVER_LIBRARY_FILE``)."""
HASWELL_BLASFEO = "libblasfeo-haswell.so"
"""The Haswell BLASFEO in the binaries folder (``solver_loader.h``'s ``NMPC_HASWELL_BLASFEO_FILE``)."""
_PLATFORMS = {2: "linux64", 3: "x86_64-linux"}
_FMI_HEADERS = {2: ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h"),
                3: ("fmi3Functions.h", "fmi3FunctionTypes.h", "fmi3PlatformTypes.h")}
_HPIPM_HEADERS = ("hpipm_d_ocp_qp_dim.h", "hpipm_d_ocp_qp.h", "hpipm_d_ocp_qp_sol.h", "hpipm_d_ocp_qp_ipm.h",
                  "hpipm_d_part_cond.h")
_SHIPPED_LIBRARIES = ("libhpipm.so", "libblasfeo.so.0")
_COMPILE_FLAGS = ("-O2", "-fPIC", "-shared", "-std=c99", "-fvisibility=hidden")
_LINK = ("-lhpipm", "-Wl,--no-undefined", "-Wl,-rpath,$ORIGIN", "-lm")
"""Link arguments after ``-L <binaries>`` (the shipped libhpipm.so; it finds libblasfeo.so.0 by its own run path)."""
_GLUE_LINK = ("-Wl,--no-undefined", "-ldl", "-lpthread", "-lm")
"""Link arguments of the binary's ``ODIN_NMPC.so``: no HPIPM (it loads the solver library, solver_loader.c)."""
_ZIP_DATE = (1980, 1, 1, 0, 0, 0)
_CACHE_FORMAT = "odin-nmpc-fmu-2"
_UNITS = {**_description.UNIT_DEFINITIONS, "1/m2": {"m": -2}, "1/rad2": {"rad": -2},
          "1/N2": {"kg": -2, "m": -2, "s": 4}, "J": {"kg": 1, "m": 2, "s": -2}}
LICENSE_ATTRIBUTE = ("MIT (odin-cosim) AND BSD-2-Clause (HPIPM, BLASFEO, FMI headers); the CasADi-generated code "
                     "is not copyrighted, its CasADi templates MIT-0; see documentation/licenses/")
"""The ``license`` attribute of the model description."""


@dataclass(frozen=True)
class ExportResult:
    """What :func:`export_controller` wrote and how long it took."""

    path: Path
    """The FMU."""
    fmi_version: int
    """2 or 3."""
    compiled: bool
    """True when the library was compiled (False: from the cache)."""
    seconds: float
    """Wall time of the export (s)."""
    size: int
    """Size of the FMU (bytes)."""
    solver: str = "fast"
    """The solver it runs: ``"fast"`` (the SQP in full) or ``"rti"`` (the real-time iteration)."""
    haswell_blasfeo: bool = False
    """True when the binaries carry the Haswell BLASFEO beside the generic one (chosen at load by the CPU)."""


def controller_sources_dir() -> Path:
    """The folder of the controller FMU's hand-written C (``fmus/odin_nmpc`` or the wheel's package data)."""
    found = nmpc_sources_dir()
    if found is None:
        checkout, installed = SOURCE_CANDIDATES
        raise FMUError(f"the controller FMU's C sources are missing: neither {checkout} nor {installed} holds "
                       "controller.c (reinstall odin-cosim)")
    return found


def _fmi_include_dir() -> Path:
    for candidate in (_CHECKOUT_INCLUDE, _INSTALLED_INCLUDE):
        if (candidate / "fmi2Functions.h").is_file():
            return candidate
    raise FMUError(f"the FMI headers are missing: neither {_CHECKOUT_INCLUDE} nor {_INSTALLED_INCLUDE} holds them")


def _casadi_root() -> Path:
    return Path(ca.__file__).parent


def check_exportable(scenario) -> None:
    """Refuse, naming the key, what the controller FMU cannot be.

    Raises
    ------
    ScenarioError
        ``[controller] mode`` is not ``"nmpc"``, ``solver`` is not ``"fast"`` or ``"rti"``, the controller is a user's
        (``python`` / ``fmu``), or the scenario has a user ``[plant]``.
    """
    src, cfg = scenario.source, scenario.controller
    user = getattr(cfg, "user", None)
    if user is not None:
        key = "controller.fmu" if "fmu" in type(user).__name__.lower() else "controller.python"
        raise ScenarioError(src, key, "is a user's controller; only our NMPC-APF controller can be exported "
                                      "(remove the key)")
    if cfg.mode != "nmpc":
        raise ScenarioError(src, "controller.mode", f"= {cfg.mode!r}: only mode = \"nmpc\" (our controller) can be "
                                                    "exported; the published algorithm needs IPOPT")
    if cfg.solver not in EXPORTABLE_SOLVERS:
        raise ScenarioError(src, "controller.solver", f"= {cfg.solver!r}: the controller FMU runs the fast "
                                                      "solver (SQP/HPIPM in C), in full or as the real-time "
                                                      "iteration; set solver = \"fast\" or \"rti\"")
    if scenario.plant is not None:
        raise ScenarioError(src, "plant", "is a user's plant FMU; the exported controller is paired with the ODIN "
                                          "plant (ODIN.fmu) and its closed loop; remove [plant]")


def _header_closure(root: Path, names) -> list[str]:
    """The headers of ``root`` that ``names`` include, transitively (quoted includes found in ``root``)."""
    seen, todo = [], list(names)
    while todo:
        name = todo.pop()
        if name in seen or not (root / name).is_file():
            continue
        seen.append(name)
        text = (root / name).read_text(encoding="utf-8", errors="replace")
        todo += re.findall(r'#\s*include\s*[<"]([^>"]+)[>"]', text)
    return sorted(seen)


def _write_sources(out: Path, design, fmi_version: int) -> None:
    """Every source the binary is compiled from, flat in ``out`` (the FMU's ``sources/``)."""
    src = controller_sources_dir()
    out.mkdir(parents=True)
    for name in (*_HAND_WRITTEN, f"fmi{fmi_version}.c"):
        shutil.copyfile(src / name, out / name)
    for name in _FMI_HEADERS[fmi_version]:
        shutil.copyfile(_fmi_include_dir() / name, out / name)
    include = _casadi_root() / "include"
    for name in _header_closure(include, _HPIPM_HEADERS):
        shutil.copyfile(include / name, out / name)
    code = generate_code(design.tracking.problem)
    gen = ca.CodeGenerator("odin_nmpc_casadi.c", {"with_header": True, "with_export": False, "verbose": False})
    for fn in code.functions:
        gen.add(fn)
    gen.generate(str(out) + os.sep)
    observer = ca.CodeGenerator("odin_nmpc_observer.c", {"with_header": True, "with_export": False, "verbose": False})
    observer.add(observer_step_function())  # offset-free control's prediction (controller.c's observe)
    observer.generate(str(out) + os.sep)
    (out / "odin_nmpc_tables.h").write_text(code.tables, encoding="utf-8")
    (out / "odin_sqp.c").write_text(driver_source(), encoding="utf-8")


def _token(sources: Path, fmi_version: int, design) -> str:
    """The GUID / instantiation token: a hash of every source (the design header without its token) and the interface."""
    h = hashlib.sha256(f"{_CACHE_FORMAT}\0fmi{fmi_version}\0".encode())
    for path in sorted(sources.iterdir()):
        h.update(path.name.encode() + b"\0" + path.read_bytes())
    h.update(design_mod.design_header(design, "").encode())
    h.update(repr([(v.name, v.vr, v.start) for v in design.variables()]).encode())
    d = h.hexdigest()
    return "{" + f"{d[0:8]}-{d[8:12]}-{d[12:16]}-{d[16:20]}-{d[20:32]}" + "}"


def _build_key(sources: Path, compiler: tuple[str, ...]) -> str:
    h = hashlib.sha256(f"{_CACHE_FORMAT}\0{' '.join(compiler)}\0{compiler_version(compiler)}\0".encode())
    h.update(" ".join((*_COMPILE_FLAGS, *_LINK, *_GLUE_LINK, *_GLUE_SOURCES, *_SOLVER_SOURCES)).encode())
    for path in sorted(sources.iterdir()):
        h.update(path.name.encode() + b"\0" + path.read_bytes())
    for name in _SHIPPED_LIBRARIES:
        h.update((_casadi_root() / name).read_bytes())
    return h.hexdigest()


def _compile(sources: Path, binaries: Path, fmi_version: int, use_cache: bool) -> bool:
    """Compile ``ODIN_NMPC.so`` and ``libodin_nmpc_solver.so`` into ``binaries`` (or take them from the cache);
    True when compiled.

    The FMI functions and the controller go into ``ODIN_NMPC.so``, which links no HPIPM; the solver (the driver
    and the generated code) into ``libodin_nmpc_solver.so``, linked against the shipped ``libhpipm.so``.  At its
    first instantiation the FMU loads the BLASFEO for the CPU, then the solver (``solver_loader.h``).
    """
    compiler = compiler_command()
    key = _build_key(sources, compiler)
    folder = cache_home() / "controller-fmu" / key[:32]
    names = (f"{MODEL_IDENTIFIER}.so", SOLVER_LIBRARY)
    if use_cache and all((folder / name).is_file() for name in names):
        for name in names:
            shutil.copyfile(folder / name, binaries / name)
        return False
    glue = [str(sources / name) for name in (f"fmi{fmi_version}.c", *_GLUE_SOURCES)]
    solver = [str(sources / name) for name in _SOLVER_SOURCES]
    builds = (
        ([*_COMPILE_FLAGS, "-DNMPC_SPLIT_SOLVER", "-I", str(sources), "-o", str(binaries / names[0]), *glue,
          *_GLUE_LINK], "compiling the controller FMU"),
        ([*_COMPILE_FLAGS, "-DNMPC_SOLVER_LIBRARY", "-I", str(sources), "-o", str(binaries / names[1]), *solver,
          "-L", str(binaries), *_LINK], "compiling the controller FMU's solver"),
    )
    for args, what in builds:
        try:
            run_compiler(args, compiler=compiler, what=what, timeout=900)
        except CompilerError as exc:
            raise FMUError(str(exc)) from exc
    try:
        folder.mkdir(parents=True, exist_ok=True)
        for name in names:
            atomic_write_bytes(folder / name, (binaries / name).read_bytes())
    except OSError:
        pass  # a cache that cannot be written costs a compile next time, nothing else
    return True


def _ship_haswell_blasfeo(binaries: Path) -> bool:
    """Copy the installed Haswell BLASFEO (:mod:`odin_cosim.control.blasfeo`, SHA-256 checked) beside the solver;
    False when this installation has none (the FMU then runs on the generic one everywhere)."""
    installed = blasfeo.installed_haswell()
    if installed is None:
        return False
    shutil.copyfile(installed, binaries / HASWELL_BLASFEO)
    return True


def _model_description(design, fmi_version: int, token: str) -> str:
    variables = design.variables()
    if fmi_version == 2:
        declared = [v for v in variables if v.kind != "time"]  # implicit in FMI 2.0, as in the plant FMU
        outputs = [i + 1 for i, v in enumerate(declared) if v.causality == "output"]
    else:
        declared = [design_mod.CVariable(**{**v.__dict__, "type": "Float64" if v.type == "Real" else "Int32"})
                    for v in variables]
        outputs = [v.vr for v in declared if v.causality == "output"]
    rows = [design_mod.CVariable(**{**v.__dict__, "start": _start_text(v.start)}) for v in declared]
    units = sorted({v.unit for v in variables if v.unit is not None})
    sc = design.scenario
    model = {
        "model_identifier": MODEL_IDENTIFIER,
        "token_attribute": "guid" if fmi_version == 2 else "instantiationToken",
        "token": token,
        "description": (f"odin-cosim's NMPC-APF controller of the ODIN vehicle (exported from scenario {sc.name}): "
                        "a new command at every multiple of sample_time from the states, held between"),
        "version": VERSION,
        "casadi_version": ca.__version__,
        "license": LICENSE_ATTRIBUTE,
        "copyright": "Copyright (c) 2026 the odin-cosim authors; HPIPM and BLASFEO (c) 2019 Gianluca Frison",
        "sources": ["fmi2.c", *_C_SOURCES] if fmi_version == 2 else [],
        "units": [{"name": u, "base": list(_UNITS[u].items())} for u in units],
        "variables": rows,
        "outputs": outputs,
        "stop_time": repr(float(sc.duration)),
        "step_size": repr(float(design.tracking.sample_time)),
    }
    return _description._render(f"controller_fmi{fmi_version}.xml", m=model)


def _start_text(start) -> str | None:
    if start is None:
        return None
    return str(start) if isinstance(start, int) else repr(float(start))


def _build_description(fmi_version: int) -> str:
    libraries = [
        {"name": "hpipm", "version": "", "external": "false",
         "description": "HPIPM (BSD-2-Clause), CasADi's build, shipped as binaries/<platform>/libhpipm.so"},
        {"name": "blasfeo", "version": "", "external": "false",
         "description": "BLASFEO (BSD-2-Clause), needed by HPIPM, shipped as binaries/<platform>/libblasfeo.so.0"},
        {"name": "m", "version": "", "external": "true", "description": "the C math library (-lm)"},
    ]
    return _description._render(
        "controller_build_description.xml", model_identifier=MODEL_IDENTIFIER,
        description="link with -L<binaries> -lhpipm -Wl,-rpath,$ORIGIN -lm (HPIPM needs BLASFEO beside it)",
        compiler_options=" ".join(_COMPILE_FLAGS[:1] + _COMPILE_FLAGS[3:]),
        sources=[f"fmi{fmi_version}.c", *_C_SOURCES], libraries=libraries,
    )


def _write_documentation(root: Path, haswell: bool) -> None:
    licenses = root / "documentation" / "licenses"
    licenses.mkdir(parents=True)
    repo_license = _PACKAGE_DIR.parent / "LICENSE"
    ours = repo_license.read_text(encoding="utf-8") if repo_license.is_file() else _installed_license()
    (licenses / "odin-cosim-LICENSE.txt").write_text(ours, encoding="utf-8")
    casadi_licenses = _casadi_root() / "include" / "licenses"
    for name, folder in (("HPIPM-LICENSE.txt", "hpipm-external"), ("BLASFEO-LICENSE.txt", "blasfeo-external")):
        shutil.copyfile(casadi_licenses / folder / "LICENSE.txt", licenses / name)
    summary = _LICENSE_SUMMARY + (_HASWELL_LICENSE if haswell else "")
    (licenses / "license.txt").write_text(summary, encoding="utf-8")


def _installed_license() -> str:
    from importlib import metadata

    dist = metadata.distribution("odin-cosim")
    for f in dist.files or ():
        if f.name == "LICENSE":
            return f.read_text()
    raise FMUError("odin-cosim's LICENSE is not installed; it must ship in the FMU's documentation/licenses/")


_LICENSE_SUMMARY = """\
ODIN_NMPC.fmu -- what it bundles and under which terms

* The controller's hand-written C (sources/controller.c, actuation.c, planning.c, observer.c, resources.c,
  reference.c, cosimulation.c, fmi2.c/fmi3.c, solver.c, solver_loader.c and their
  headers; the binaries' ODIN_NMPC.so and libodin_nmpc_solver.so are built from them), the
  fast solver's driver sources/odin_sqp.c and the generated odin_nmpc_design.h and
  odin_nmpc_tables.h: odin-cosim, MIT License (odin-cosim-LICENSE.txt).
* sources/odin_nmpc_casadi.c/.h: generated by CasADi.  As their header says, the
  content generated by CasADi is not copyrighted and the template code copied
  from CasADi is permissively licensed (MIT-0).
* HPIPM (binaries/<platform>/libhpipm.so, sources/hpipm_*.h): BSD-2-Clause,
  Copyright (C) 2019 Gianluca Frison (HPIPM-LICENSE.txt).
* BLASFEO (binaries/<platform>/libblasfeo.so.0, sources/blasfeo_*.h):
  BSD-2-Clause, Copyright (C) 2019 Gianluca Frison (BLASFEO-LICENSE.txt).
  Both libraries are the builds shipped with CasADi.
* The FMI headers (sources/fmi*.h): BSD-2-Clause, Modelica Association.
"""
_HASWELL_LICENSE = f"""\
* BLASFEO built for x86-64 Haswell (AVX2, FMA), binaries/<platform>/{HASWELL_BLASFEO}:
  BSD-2-Clause, Copyright (C) 2019 Gianluca Frison (BLASFEO-LICENSE.txt), the acados
  project's build from the PyPI wheel {blasfeo.HASWELL_WHEEL} (SHA-256 of the file
  {blasfeo.HASWELL_SHA256}).  Loaded instead of the generic one where the CPU has
  AVX2 and FMA (sources/solver_loader.h).
"""


def _zip(root: Path, archive: Path) -> None:
    with zipfile.ZipFile(archive, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        for path in sorted(p for p in root.rglob("*") if p.is_file()):
            info = zipfile.ZipInfo(path.relative_to(root).as_posix(), date_time=_ZIP_DATE)
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = (0o755 if path.suffix == ".so" or ".so." in path.name else 0o644) << 16
            zf.writestr(info, path.read_bytes())


def _assemble(work: Path, design, fmi_version: int, use_cache: bool) -> tuple[bool, bool]:
    """The FMU's folder in ``work``; (whether the libraries were compiled, whether the Haswell BLASFEO is shipped)."""
    sources = work / "sources"
    _write_sources(sources, design, fmi_version)
    # the token hashes every source but the design header, which then carries it
    token = _token(sources, fmi_version, design)
    (sources / "odin_nmpc_design.h").write_text(design_mod.design_header(design, token), encoding="utf-8")
    binaries = work / "binaries" / _PLATFORMS[fmi_version]
    binaries.mkdir(parents=True)
    for name in _SHIPPED_LIBRARIES:
        shutil.copyfile(_casadi_root() / name, binaries / name)
    compiled = _compile(sources, binaries, fmi_version, use_cache)
    haswell = _ship_haswell_blasfeo(binaries)
    (sources / "buildDescription.xml").write_text(_build_description(fmi_version), encoding="utf-8")
    (work / "modelDescription.xml").write_text(_model_description(design, fmi_version, token), encoding="utf-8")
    resources = work / "resources"
    resources.mkdir()
    (resources / "obstacles.csv").write_text(design_mod.obstacles_csv(design.scenario.obstacles), encoding="utf-8")
    (resources / "path.csv").write_text(design_mod.path_csv(design.scenario.path), encoding="utf-8")
    _write_documentation(work, haswell)
    return compiled, haswell


def export_controller(scenario, out_dir, *, fmi_version: int = 2, obstacle_slots: int | None = None) -> Path:
    """Write ``out_dir/ODIN_NMPC.fmu``: the scenario's NMPC-APF controller as a Co-Simulation FMU.

    Parameters
    ----------
    scenario : odin_cosim.scenario.definition.Scenario
        An ``nmpc`` scenario with the fast solver (see :func:`check_exportable`).
    out_dir : path-like
        The folder to write into (created).
    fmi_version : {2, 3}
        FMI 2.0 (``binaries/linux64``) or FMI 3.0 (``binaries/x86_64-linux``).
    obstacle_slots : int, optional
        Obstacles the OCP constrains at once, compiled in; default the scenario's
        (:func:`~odin_cosim.control.ocp_settings.obstacle_slots_for` its obstacle count, none without
        obstacles).  Give more to edit more obstacles into ``resources/obstacles.csv``.

    Returns
    -------
    pathlib.Path
        The FMU.

    Raises
    ------
    ScenarioError
        The scenario's controller cannot be exported (naming the key).
    InputError
        ``fmi_version`` or ``obstacle_slots`` is invalid.
    FMUError
        No C compiler, compiling failed, or not linux64.
    """
    return export_controller_result(scenario, out_dir, fmi_version=fmi_version, obstacle_slots=obstacle_slots).path


def export_controller_result(scenario, out_dir, *, fmi_version: int = 2, obstacle_slots: int | None = None,
                             use_cache: bool = True) -> ExportResult:
    """:func:`export_controller`, with the export's timing, size and whether it compiled.

    ``use_cache=False`` compiles even when the cache holds the library (to time a first export).
    """
    start = time.perf_counter()
    if isinstance(fmi_version, bool) or fmi_version not in FMI_VERSIONS:
        raise InputError(f"fmi_version={fmi_version!r} must be 2 or 3")
    if obstacle_slots is not None and (isinstance(obstacle_slots, bool) or not isinstance(obstacle_slots, int)
                                       or not 1 <= obstacle_slots <= 64):
        raise InputError(f"obstacle_slots={obstacle_slots!r} must be an integer from 1 to 64")
    check_exportable(scenario)
    _check_platform()
    design = design_mod.controller_design(scenario, obstacle_slots)
    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"cannot create the folder {str(out)!r}: {exc.strerror}") from exc
    target = (out / FMU_NAME).resolve()
    work = Path(tempfile.mkdtemp(prefix=".odin-nmpc-export-", dir=out))
    archive = temporary_name(target)
    try:
        compiled, haswell = _assemble(work, design, int(fmi_version), use_cache)
        _zip(work, archive)
        os.replace(archive, target)
    finally:
        archive.unlink(missing_ok=True)
        shutil.rmtree(work, ignore_errors=True)
    return ExportResult(target, int(fmi_version), compiled, time.perf_counter() - start, target.stat().st_size,
                        scenario.controller.solver, haswell)
