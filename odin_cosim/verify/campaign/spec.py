"""Campaign files: what to run (a scenario source), with which controllers, judged against what.

The layout (docs/file-formats.md, "Campaigns")::

    name = "fields-200"            # letters, digits, - and _
    seed = 7                       # >= 0; scenario i is a pure function of (seed, i)
    runs = 200                     # scenarios per configuration
    [fields]                       # seeded random fields (keys of RandomFieldSettings), or
    # [grid]                       #   base = "paper-3d" (or a .toml path) and "dotted.key" = [values...], or
    # scenarios = "folder/"        #   a folder of scenario files (sorted by name)
    [requirements]                 # odin_cosim.scenario.requirements.Requirements (and [requirements.stl])
    [acceptance]                   # optional: max_collision_rate, max_violation_rate, ...
    [[configs]]                    # one or more: name plus keys of a scenario's [controller] table
    name = "ours"
    [[configs]]                    # a user's controller: python = "module:factory" (the module next to
    name = "blind"                 #   this file or on sys.path) or fmu = "file.fmu" (relative to this file)
    python = "blind:factory"

:func:`load_campaign` validates the whole file before anything runs: the
first scenario of random fields under every configuration, and every scenario
of a grid or a folder; a problem raises
:class:`~odin_cosim.errors.ScenarioError` naming the file, the field and the
problem (the CLI exits with code 2 and writes nothing).  The other random
fields are made where and when they run (:meth:`CampaignSpec.scenario_text`,
from :class:`CampaignParcel`, on the worker): field ``i`` is a pure function of
``(seed, i)``, and one that fails validation is a failed run of its own.
"""

from __future__ import annotations

import copy
import hashlib
import json
import math
import pickle
from collections import OrderedDict
from dataclasses import dataclass, field
from pathlib import Path

from odin_cosim.scenario import schema
from odin_cosim.scenario.requirements import Requirements, RequirementsError
from odin_cosim.scenario.definition import (
    requirements_error,
    CONTROLLER_TABLE_KEYS,
    Scenario,
    apply_controller_overrides,
    builtin_names,
)
from odin_cosim.cosim.loading import load_scenario, resolve_controller_table, scenario_from_dict
from odin_cosim.errors import ScenarioError
from odin_cosim.files import read_toml
from odin_cosim.verify.campaign.fields import FIELD_KEYS, RandomFieldSettings, random_field
from odin_cosim.verify.campaign.world_fields import WORLD_TABLES, WorldSampling, world_sampling

__all__ = [
    "CAMPAIGN_KEYS",
    "ACCEPTANCE_KEYS",
    "Acceptance",
    "ConfigSpec",
    "GridSource",
    "FolderSource",
    "CampaignSpec",
    "CampaignParcel",
    "load_campaign",
    "campaign_from_dict",
]

CAMPAIGN_KEYS = ("name", "seed", "runs", "fields", "grid", "scenarios", "requirements", "acceptance", "configs",
                 *WORLD_TABLES)
"""Keys allowed at the top level of a campaign file."""
ACCEPTANCE_KEYS = ("max_collision_rate", "max_violation_rate", "max_goal_missed_rate", "max_failed_rate",
                   "max_stl_violation_rate")
"""Keys of the ``[acceptance]`` table: bounds on the 95 % upper confidence limit of each rate."""


@dataclass(frozen=True)
class Acceptance:
    """The gate of a campaign: each rate's exact 95 % upper bound must not exceed its limit (None: no limit)."""

    max_collision_rate: float | None = None
    """Runs with a step of hull clearance < 0."""
    max_violation_rate: float | None = None
    """Runs with a step of hull clearance < ``requirements.min_clearance_m``."""
    max_goal_missed_rate: float | None = None
    """Runs that end farther than ``requirements.goal_tolerance_m`` from the goal."""
    max_failed_rate: float | None = None
    """Runs that raised or lost their worker (any failed run also makes the exit code 1)."""
    max_stl_violation_rate: float | None = None
    """Runs that violate an STL formula of ``[requirements.stl]`` (robustness < 0), for each formula."""

    def limits(self) -> dict[str, float]:
        """The limits that are set, by key."""
        return {k: getattr(self, k) for k in ACCEPTANCE_KEYS if getattr(self, k) is not None}


