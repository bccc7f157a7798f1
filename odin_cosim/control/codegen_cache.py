"""Compile CasADi functions to a shared library once and cache it on disk.

:func:`load_or_build` turns a list of :class:`casadi.Function` into functions
loaded with :func:`casadi.external` from a shared library that is generated
with :class:`casadi.CodeGenerator` (plus optional hand-written C appended to
it) and compiled with ``$CC -O2`` (``cc`` when ``CC`` is not set, as for the
FMU: :mod:`odin_cosim.compiler` finds and runs it).  The library is cached under a key: the SHA-256 of the whole C text (or,
when the caller can describe the code more cheaply than by generating it, of
its ``key_material``), the CasADi version, the compiler's command and version
line, the compiler flags and the link arguments.  Anything that changes the
code changes the key.  Install directories that the CasADi version already
pins (its headers and bundled libraries) enter the key by a name, not by their
path (``key_aliases``): a new virtual environment with the same CasADi reuses
the libraries built in another one.

A library is loaded once per process and entry (from a private copy, see
:func:`_load`) and shared by every caller, also through :mod:`ctypes`: it must
keep no mutable state in globals (the fast solver's driver keeps its state in a
struct per instance).

Layout of the cache (default ``~/.cache/odin-cosim/nmpc/``, overridden by
``$ODIN_COSIM_CACHE`` or an explicit directory)::

    <root>/<name>-<key[:20]>/
        lib.so          the compiled library
        source.c        the generated C text (kept for inspection)
        manifest.json   key, SHA-256 of lib.so, CasADi version, flags, the units linked
    <root>/objects/
        odin_fn_<text hash>-<build hash>.o   compiled units, by content

The C text is cut into units (:mod:`~odin_cosim.control.codegen_split`): each
long straight-line function in a unit of its own, named by the SHA-256 of its
text, and the rest.  A unit's object file is named by that text and by the
compiler, its version and the flags, so it is the same file for every library
that has the same function (another obstacle count has the same dynamics
cores, the same cost): a build looks for each unit in ``objects/``, then in
the folder of units compiled when the package was set up
(:func:`prebuilt_objects_dir`, filled by ``odin-cosim fmu build``), compiles
the missing ones and the rest at once, one compiler per core, and links them.
Every object is compiled under a temporary name in the cache root and renamed
into place, so a crash leaves no half-written object under a valid name.

An entry is used only when its manifest names the same key, the library's
checksum matches the manifest, the library loads, and the key embedded in the
library (a generated function returning the key's bytes) matches too.
Otherwise the entry is corrupt or stale and is rebuilt.  Every file is written
to a temporary name and moved into place with :func:`os.replace`, the manifest
last, so a crash never leaves a half-written entry that looks valid; a lock
file serializes concurrent builds of one entry.
"""

from __future__ import annotations

import concurrent.futures
import ctypes
import fcntl
import functools
import hashlib
import json
import logging
import os
import shutil
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np

from odin_cosim.compiler import CompilerError, compiler_command, compiler_version, run_compiler
from odin_cosim.control import codegen_split
from odin_cosim.caches import mark_used, solver_cache_root
from odin_cosim.files import atomic_write_bytes, temporary_name

__all__ = [
    "CompileError",
    "CacheResult",
    "CompiledFunctions",
    "DEFAULT_FLAGS",
    "OBJECTS_DIR",
    "PREBUILT_ENV",
    "cache_root",
    "compile_count",
    "compiler_command",
    "install_objects",
    "install_helpers",
    "prebuilt_helpers_dir",
    "load_or_build",
    "prebuilt_objects_dir",
]

LOG = logging.getLogger(__name__)
NOTICE = logging.getLogger("odin_cosim.notice")
"""What a user waits for: ``odin-cosim`` shows these lines on stderr (see :func:`odin_cosim.cli.main`)."""

