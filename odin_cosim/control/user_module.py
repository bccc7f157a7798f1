"""A user's controller module: finding it, importing it under a stable name, checking its factory.

``[controller] python = "module:factory"`` names a module by its dotted name.
It is looked for (:func:`locate_module`) first in the folder of the file that
names it (the scenario, the ``verify --config`` file or the campaign file),
then in each ``sys.path`` entry in order: ``module`` is the file
``ROOT/module.py`` (``a.b`` is ``ROOT/a/b.py``) or the package
``ROOT/module/__init__.py``.  The resolved scenario names the file found
(``python_file``); a scenario that gives ``python_file`` is not looked up.

Every module file is imported from its file (:func:`load_module`) under a name
of its own, ``_odin_user_<module>_<digest>``, where the digest is of the
file's absolute path and its bytes: two modules of the same name in two
folders never collide, one file imported twice is one module, and a file that
changed is imported again (a long-lived Dask worker picks up the new code).
While the module runs its top level, its ROOT folder is first on ``sys.path``
(it may import its neighbours), and a module of a package has that package
as ``__package__`` (relative imports work).

Finding and importing happen when the scenario is loaded
(:func:`resolve_python_controller`, called by the scenario layer): a module
that cannot be found or imported, a missing attribute and one that is not
callable are a :class:`~odin_cosim.errors.ScenarioError` naming the file and
the key (exit code 2).  Nothing here imports CasADi.
"""

from __future__ import annotations

import hashlib
import importlib.util
import sys
import traceback
from pathlib import Path

from odin_cosim.errors import InputError, ScenarioError, with_article
from odin_cosim.files import file_sha256, local_copy
from odin_cosim.scenario import user_files
from odin_cosim.scenario.user_controller import PythonControllerSpec

__all__ = [
    "MODULE_PREFIX",
    "locate_module",
    "search_roots",
    "load_module",
    "load_factory",
    "user_frame",
    "resolve_python_controller",
]

MODULE_PREFIX = "_odin_user_"
"""Start of the ``sys.modules`` name of every imported user module."""

_CALLABLES_SHOWN = 8
"""How many of a module's callables the message of a misspelt factory lists (then "... and N more")."""
_LOADED: dict[tuple[str, str], object] = {}
"""(absolute file, SHA-256 of its bytes) to the imported module."""


def search_roots(base_dir: Path) -> list[Path]:
    """Where a module is looked for, in order: ``base_dir``, then every ``sys.path`` folder (``""`` is the working folder)."""
    roots = [Path(base_dir)]
    for entry in sys.path:
        root = Path(entry) if entry else Path.cwd()
        if root.is_dir() and root not in roots:
            roots.append(root)
    return roots


def _candidates(root: Path, module: str) -> list[Path]:
    parts = module.split(".")
    return [root.joinpath(*parts[:-1], parts[-1] + ".py"), root.joinpath(*parts, "__init__.py")]


def locate_module(module: str, base_dir: Path) -> Path | None:
    """The file of the module ``module`` (dotted name) in :func:`search_roots` of ``base_dir``, or None."""
    for root in search_roots(base_dir):
        for path in _candidates(root, module):
            if path.is_file():
                return path.resolve()
    return None


def _root_of(module: str, file: Path) -> Path:
    """The folder ``module`` was found in, from its file (``ROOT/a/b.py`` of ``a.b`` is ROOT)."""
    depth = module.count(".") + (1 if file.name == "__init__.py" else 0)
    root = file.parent
    for _ in range(depth):
        root = root.parent
    return root


def user_frame(exc: BaseException, file: Path | None = None) -> str:
    """``" (blind.py:42)"``: where in the user's code ``exc`` was raised (its deepest frame in ``file``, else the last)."""
    if isinstance(exc, SyntaxError) and exc.filename:
        return f" ({Path(exc.filename).name}:{exc.lineno})"
    frames = traceback.extract_tb(exc.__traceback__)
    if not frames:
        return ""
    mine = [f for f in frames if file is not None and Path(f.filename) == Path(file)]
    frame = (mine or frames)[-1]
    return f" ({Path(frame.filename).name}:{frame.lineno})"