@dataclass(frozen=True)
class ConfigSpec:
    """One controller configuration: a name and ``[controller]`` overrides."""

    name: str
    """Name (letters, digits, ``-``, ``_``), unique in the campaign."""
    controller: tuple[tuple[str, object], ...] = ()
    """The overrides as sorted ``(key, value)`` pairs (a user's controller resolved: ``python_file``, an absolute ``fmu``)."""

    def table(self) -> dict:
        """The overrides as a ``[controller]`` table."""
        return dict(self.controller)

    def identity(self) -> dict:
        """Which controller this configuration runs (:func:`odin_cosim.cosim.identity.identity_of_table`)."""
        from odin_cosim.cosim.identity import identity_of_table

        return identity_of_table(self.table(), f"configuration {self.name!r}")

    def user_file(self) -> Path | None:
        """The file of the user's controller of this configuration (module or FMU), None for ours."""
        table = self.table()
        value = table.get("python_file", table.get("fmu"))
        return None if value is None else Path(value)


@dataclass(frozen=True)
class GridSource:
    """A grid over named parameters of a base scenario table."""

    base: dict = field(compare=False)
    """The base scenario as a resolved table."""
    base_name: str = ""
    """What ``base`` named (a built-in or a file)."""
    parameters: tuple[tuple[str, tuple], ...] = ()
    """``(dotted key, values)`` in file order; the first key varies slowest."""

    @property
    def size(self) -> int:
        """Number of grid points."""
        return math.prod(len(v) for _, v in self.parameters)

    def point(self, index: int) -> dict:
        """The ``index``-th grid point as ``{dotted key: value}`` (the order of ``itertools.product``)."""
        if not 0 <= index < self.size:
            raise IndexError(f"grid point {index} is outside the grid's {self.size} points")
        picks = []
        for _, values in reversed(self.parameters):  # the last key varies fastest
            index, j = divmod(index, len(values))
            picks.append(values[j])
        return {k: v for (k, _), v in zip(self.parameters, reversed(picks))}

    def table(self, index: int) -> dict:
        """The base table with grid point ``index`` set."""
        data = copy.deepcopy(self.base)
        for key, value in self.point(index).items():
            _set_dotted(data, key, value)
        return data


@dataclass(frozen=True)
class FolderSource:
    """A folder of scenario files."""

    folder: Path
    """The folder (resolved)."""
    files: tuple[Path, ...]
    """Its ``*.toml`` files, sorted by name."""

    @property
    def size(self) -> int:
        """Number of scenario files."""
        return len(self.files)