DEFAULT_FLAGS: tuple[str, ...] = ("-O2", "-fPIC", "-shared")
"""Compiler flags of every build (part of the cache key)."""
OBJECTS_DIR = "objects"
"""The folder of the compiled units (:mod:`~odin_cosim.control.codegen_split`) in the cache root, by content."""
PREBUILT_ENV = "ODIN_COSIM_PREBUILT"
"""Environment variable naming the folder of the units compiled when the package was set up
(default :func:`prebuilt_objects_dir`); ``"none"``: no such folder."""
_KEY_FUNCTION = "cache_key_tag"
_LIB = "lib.so"
_SOURCE = "source.c"
_MANIFEST = "manifest.json"
_BUILDS = 0
_LOADED: dict[tuple[str, str], "CompiledFunctions"] = {}  # (entry, lib SHA-256) -> loaded once per process
_USED_OBJECTS: dict[str, Path] = {}
"""The object files of the units this process linked, by file name (for :func:`install_objects`)."""
_HASHED: dict[str, tuple[int, int, int, str]] = {}
"""SHA-256 of library files this process has read, by path, with the (inode, size, mtime) they had then."""


CompileError = CompilerError
"""Generating or compiling the C code failed (e.g. no ``gcc``): :class:`odin_cosim.compiler.CompilerError`."""


@dataclass(frozen=True)
class CacheResult:
    """How the library was obtained.

    Attributes
    ----------
    path : pathlib.Path
        The cache entry directory.
    key : str
        The cache key (hex SHA-256).
    compiled : bool
        True when this call ran the compiler.
    reason : str
        ``"hit"``, or why it compiled: ``"missing"``, ``"stale"``,
        ``"corrupt"`` or ``"unloadable"``.
    compile_s : float
        Wall time of code generation plus compilation (0 on a hit).
    """

    path: Path
    key: str
    compiled: bool
    reason: str
    compile_s: float


@dataclass(frozen=True)
class CompiledFunctions:
    """The loaded functions by name, the library itself and the cache outcome.

    Attributes
    ----------
    functions : dict of str to casadi.Function
        The functions loaded with :func:`casadi.external`.
    cache : CacheResult
        How the library was obtained by this call.
    library : ctypes.CDLL
        The same loaded library, for functions with a plain C interface.
    """

    functions: dict[str, ca.Function]
    cache: CacheResult
    library: ctypes.CDLL


def compile_count() -> int:
    """Number of compiler runs in this process (for tests and diagnostics)."""
    return _BUILDS


def cache_root(cache_dir=None) -> Path:
    """The cache root: ``cache_dir``, else ``$ODIN_COSIM_CACHE``, else ``$XDG_CACHE_HOME/odin-cosim/nmpc``.

    (:func:`odin_cosim.files.cache_home`: ``~/.cache/odin-cosim/nmpc`` when ``XDG_CACHE_HOME`` is unset.)
    """
    if cache_dir is not None:
        if not isinstance(cache_dir, (str, os.PathLike)):
            raise TypeError(f"cache_dir={cache_dir!r} must be a path")
        return Path(cache_dir)
    return solver_cache_root()


def _generate(functions: list[ca.Function], name: str) -> str:
    gen = ca.CodeGenerator(f"{name}.c", {"with_header": False, "mex": False, "verbose": False})
    for fn in functions:
        gen.add(fn)
    return gen.dump()


def _key_function(key: str) -> ca.Function:
    digest = np.frombuffer(bytes.fromhex(key), dtype=np.uint8).astype(float)
    return ca.Function(_KEY_FUNCTION, [], [ca.DM(digest)])


