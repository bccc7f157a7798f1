"""Every TOML, shell and Python example of the README and docs/ is loaded or run.

A fenced block is checked by its language and content:

- ``toml``: a scenario file is loaded with :func:`odin_cosim.load_scenario`, a
  campaign file with the campaign loader, a ``[requirements]`` file with
  ``verify --requirements``'s reader; a block right after the line
  ``<!-- example: fragment of a scenario file -->`` is a table shown apart (it names
  a file the reader supplies): it must be TOML whose tables the scenario schema
  knows, and is loaded into a scenario where it can be.
- ``sh``: every ``odin-cosim`` command line is parsed by the real parser (an
  unknown flag or a bad value fails), files it names inside the repository exist,
  ``make`` targets exist in the Makefile; other programs are from a known list.
- ``python``: run in a fresh folder, in a subprocess.
"""

from __future__ import annotations

import os
import re
import shlex
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
FRAGMENT = "<!-- example: fragment of a scenario file -->"
_FENCE = re.compile(r"^```(\w*)\s*$")
_OTHER_PROGRAMS = {"python3", "dask", "pip", ".venv/bin/pip", ".venv/bin/python", "cd", "git", "curl", "openssl", "for", "done"}


def _blocks():
    """(doc, line, language, text, fragment) of every fenced block."""
    out = []
    for doc in DOCS:
        lines = doc.read_text(encoding="utf-8").splitlines()
        i = 0
        while i < len(lines):
            m = _FENCE.match(lines[i])
            if not m:
                i += 1
                continue
            start, lang = i, m.group(1)
            j = i + 1
            while j < len(lines) and not lines[j].startswith("```"):
                j += 1
            fragment = start > 0 and lines[start - 1].strip() == FRAGMENT
            out.append((doc, start + 1, lang, "\n".join(lines[start + 1 : j]), fragment))
            i = j + 1
    return out


BLOCKS = _blocks()


def _ids(blocks):
    return [f"{doc.name}:{line}" for doc, line, *_ in blocks]


def _of(lang):
    return [b for b in BLOCKS if b[2] == lang]


def test_the_docs_have_examples_of_each_kind():
    """The extraction finds the README's examples (a change of fence style would skip them all)."""
    kinds = {b[2] for b in BLOCKS}
    assert {"toml", "sh", "python"} <= kinds
    assert len(_of("toml")) >= 4 and len(_of("sh")) >= 5


@pytest.mark.parametrize("block", _of("toml"), ids=_ids(_of("toml")))
def test_toml_example_loads(block, tmp_path):
    doc, line, _, text, fragment = block
    where = f"{doc.name}:{line}"
    data = tomllib.loads(text)
    if fragment:
        _check_fragment(data, where)
        return
    if "configs" in data:
        from odin_cosim.verify.campaign.spec import load_campaign

        path = tmp_path / "campaign.toml"
        path.write_text(text, encoding="utf-8")
        spec = load_campaign(path)
        assert spec.configs, where
    elif "boundary" in data:  # verify --method bisection's config (docs/perception-and-faults.md)
        from odin_cosim.verify.boundary import load_boundary_config

        path = tmp_path / "boundary.toml"
        path.write_text(text, encoding="utf-8")
        assert load_boundary_config(path, data).parameter, where
    elif "world" in data and set(data) <= {"controller", "vehicle", "world"}:  # a verify config with [world]
        from odin_cosim.verify.world_space import world_from_table

        world_from_table(data["world"], where)
    elif set(data) == {"requirements"}:
        from odin_cosim.scenario import Requirements

        Requirements.from_dict(data["requirements"])
    else:
        from odin_cosim import load_scenario

        path = tmp_path / "scenario.toml"
        path.write_text(text, encoding="utf-8")
        scenario = load_scenario(path)
        assert scenario.name == data["name"], where


def _check_fragment(data: dict, where: str) -> None:
    """A table shown apart: known top-level tables of a scenario, keys the schema accepts."""
    from odin_cosim.scenario import schema

    known = set(schema.TOP_KEYS)
    assert set(data) <= known, f"{where}: {sorted(set(data) - known)} are not scenario keys"
    if "plant" in data:
        plant = data["plant"]
        assert set(plant) <= {"fmu", "thrust", "current", "state"}, where
        assert str(plant["fmu"]).endswith(".fmu"), where
        assert len(plant.get("thrust", [0] * 8)) == 8 and len(plant.get("current", [0] * 3)) == 3, where
        assert len(plant.get("state", [0] * 12)) == 12, where


def _commands(text: str):
    """The command lines of a shell block: comments dropped, continuations joined, env assignments skipped."""
    joined = re.sub(r"\\\n\s*", " ", text)
    for raw in joined.splitlines():
        words = shlex.split(raw, comments=True)
        while words and re.fullmatch(r"[A-Z_][A-Z0-9_]*=.*", words[0]):
            words = words[1:]
        if words:
            yield from _split_chain(words)


def _split_chain(words):
    part = []
    for w in words:
        if w in ("&&", "||", ";", "|"):
            if part:
                yield part
            part = []
        else:
            part.append(w)
    if part:
        yield part


def _make_targets() -> set[str]:
    text = (ROOT / "Makefile").read_text(encoding="utf-8")
    return set(re.findall(r"^([A-Za-z][\w-]*):", text, flags=re.M))


_REPO_FILE = re.compile(r"^(campaigns|docs|examples|odin_cosim|fmus|tests|verification)/")


@pytest.mark.parametrize("block", _of("sh"), ids=_ids(_of("sh")))
def test_shell_example_parses(block):
    from odin_cosim.cli import build_parser

    doc, line, _, text, _ = block
    targets = _make_targets()
    seen = 0
    for words in _commands(text):
        seen += 1
        program, args = words[0], words[1:]
        where = f"{doc.name}:{line}: {' '.join(words)}"
        if program in ("odin-cosim", ".venv/bin/odin-cosim"):
            try:
                build_parser().parse_args(args)
            except SystemExit as exc:
                pytest.fail(f"{where}: the parser refused it (exit {exc.code})")
            for arg in args:
                if _REPO_FILE.match(arg):
                    assert (ROOT / arg).exists(), f"{where}: {arg} is not in the repository"
        elif program == "make":
            for target in args:
                assert target in targets, f"{where}: no make target {target!r}"
        else:
            assert program in _OTHER_PROGRAMS, f"{where}: {program!r} is not a known program of the examples"
    assert seen, f"{doc.name}:{line}: an empty shell block"


@pytest.mark.slow
@pytest.mark.parametrize("block", _of("python"), ids=_ids(_of("python")))
def test_python_example_runs(block, tmp_path):
    doc, line, _, text, _ = block
    proc = subprocess.run(
        [sys.executable, "-c", text], cwd=tmp_path, capture_output=True, text=True, timeout=600, check=False,
        env={**os.environ, "PYTHONPATH": str(ROOT)},  # this checkout's odin_cosim, whatever the venv installed
    )
    assert proc.returncode == 0, f"{doc.name}:{line} failed:\n{proc.stderr[-3000:]}"