@dataclass(frozen=True)
class CampaignSpec:
    """A validated campaign file."""

    name: str
    seed: int
    runs: int
    kind: str
    """``"fields"``, ``"grid"`` or ``"folder"``."""
    configs: tuple[ConfigSpec, ...]
    requirements: Requirements = field(default_factory=Requirements)
    acceptance: Acceptance = field(default_factory=Acceptance)
    fields: RandomFieldSettings | None = None
    grid: GridSource | None = None
    folder: FolderSource | None = None
    source: str = "<memory>"
    """The campaign file, for messages."""
    world: WorldSampling = field(default_factory=WorldSampling)
    """The world tables every scenario gets, and the figures sampled per field (``world_fields``)."""

    @property
    def size(self) -> int | None:
        """Scenarios the source holds (None: unbounded random fields)."""
        if self.kind == "grid":
            return self.grid.size
        if self.kind == "folder":
            return self.folder.size
        return None

    def with_runs(self, runs: int) -> "CampaignSpec":
        """The same campaign with ``runs`` scenarios per configuration (``--runs``)."""
        from dataclasses import replace

        _check_runs(self.source, "--runs", runs, self.size)
        return replace(self, runs=runs)

    def base_table(self, index: int) -> dict:
        """Scenario ``index`` as a table, before a configuration is applied."""
        if not isinstance(index, int) or index < 0:
            raise ValueError(f"index={index!r} must be an integer >= 0")
        if self.kind == "fields":
            data = random_field(self.seed, index, self.fields, name=self.name)
        elif self.kind == "grid":
            data = self.grid.table(index)
        else:
            data = read_toml(self.folder.files[index])
        return data if self.world.empty else self.world.apply(data, self.seed, index)

    def config_named(self, name: str) -> ConfigSpec:
        """The configuration called ``name``."""
        for config in self.configs:
            if config.name == name:
                return config
        raise KeyError(f"campaign {self.name!r} has no configuration {name!r}")

    def scenario(self, config: ConfigSpec, index: int, base: dict | None = None, where: str | None = None) -> Scenario:
        """Scenario ``index`` with configuration ``config`` applied (validated).

        ``base`` is :meth:`base_table` of ``index`` when the caller has it (it is not changed), and
        ``where`` what messages call it (default: the campaign file and the index, or the folder's file).
        """
        data = copy.deepcopy(base) if base is not None else self.base_table(index)
        data["name"] = f"{self.name}-{config.name}-{index:05d}"
        base_scenario = scenario_from_dict(data, source=where if where is not None else self._where(index))
        return _apply_config(base_scenario, config, self.source, self.configs.index(config))

    def scenarios_at(self, index: int) -> dict[str, Scenario]:
        """Scenario ``index`` under every configuration, by configuration name (the base drawn once)."""
        data = self.base_table(index)
        return {config.name: self.scenario(config, index, base=data) for config in self.configs}

    def scenario_text(self, config: str, index: int, base: dict | None = None, where: str | None = None) -> str:
        """The run ``(config, index)`` as a task runs it and the store keeps it: the resolved scenario, with
        the campaign's ``[requirements]`` (its metrics are judged against them), as TOML text.

        Raises
        ------
        ScenarioError
            When the scenario fails validation.
        """
        scenario = self.scenario(self.config_named(config), index, base=base, where=where)
        scenario = scenario.replace(requirements=self.requirements)
        return self._text_header(config, index) + scenario.to_toml()

    def invalid_text(self, config: str, index: int, base: dict | None, problem: str) -> str:
        """What the store keeps of a run whose scenario failed validation: the table drawn (when there is
        one) with the configuration's ``[controller]`` and the campaign's ``[requirements]``, as TOML text
        (``odin-cosim run`` on it repeats the message)."""
        header = self._text_header(config, index) + "".join(f"# Invalid: {line}\n" for line in problem.splitlines())
        if base is None:
            return header
        import tomli_w

        data = copy.deepcopy(base)
        data["name"] = f"{self.name}-{config}-{index:05d}"
        overrides = self.config_named(config).table()
        if overrides:
            data["controller"] = {**data.get("controller", {}), **overrides}
        data["requirements"] = self.requirements.to_dict()
        try:
            return header + tomli_w.dumps(data)
        except (TypeError, ValueError) as exc:  # a value TOML cannot hold: the header alone says why
            return header + f"# (the table drawn cannot be written as TOML: {exc})\n"

    def _text_header(self, config: str, index: int) -> str:
        return (
            f"# Campaign {self.name!r} (seed {self.seed}), configuration {config!r}, scenario {index}.\n"
            f"# Judged against [requirements] {json.dumps(self.requirements.to_dict())}\n"
        )

    def parcel(self) -> "CampaignParcel":
        """This campaign as its tasks carry it (:class:`CampaignParcel`); a folder's file list stays here
        (each task carries its own file's text and name)."""
        from dataclasses import replace

        if self.kind == "folder":
            return CampaignParcel.of(replace(self, folder=replace(self.folder, files=())))
        return CampaignParcel.of(self)

    def _where(self, index: int) -> str:
        if self.kind == "folder":
            return str(self.folder.files[index])
        if self.kind == "grid":
            return f"{self.source} [grid] point {index} ({_fmt_point(self.grid.point(index))})"
        return f"{self.source} [fields] scenario {index}"

    def fingerprint(self) -> str:
        """SHA-256 of what determines the runs (not ``runs`` nor ``[acceptance]``): resume checks it."""
        if self.kind == "fields":
            src = {"fields": self.fields.to_dict()}
        elif self.kind == "grid":
            src = {"grid": {"base": self.grid.base, "parameters": [[k, list(v)] for k, v in self.grid.parameters]}}
        else:
            src = {"folder": [[p.name, hashlib.sha256(p.read_bytes()).hexdigest()] for p in self.folder.files]}
        doc = {
            "name": self.name,
            "seed": self.seed,
            "source": src,
            "configs": [[c.name, [list(p) for p in c.controller]] for c in self.configs],
            "requirements": self.requirements.to_dict(),
        }
        if not self.world.empty:  # a campaign without world tables keeps its fingerprint
            doc["world"] = self.world.to_dict()
        users = {c.name: c.identity().get("sha256") for c in self.configs if c.user_file() is not None}
        if users:  # a user's changed module or FMU is another campaign (ours: the fingerprint as before)
            doc["controller_files"] = users
        return hashlib.sha256(json.dumps(doc, sort_keys=True, default=str).encode()).hexdigest()

    def user_files(self) -> dict[str, bytes]:
        """The files of the users' controllers (modules, FMUs) by absolute path, for workers without them."""
        return {str(p): p.read_bytes() for p in (c.user_file() for c in self.configs) if p is not None and p.is_file()}

    def summary(self) -> dict:
        """What the campaign is, for campaign.json and the report."""
        if self.kind == "fields":
            src = {"kind": "fields", "settings": self.fields.to_dict()}
        elif self.kind == "grid":
            src = {"kind": "grid", "base": self.grid.base_name, "parameters": {k: list(v) for k, v in self.grid.parameters}}
        else:
            src = {"kind": "folder", "folder": str(self.folder.folder), "files": len(self.folder.files)}
        return {
            "name": self.name,
            "seed": self.seed,
            "runs": self.runs,
            "source": src,
            "configs": {c.name: c.table() for c in self.configs},
            "controllers": {c.name: c.identity() for c in self.configs},
            "requirements": self.requirements.to_dict(),
            "acceptance": self.acceptance.limits(),
            "file": self.source,
            **({} if self.world.empty else {"world": self.world.to_dict()}),
        }