def _sha256_file(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _library_sha256(path: Path) -> str:
    """SHA-256 of a cache entry's library, read again only when its inode, size or mtime changed."""
    st = path.stat()
    known = _HASHED.get(str(path))
    if known is not None and known[:3] == (st.st_ino, st.st_size, st.st_mtime_ns):
        return known[3]
    digest = _sha256_file(path)
    _HASHED[str(path)] = (st.st_ino, st.st_size, st.st_mtime_ns, digest)
    return digest


def _rehashed_not(path: Path, digest: str) -> None:
    """After :func:`~odin_cosim.caches.mark_used` of a library just checked: its new time with the same digest, so
    that the next check in this process does not read the whole file again (about 1 ms per solver made)."""
    try:
        st = path.stat()
    except OSError:
        return
    _HASHED[str(path)] = (st.st_ino, st.st_size, st.st_mtime_ns, digest)


def _load(entry: Path, names: list[str], key: str, lib_sha256: str, result: CacheResult) -> CompiledFunctions:
    """Every function of the entry's library, loaded once per process from a private copy.

    The copy has a unique path, so the dynamic loader never hands back a
    library loaded earlier under the same name, and a later change to the
    cache file cannot affect the mapped code.  Later calls for the same entry
    and library checksum share the loaded library.  Raises
    RuntimeError/ValueError on any mismatch.
    """
    loaded = _LOADED.get((str(entry), lib_sha256))
    if loaded is not None:
        return CompiledFunctions(loaded.functions, result, loaded.library)
    tmpdir = Path(tempfile.mkdtemp(prefix="odin-nmpc-"))
    try:
        copy = tmpdir / f"{entry.name}.so"
        shutil.copyfile(entry / _LIB, copy)
        if _sha256_file(copy) != lib_sha256:
            raise ValueError("the library's checksum differs from the manifest")
        importer = ca.Importer(str(copy), "dll")
        embedded = np.array(ca.external(_KEY_FUNCTION, importer)()["o0"]).ravel()
        if embedded.size != 32 or bytes(embedded.astype(np.uint8)).hex() != key:
            raise ValueError("the key embedded in the library differs from the entry's key")
        functions = {n: ca.external(n, importer) for n in names}
        try:
            library = ctypes.CDLL(str(copy))  # the same mapping as the importer's
        except OSError as exc:
            raise RuntimeError(f"ctypes cannot load {copy}: {exc}") from exc
        loaded = CompiledFunctions(functions, result, library)
        _LOADED[(str(entry), lib_sha256)] = loaded
        return CompiledFunctions(functions, result, library)
    finally:
        shutil.rmtree(tmpdir, ignore_errors=True)


def _check(entry: Path, key: str, names: list[str]) -> tuple[str, CompiledFunctions | None]:
    manifest_path = entry / _MANIFEST
    if not manifest_path.is_file():
        return "missing", None
    try:
        manifest = json.loads(manifest_path.read_text())
    except (OSError, ValueError):
        return "corrupt", None
    if not isinstance(manifest, dict) or manifest.get("key") != key or manifest.get("functions") != names:
        return "stale", None
    lib = entry / _LIB
    expected = manifest.get("lib_sha256")
    if not lib.is_file() or _library_sha256(lib) != expected:
        return "corrupt", None
    for name in manifest.get("objects", []):  # what install_objects copies
        _USED_OBJECTS[name] = entry.parent / OBJECTS_DIR / name
    try:
        loaded = _load(entry, names, key, expected, CacheResult(entry, key, False, "hit", 0.0))
        mark_used(lib)  # its last use, for odin-cosim cache prune
        _rehashed_not(lib, expected)  # our own touch changed its time, not its bytes
        return "hit", loaded
    except (RuntimeError, ValueError) as exc:
        LOG.warning("cache entry %s does not load (%s); rebuilding", entry, exc)
        return "unloadable", None


def prebuilt_objects_dir() -> Path | None:
    """The folder of the units compiled when the package was set up, or None (``$ODIN_COSIM_PREBUILT=none``).

    ``$ODIN_COSIM_PREBUILT`` when set, else ``solver-objects`` beside the
    plant FMU (``build/fmu/`` in a source checkout, ``~/.cache/odin-cosim/``
    when installed: :func:`odin_cosim.fmu.build.default_fmu_path`), where
    ``odin-cosim fmu build`` (``make fmu``) puts the units of the built-in
    scenarios' solvers (:func:`install_objects`).
    """
    named = os.environ.get(PREBUILT_ENV, "").strip()
    if named:
        return None if named == "none" else Path(named)
    from odin_cosim.fmu.build import default_fmu_path

    return default_fmu_path().parent / "solver-objects"


HELPERS_DIR = "helpers"
"""The sub-folder of :func:`prebuilt_objects_dir` with the helper libraries a run compiles once
(:func:`odin_cosim.compiler.cached_library`'s ``prebuilt``): the controller's C, the clearance metrics."""


def prebuilt_helpers_dir() -> Path | None:
    """:data:`HELPERS_DIR` of :func:`prebuilt_objects_dir`, or None (``$ODIN_COSIM_PREBUILT=none``)."""
    objects = prebuilt_objects_dir()
    return None if objects is None else objects / HELPERS_DIR


def install_helpers(libraries, directory=None) -> int:
    """Copy the helper ``libraries`` (paths of :func:`~odin_cosim.compiler.cached_library`'s results) into
    ``directory`` (default :func:`prebuilt_helpers_dir`), so that a first run with an empty cache copies them
    instead of compiling them; returns how many were copied (those already there are kept)."""
    target = prebuilt_helpers_dir() if directory is None else Path(directory)
    if target is None:
        return 0
    target.mkdir(parents=True, exist_ok=True)
    copied = 0
    for path in map(Path, libraries):
        if path.is_file() and not (target / path.name).is_file():
            atomic_write_bytes(target / path.name, path.read_bytes())
            copied += 1
    return copied


def install_objects(directory=None) -> int:
    """Copy the object files of the units this process linked into ``directory`` (default :func:`prebuilt_objects_dir`).

    Returns how many files were copied (those already there are kept).  The
    files are content-addressed (the unit's text, the compiler and its
    flags), so a later build that needs one of them links it instead of
    compiling it, whatever cache root it uses.
    """
    target = prebuilt_objects_dir() if directory is None else Path(directory)
    if target is None:
        return 0
    target.mkdir(parents=True, exist_ok=True)
    copied = 0
    prebuilt = prebuilt_objects_dir()
    for name, path in sorted(_USED_OBJECTS.items()):
        if not path.is_file() and prebuilt is not None:
            path = prebuilt / name
        if not (target / name).is_file() and path.is_file():
            atomic_write_bytes(target / name, path.read_bytes())
            copied += 1
    return copied


def _workers() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def _object_path(unit: codegen_split.ObjectUnit, build_key: str, objects: Path) -> tuple[str, Path | None]:
    """The object file name of ``unit`` and where it is already compiled (the cache's folder, then the prebuilt one)."""
    digest = hashlib.sha256(f"{unit.text}\0{build_key}".encode()).hexdigest()
    name = f"{unit.symbol}-{digest[:16]}.o"
    prebuilt = prebuilt_objects_dir()
    for folder in (objects, prebuilt):
        if folder is not None and (folder / name).is_file():
            if folder == objects:
                mark_used(folder / name)
            return name, folder / name
    return name, None


@functools.lru_cache(maxsize=1)
def _split_digest() -> str:
    """SHA-256 of :mod:`~odin_cosim.control.codegen_split` and of this module: how a library is cut into units
    and built (part of every key)."""
    h = hashlib.sha256()
    for path in (Path(codegen_split.__file__), Path(__file__)):
        h.update(path.read_bytes())
    return h.hexdigest()


def _extra_unit(function_names: list[str], extra_source: str) -> str:
    """``extra_source`` as a translation unit of its own: CasADi's types, the export macro, the prototypes."""
    head = ["/* hand-written C compiled apart from the generated code (odin_cosim.control.codegen_cache) */",
            "#ifndef casadi_real", "#define casadi_real double", "#endif",
            "#ifndef casadi_int", "#define casadi_int long long int", "#endif",
            "#ifndef CASADI_SYMBOL_EXPORT", "#define CASADI_SYMBOL_EXPORT", "#endif"]
    for fn in function_names:
        head.append(f"int {fn}(const casadi_real** arg, casadi_real** res, casadi_int* iw, casadi_real* w, int mem);")
        head.append(f"int {fn}_work(casadi_int *sz_arg, casadi_int* sz_res, casadi_int *sz_iw, casadi_int *sz_w);")
    return "\n".join(head) + "\n" + extra_source


def _build(
    entry: Path,
    source: str,
    key: str,
    compiler: tuple[str, ...],
    flags: tuple[str, ...],
    libraries: tuple[str, ...],
    names: list[str],
    object_key: str,
    extra: str | None = None,
) -> str:
    """Compile ``source`` into the entry's library: its straight-line units from the object store or in parallel.

    The units of :func:`codegen_split.split_source` already compiled (in the
    cache's ``objects/`` or the prebuilt folder) are linked as they are;
    the others, the first unit and ``extra`` (a unit of its own, if given)
    are compiled at once, one compiler per core, then everything is linked
    with ``flags`` and ``libraries``.
    """
    global _BUILDS
    entry.mkdir(parents=True, exist_ok=True)
    (entry / _MANIFEST).unlink(missing_ok=True)  # invalidate first: the entry is rebuilt
    atomic_write_bytes(entry / _SOURCE, (source + ("" if extra is None else "\n" + extra)).encode())
    first, units = codegen_split.split_source(source)
    objects = entry.parent / OBJECTS_DIR
    compile_flags = tuple(f for f in flags if f != "-shared")
    jobs, linked = [], []
    for unit in units:
        name, found = _object_path(unit, object_key, objects)
        if found is None:
            objects.mkdir(parents=True, exist_ok=True)
            found = objects / name
            jobs.append((unit.text, found, unit.symbol))
        linked.append(found)
        _USED_OBJECTS[name] = found
    work = Path(tempfile.mkdtemp(prefix=".build-", dir=entry))
    tmp_lib = temporary_name(entry / _LIB)  # the compiler writes it; moved into place when complete
    try:
        main_object = work / "first.o"
        sources = [(first, main_object, "first")] + jobs
        if extra is not None:
            sources.append((extra, work / "extra.o", "extra"))
        LOG.info("compiling %s: %d units at once, %d linked from the object store", entry.name, len(sources),
                 len(units) - len(jobs))

        def compile_unit(index: int) -> None:
            text, target, stem = sources[index]
            source_path = work / f"{stem}.c"  # its name is in the object: the same for every build of it
            source_path.write_text(text)
            tmp_object = work / f"{stem}.tmp.o"
            run_compiler([*compile_flags, "-c", str(source_path), "-o", str(tmp_object)], compiler=compiler,
                         what=f"compiling {entry.name} (unit {index} of {len(sources)})")
            os.replace(tmp_object, target)  # the work folder is in the cache root: an atomic rename

        _BUILDS += 1
        order = sorted(range(len(sources)), key=lambda i: -len(sources[i][0]))  # longest first
        with concurrent.futures.ThreadPoolExecutor(max_workers=min(_workers(), len(sources))) as pool:
            for done in [pool.submit(compile_unit, i) for i in order]:
                done.result()
        own = [main_object] + ([] if extra is None else [work / "extra.o"])
        args = [*flags, *(str(p) for p in own + linked), "-o", str(tmp_lib), *libraries, "-lm"]
        LOG.info("linking %s", " ".join([*compiler, *args]))
        run_compiler(args, compiler=compiler, what=f"linking {entry.name}")
        os.replace(tmp_lib, entry / _LIB)
    finally:
        tmp_lib.unlink(missing_ok=True)
        shutil.rmtree(work, ignore_errors=True)
    manifest = {
        "key": key,
        "lib_sha256": _sha256_file(entry / _LIB),
        "functions": names,
        "casadi": ca.__version__,
        "compiler": compiler_version(compiler),
        "compiler_command": list(compiler),
        "flags": list(flags),
        "libraries": list(libraries),
        "objects": [p.name for p in linked],
        "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
    }
    atomic_write_bytes(entry / _MANIFEST, json.dumps(manifest, indent=1).encode())
    return manifest["lib_sha256"]


def load_or_build(
    functions,
    *,
    name: str,
    cache_dir=None,
    flags: tuple[str, ...] = DEFAULT_FLAGS,
    extra_source: str = "",
    extra_unit: bool = False,
    extra_functions: tuple[str, ...] = (),
    libraries: tuple[str, ...] = (),
    key_material: str | None = None,
    function_names: tuple[str, ...] = (),
    key_aliases: tuple[tuple[str, str], ...] = (),
) -> CompiledFunctions:
    """Compiled versions of ``functions``, from the cache or freshly built.

    Parameters
    ----------
    functions : sequence of casadi.Function, or callable
        The functions to generate into one library (names must be unique).
        With ``key_material``, a callable returning ``(functions,
        extra_source)``, called only when the entry must be built.
    name : str
        Prefix of the cache entry directory (letters, digits, ``_``, ``-``).
    cache_dir : path-like, optional
        Cache root; see :func:`cache_root`.
    flags : tuple of str
        Compiler flags (part of the key), placed before the source file.
    extra_source : str
        Hand-written C appended to the generated code (part of the key); it
        may call the generated functions and define further functions with
        CasADi's external calling convention or a plain C interface.
    extra_unit : bool
        Compile ``extra_source`` as a translation unit of its own, in parallel
        with the rest (part of the key).  It then sees only ``casadi_real``,
        ``casadi_int``, ``CASADI_SYMBOL_EXPORT`` and the prototypes of the
        generated functions and of their ``_work`` functions.
    extra_functions : tuple of str
        Names of functions defined in ``extra_source`` to load with
        :func:`casadi.external` as well.
    libraries : tuple of str
        Linker arguments placed after the source file (part of the key),
        e.g. ``("-L/dir", "-lhpipm")``.
    key_material : str, optional
        Text that determines the generated code completely (e.g. a
        fingerprint of the problem plus the generator's own source): the key
        is computed from it instead of from the generated text, so a cache
        hit generates nothing.
    function_names : tuple of str
        With ``key_material``: the names of the generated functions.
    key_aliases : tuple of (str, str)
        ``(directory, name)`` pairs: in the flags and link arguments, the
        directory is replaced by its name before they enter the key.  Only for
        directories whose content the rest of the key already determines
        (e.g. CasADi's install, pinned by the CasADi version), and whose
        libraries are not found through a run path (which would tie the
        library to that directory).

    Returns
    -------
    CompiledFunctions
        The functions loaded with :func:`casadi.external`, by name, and the
        library.

    Raises
    ------
    CompileError
        The compiler is missing or failed.
    """
    lazy = key_material is not None
    if lazy:
        if not callable(functions):
            raise TypeError(f"functions={functions!r} must be a callable when key_material is given")
        if not isinstance(key_material, str) or not key_material:
            raise TypeError("key_material must be a non-empty str")
        names = list(function_names) + list(extra_functions)
    else:
        functions = list(functions)
        if not functions or not all(isinstance(f, ca.Function) for f in functions):
            raise TypeError(f"functions={functions!r} must be a non-empty sequence of casadi.Function")
        names = [f.name() for f in functions] + list(extra_functions)
    if not name or not all(c.isascii() and (c.isalnum() or c in "_-") for c in name):
        raise ValueError(f"name={name!r} must be non-empty ASCII letters, digits, '_' or '-'")
    if not isinstance(flags, tuple) or not all(isinstance(f, str) for f in flags):
        raise TypeError(f"flags={flags!r} must be a tuple of str")
    if not isinstance(extra_source, str):
        raise TypeError(f"extra_source={type(extra_source).__name__!r} must be str")
    if not isinstance(libraries, tuple) or not all(isinstance(f, str) for f in libraries):
        raise TypeError(f"libraries={libraries!r} must be a tuple of str")
    if not isinstance(key_aliases, tuple) or not all(
        isinstance(a, tuple) and len(a) == 2 and all(isinstance(v, str) and v for v in a) for a in key_aliases
    ):
        raise TypeError(f"key_aliases={key_aliases!r} must be a tuple of (directory, name) pairs of non-empty str")
    if not names or len(set(names)) != len(names) or _KEY_FUNCTION in names:
        raise ValueError(f"function names {names!r} must be unique, non-empty and not {_KEY_FUNCTION!r}")
    start = time.perf_counter()
    compiler = compiler_command()
    version = compiler_version(compiler)
    body = key_material if lazy else _generate(functions, name) + extra_source
    build_args = " ".join(flags) + "\0" + " ".join(libraries)
    for directory, alias in key_aliases:
        build_args = build_args.replace(directory, f"<{alias}>")
    key = hashlib.sha256(
        "\0".join([body, ca.__version__, version, " ".join(compiler), build_args, _split_digest(),
                   f"extra unit {bool(extra_unit)}"]).encode()
    ).hexdigest()
    object_key = "\0".join([version, " ".join(compiler), build_args.split("\0")[0], "compiled from <symbol>.c"])
    entry = cache_root(cache_dir) / f"{name}-{key[:20]}"
    entry.mkdir(parents=True, exist_ok=True)
    with open(entry / ".lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        reason, loaded = _check(entry, key, names)
        if loaded is not None:
            return loaded
        LOG.info("NMPC code cache %s: %s, building", entry, reason)
        NOTICE.info("compiling the NMPC solver for this problem shape (once: cached in %s)", entry.parent)
        if lazy:
            functions, extra_source = functions()
            functions = list(functions)
            if [f.name() for f in functions] != list(function_names):
                raise ValueError(f"the generated functions {[f.name() for f in functions]} are not {function_names}")
        generated = _generate([*functions, _key_function(key)], name)
        alone = _extra_unit([f.name() for f in functions], extra_source) if extra_unit and extra_source else None
        source = generated + ("" if alone is not None else extra_source)
        lib_sha256 = _build(entry, source, key, compiler, flags, libraries, names, object_key, alone)
        result = CacheResult(entry, key, True, reason, time.perf_counter() - start)
        try:
            return _load(entry, names, key, lib_sha256, result)
        except (RuntimeError, ValueError) as exc:
            shutil.rmtree(entry, ignore_errors=True)
            raise CompileError(f"the freshly built library {entry / _LIB} does not load: {exc}") from exc