def load_module(module: str, file: Path):
    """The user module ``module`` imported from ``file`` (once per file content; see the module docstring).

    Raises
    ------
    InputError
        The file cannot be read, or running its top level raised (the
        message quotes the exception and where in the file it was raised).
    """
    file = Path(file).resolve()
    try:
        digest = file_sha256(file)
    except OSError as exc:
        raise InputError(f"{file} cannot be read: {exc.strerror or exc}") from None
    key = (str(file), digest)
    if key in _LOADED:
        return _LOADED[key]
    token = hashlib.sha256(f"{file}\0{digest}".encode()).hexdigest()[:16]
    name = f"{MODULE_PREFIX}{module.replace('.', '_')}_{token}"
    spec = importlib.util.spec_from_file_location(name, file)
    if spec is None or spec.loader is None:
        raise InputError(f"{file} cannot be imported as a Python module")
    loaded = importlib.util.module_from_spec(spec)
    package = module.rpartition(".")[0] if file.name != "__init__.py" else module
    if package:
        loaded.__package__ = package  # relative imports resolve in the module's own package
    root = str(_root_of(module, file))
    sys.modules[name] = loaded
    sys.path.insert(0, root)
    try:
        spec.loader.exec_module(loaded)
    except Exception as exc:  # noqa: BLE001 - the user's top level may raise anything: reported, not raised
        sys.modules.pop(name, None)
        raise InputError(f"importing {file} raised {type(exc).__name__}: {exc}{user_frame(exc, file)}") from None
    finally:
        try:
            sys.path.remove(root)
        except ValueError:  # the module removed it itself
            pass
    _LOADED[key] = loaded
    return loaded


def load_factory(spec: PythonControllerSpec):
    """The factory of ``spec``, imported (from a shipped copy of its file, on a Dask worker that has one).

    Raises
    ------
    InputError
        The file is missing or cannot be imported, it has no such attribute,
        or the attribute is not callable.
    """
    file = local_copy(spec.file)
    if not Path(file).is_file():
        raise InputError(f"the module file {str(spec.file)!r} does not exist")
    module = load_module(spec.module, file)
    if not hasattr(module, spec.factory):
        public = sorted(n for n, v in vars(module).items() if callable(v) and not n.startswith("_"))
        shown = public[:_CALLABLES_SHOWN]
        more = f", ... and {len(public) - len(shown)} more" if len(public) > len(shown) else ""
        hint = f" (its callables: {', '.join(shown)}{more})" if public else ""
        raise InputError(f"module {spec.module!r} ({spec.file}) has no attribute {spec.factory!r}{hint}")
    factory = getattr(module, spec.factory)
    if not callable(factory):
        raise InputError(f"{spec.factory!r} of module {spec.module!r} ({spec.file}) is not callable "
                         f"(it is {with_article(type(factory).__name__)}): it must be factory(scenario) -> controller")
    return factory


def resolve_python_controller(module: str, factory: str, given: Path | None, base_dir: Path, source: str,
                              prefix: str = "controller.") -> PythonControllerSpec:
    """Find the module (unless its file is ``given``), import it and check its factory; the spec with the file.

    Parameters
    ----------
    module, factory : str
        From ``python = "module:factory"``.
    given : Path, optional
        ``python_file`` (absolute): the module's file, not looked up.
    base_dir : Path
        The folder of the file that names the module (looked in first).
    source : str
        That file, for messages.

    Raises
    ------
    ScenarioError
        Naming ``source``, the key and the problem.
    """
    field = f"{prefix}python_file" if given is not None else f"{prefix}python"
    if given is None:
        found = locate_module(module, base_dir)
        if found is None:
            raise ScenarioError(source, field, f"= '{module}:{factory}': no module {module!r} next to {source} "
                                f"({base_dir}) nor on sys.path (looked for {'/'.join(module.split('.'))}.py "
                                "and a package of that name)")
        given = found
    spec = PythonControllerSpec(module, factory, Path(given))
    try:
        load_factory(spec)
    except InputError as exc:
        raise ScenarioError(source, field, f"= {str(given) if field.endswith('_file') else spec.name!r}: {exc}") from None
    return spec


user_files.register(user_files.PYTHON_CONTROLLER, resolve_python_controller)