_PARCEL_CACHE_SIZE = 4
"""Campaigns a process keeps unpacked (:meth:`CampaignParcel.spec`)."""
_UNPACKED: OrderedDict[str, CampaignSpec] = OrderedDict()
"""This process's unpacked campaigns, by :attr:`CampaignParcel.key`, the most recent last."""


@dataclass(frozen=True)
class CampaignParcel:
    """A validated campaign as its tasks carry it: pickled once by the client, unpacked once per process.

    Every task of a campaign carries the same parcel (a few kB), so a worker makes
    scenario ``i`` itself (:meth:`CampaignSpec.scenario_text`) and needs neither
    the campaign file nor its folder.  A folder campaign's parcel holds no file
    list and its tasks carry their scenario file's text and name: the files stay
    on the client's machine.
    """

    key: str
    """SHA-256 of ``data``: a process unpacks each campaign once."""
    data: bytes = field(repr=False)
    """The pickled :class:`CampaignSpec`."""

    @classmethod
    def of(cls, spec: CampaignSpec) -> "CampaignParcel":
        """The parcel of ``spec``."""
        data = pickle.dumps(spec, protocol=pickle.HIGHEST_PROTOCOL)
        return cls(hashlib.sha256(data).hexdigest(), data)

    def spec(self) -> CampaignSpec:
        """The campaign, unpacked in this process once (the last few kept)."""
        spec = _UNPACKED.get(self.key)
        if spec is None:
            spec = pickle.loads(self.data)  # noqa: S301 - our own client's pickle, as every Dask task argument is
            _UNPACKED[self.key] = spec
            while len(_UNPACKED) > _PARCEL_CACHE_SIZE:
                _UNPACKED.popitem(last=False)
        else:
            _UNPACKED.move_to_end(self.key)
        return spec


# ---------------------------------------------------------------- helpers
def _fmt_point(point: dict) -> str:
    return ", ".join(f"{k} = {schema.fmt(v)}" for k, v in point.items())


def _set_dotted(data: dict, key: str, value) -> None:
    parts = key.split(".")
    node = data
    for j, part in enumerate(parts):
        last = j == len(parts) - 1
        if isinstance(node, list):
            if not part.isdigit() or int(part) >= len(node):
                raise KeyError(f"{'.'.join(parts[:j]) or '<top>'} has no item {part!r} (it has {len(node)})")
            if last:
                node[int(part)] = copy.deepcopy(value)
            else:
                node = node[int(part)]
        elif isinstance(node, dict):
            if last:
                node[part] = copy.deepcopy(value)
            else:
                node = node.setdefault(part, {})
        else:
            raise KeyError(f"{'.'.join(parts[:j])} is a value, not a table or array")


def _check_runs(source: str, field_name: str, runs, size: int | None) -> int:
    if isinstance(runs, bool) or not isinstance(runs, int) or runs < 1:
        raise ScenarioError(source, field_name, f"= {schema.fmt(runs)} must be an integer >= 1")
    if size is not None and runs > size:
        raise ScenarioError(source, field_name, f"= {runs} exceeds the {size} scenarios of the source")
    return runs


def _apply_config(base: Scenario, config: ConfigSpec, source: str, j: int) -> Scenario:
    try:
        return apply_controller_overrides(base, config.table(), source)
    except ScenarioError as exc:
        key = exc.field.removeprefix("controller.") if exc.field else ""
        raise ScenarioError(source, f"configs[{j}].{key}" if key else f"configs[{j}]",
                            f"{exc.problem} (configuration {config.name!r})") from None


def _name(source: str, field_name: str, value) -> str:
    if not isinstance(value, str) or not schema.NAME_PATTERN.fullmatch(value):
        raise ScenarioError(source, field_name, f"= {schema.fmt(value)} must be ASCII letters, digits, '-' and '_'")
    return value


def _fields(source: str, table) -> RandomFieldSettings:
    schema.require_table(source, "fields", table)
    schema.check_keys(source, "fields.", table, FIELD_KEYS)
    values = {}
    for key, value in table.items():
        if key in ("vehicles", "speeds"):
            value = [value] if isinstance(value, (str, int, float)) and not isinstance(value, bool) else value
            if not isinstance(value, list):
                raise ScenarioError(source, f"fields.{key}", f"= {schema.fmt(value)} must be an array")
            value = tuple(value)
        values[key] = value
    try:
        return RandomFieldSettings(**values)
    except ValueError as exc:
        key = str(exc).split(" ", 1)[0]
        rest = str(exc).split(" ", 1)[1] if " " in str(exc) else str(exc)
        raise ScenarioError(source, f"fields.{key}", rest) from None


def _resolve_path(source_file: Path | None, text: str) -> Path:
    p = Path(text)
    if not p.is_absolute() and source_file is not None:
        p = source_file.parent / p
    return p.resolve()


def _grid(source: str, table, source_file: Path | None) -> GridSource:
    schema.require_table(source, "grid", table)
    if "base" not in table:
        raise ScenarioError(source, "grid.base", "is missing (required: a built-in scenario name or a .toml file)")
    base_spec = table["base"]
    if not isinstance(base_spec, str):
        raise ScenarioError(source, "grid.base", f"= {schema.fmt(base_spec)} must be a string")
    if base_spec in builtin_names():
        spec = base_spec
    else:
        spec = _resolve_path(source_file, base_spec)
        if not spec.is_file():
            raise ScenarioError(source, "grid.base", f"= {base_spec!r} is neither a built-in scenario "
                                f"({', '.join(builtin_names())}) nor an existing .toml file")
    base = load_scenario(spec).to_dict()
    parameters = []
    for key, values in table.items():
        if key == "base":
            continue
        if not isinstance(values, list) or not values:
            raise ScenarioError(source, f"grid.{key}", f"= {schema.fmt(values)} must be a non-empty array of values")
        top = key.split(".")[0]
        if top not in schema.TOP_KEYS or top == "name":
            raise ScenarioError(source, f"grid.{key}", f"does not name a scenario field (top-level keys: "
                                f"{', '.join(k for k in schema.TOP_KEYS if k != 'name')})")
        try:
            _set_dotted(copy.deepcopy(base), key, values[0])
        except KeyError as exc:
            raise ScenarioError(source, f"grid.{key}", f"does not name a field of the base scenario: {exc.args[0]}") from None
        parameters.append((key, tuple(values)))
    if not parameters:
        raise ScenarioError(source, "grid", "names no parameter (add e.g. \"controller.d_safe\" = [0.1, 0.2])")
    return GridSource(base=base, base_name=str(base_spec), parameters=tuple(parameters))


def _folder(source: str, value, source_file: Path | None) -> FolderSource:
    if not isinstance(value, str):
        raise ScenarioError(source, "scenarios", f"= {schema.fmt(value)} must be a folder name (a string)")
    folder = _resolve_path(source_file, value)
    if not folder.is_dir():
        raise ScenarioError(source, "scenarios", f"= {value!r} is not a folder")
    files = tuple(sorted(folder.glob("*.toml")))
    if not files:
        raise ScenarioError(source, "scenarios", f"= {value!r} holds no .toml scenario file")
    return FolderSource(folder=folder, files=files)


def _configs(source: str, value) -> tuple[ConfigSpec, ...]:
    if not isinstance(value, list) or not value:
        raise ScenarioError(source, "configs", "must be one or more [[configs]] tables (each with a name)")
    out, seen = [], set()
    for j, table in enumerate(value):
        schema.require_table(source, f"configs[{j}]", table)
        if "name" not in table:
            raise ScenarioError(source, f"configs[{j}].name", "is missing (required)")
        name = _name(source, f"configs[{j}].name", table["name"])
        if name in seen:
            raise ScenarioError(source, f"configs[{j}].name", f"= {name!r} is used by an earlier configuration")
        seen.add(name)
        overrides = {k: v for k, v in table.items() if k != "name"}
        schema.check_keys(source, f"configs[{j}].", overrides, CONTROLLER_TABLE_KEYS)
        # a user's controller is found from the campaign file's folder and named absolutely (the tasks carry it)
        overrides = resolve_controller_table(overrides, source, prefix=f"configs[{j}].")
        out.append(ConfigSpec(name=name, controller=tuple(sorted(overrides.items()))))
    return tuple(out)


def _acceptance(source: str, table) -> Acceptance:
    if table is None:
        return Acceptance()
    schema.require_table(source, "acceptance", table)
    schema.check_keys(source, "acceptance.", table, ACCEPTANCE_KEYS)
    for key, value in table.items():
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not (0 <= value <= 1):
            raise ScenarioError(source, f"acceptance.{key}", f"= {schema.fmt(value)} must be a rate between 0 and 1")
    return Acceptance(**{k: float(v) for k, v in table.items()})


def campaign_from_dict(data, source: str = "<memory>", *, source_file: Path | None = None) -> CampaignSpec:
    """Validate a parsed campaign document; see the module docstring for the layout.

    Parameters
    ----------
    data : Mapping
        The parsed TOML.
    source : str
        The file name for messages.
    source_file : Path, optional
        The campaign file: relative ``scenarios`` and ``grid.base`` paths are relative to its folder.

    Raises
    ------
    ScenarioError
        Naming the file, the field and the problem.
    """
    schema.require_table(source, "<document>", data)
    schema.check_keys(source, "", data, CAMPAIGN_KEYS)
    for key in ("name", "configs"):
        if key not in data:
            raise ScenarioError(source, key, "is missing (required)")
    name = _name(source, "name", data["name"])
    seed = data.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ScenarioError(source, "seed", f"= {schema.fmt(seed)} must be an integer >= 0")
    given = [k for k in ("fields", "grid", "scenarios") if k in data]
    if len(given) != 1:
        problem = "name one scenario source: [fields], [grid] or scenarios = \"folder/\""
        raise ScenarioError(source, " and ".join(given) if given else "fields", f"{'conflict: ' if given else 'missing: '}{problem}")
    kind = {"fields": "fields", "grid": "grid", "scenarios": "folder"}[given[0]]
    settings = grid = folder = None
    world, fields_table = world_sampling(data, data.get("fields") if kind == "fields" else None, source)
    if kind == "fields":
        settings = _fields(source, fields_table)
        size = None
    elif kind == "grid":
        grid = _grid(source, data["grid"], source_file)
        size = grid.size
    else:
        folder = _folder(source, data["scenarios"], source_file)
        size = folder.size
    if "runs" in data:
        runs = _check_runs(source, "runs", data["runs"], size)
    elif size is None:
        raise ScenarioError(source, "runs", "is missing (required with [fields]: how many random fields)")
    else:
        runs = size
    try:
        requirements = Requirements.from_dict(data.get("requirements"))
    except RequirementsError as exc:
        raise requirements_error(source, exc) from None
    acceptance = _acceptance(source, data.get("acceptance"))
    if acceptance.max_stl_violation_rate is not None and not requirements.stl:
        raise ScenarioError(source, "acceptance.max_stl_violation_rate",
                            "bounds the STL formulas, but [requirements.stl] holds none")
    spec = CampaignSpec(
        name=name,
        seed=seed,
        runs=runs,
        kind=kind,
        configs=_configs(source, data["configs"]),
        requirements=requirements,
        acceptance=acceptance,
        fields=settings,
        grid=grid,
        folder=folder,
        source=source,
        world=world,
    )
    # every configuration on the first scenario; a grid or a folder: every scenario
    for index in range(runs if kind != "fields" else 1):
        for config in spec.configs:
            scenario = spec.scenario(config, index)
            if requirements.stl:  # the formulas' time bounds against the scenario's communication step
                # and its duration where every run has it: a grid, a folder, fields with a fixed duration_s
                fixed = kind != "fields" or getattr(settings, "duration_s", None) is not None
                try:
                    requirements.check_period(scenario.communication_step, scenario.duration if fixed else None)
                except RequirementsError as exc:
                    raise requirements_error(source, exc) from None
    return spec


def load_campaign(path) -> CampaignSpec:
    """Read and validate the campaign file at ``path``.

    Raises
    ------
    ScenarioError
        When the file is missing, unreadable, not TOML or invalid (message names file, field, problem).
    """
    if not isinstance(path, (str, Path)):
        raise TypeError(f"path={path!r} must be a path")
    p = Path(path)
    source = str(path)
    data = read_toml(p, source, what="campaign file")
    return campaign_from_dict(data, source, source_file=p.resolve())
