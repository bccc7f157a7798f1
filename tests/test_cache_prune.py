"""``odin-cosim cache info | prune``: the caches of compiled code, and making room (odin_cosim.caches).

The caches grow with every problem shape and every version of the generator (about 230 MB after a day of
this project's tests); everything in them is rebuilt on demand.  Pruning goes by last use (a cache hit
touches the library it loads), skips a solver folder whose lock is held, and leaves the output folders'
locks and the units ``fmu build`` installs alone.
"""

from __future__ import annotations

import fcntl
import os
import time
from pathlib import Path

import casadi as ca
import pytest

from odin_cosim import caches
from odin_cosim.cli import main

DAY = 86400.0


@pytest.fixture
def home(tmp_path, monkeypatch):
    """An empty cache home and solver cache of this test's own."""
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    monkeypatch.delenv(caches.SOLVER_CACHE_ENV, raising=False)
    root = tmp_path / "xdg" / "odin-cosim"
    (root / "nmpc").mkdir(parents=True)
    return root


def _aged(path: Path, days: float) -> Path:
    stamp = time.time() - days * DAY
    for p in [path, *path.rglob("*")] if path.is_dir() else [path]:
        os.utime(p, (stamp, stamp))
    return path


def _solver(root: Path, name: str, days: float, size: int = 1000) -> Path:
    entry = root / "nmpc" / name
    entry.mkdir()
    (entry / "lib.so").write_bytes(b"\0" * size)
    (entry / "manifest.json").write_text("{}")
    (entry / ".lock").touch()
    return _aged(entry, days)


def _file(folder: Path, name: str, days: float, size: int = 100) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / name).write_bytes(b"\0" * size)
    return _aged(folder / name, days)


def _filled(home: Path) -> dict:
    fmu = home / "controller-fmu" / "0123abcd"
    fmu.mkdir(parents=True)
    (fmu / "ODIN_NMPC.so").write_bytes(b"\0" * 500)
    return {
        "old solver": _solver(home, "odin_nmpc-aaaa", 40, 4000),
        "new solver": _solver(home, "odin_nmpc-bbbb", 1, 2000),
        "old object": _file(home / "nmpc" / "objects", "odin_fn_x-1.o", 50),
        "new object": _file(home / "nmpc" / "objects", "odin_fn_y-2.o", 2),
        "old problem": _file(home / "nmpc" / "problems", "k.npz", 35),
        "old fmu": _aged(fmu, 60),
        "old plotly": _file(home / "plotly", "plotly-abc.js.gz.b64", 45, 300),
        "output lock": _file(home / "locks", "0086.lock", 90),
        "installed units": _file(home / "solver-objects", "odin_fn_z-3.o", 90),
    }


def test_info_counts_every_kind(home):
    _filled(home)
    found = caches.summary()
    assert found.kinds == {"controller-fmu": (1, 500), "objects": (2, 200), "plotly": (1, 300), "problems": (1, 100),
                           "solver": (2, 6004)}
    assert found.solver_root == home / "nmpc" and found.total_bytes == 7104


def test_prune_by_age_removes_the_unused_and_nothing_else(home):
    made = _filled(home)
    dry = caches.prune(older_than_days=30, dry_run=True)
    assert {item.path for item in dry.removed} == {made[k] for k in ("old solver", "old object", "old problem",
                                                                      "old fmu", "old plotly")}
    assert all(path.exists() for path in made.values())  # a dry run removes nothing
    done = caches.prune(older_than_days=30)
    assert [item.path for item in done.removed] == [item.path for item in dry.removed]
    assert done.removed_bytes == 4000 + 2 + 100 + 100 + 500 + 300  # a solver folder counts its manifest too
    assert not any(made[k].exists() for k in ("old solver", "old object", "old problem", "old fmu", "old plotly"))
    assert all(made[k].exists() for k in ("new solver", "new object", "output lock", "installed units"))


def test_prune_to_a_size_removes_the_least_recently_used_first(home):
    made = _filled(home)
    done = caches.prune(max_bytes=2200)
    assert [item.path for item in done.removed] == [made["old fmu"], made["old object"], made["old plotly"],
                                                    made["old solver"], made["old problem"]]
    assert done.kept_bytes == 2002 + 100 <= 2200 and made["new solver"].exists() and made["new object"].exists()


def test_a_solver_folder_in_use_is_kept(home):
    made = _filled(home)
    with open(made["old solver"] / ".lock", "a") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)  # as a build or a load holds it
        done = caches.prune(older_than_days=30)
    assert [item.path for item in done.skipped] == [made["old solver"]]
    assert made["old solver"].exists() and not made["old fmu"].exists()


def test_a_cache_hit_marks_the_library_used(home, monkeypatch):
    """A library loaded from the cache gets a new modification time, so that pruning by age keeps it."""
    from odin_cosim.control.codegen_cache import load_or_build

    x = ca.SX.sym("x")
    square = ca.Function("odin_test_square", [x], [x * x])
    built = load_or_build([square], name="odin_test")
    library = Path(built.cache.path) / "lib.so"
    _aged(library, 100)
    again = load_or_build([square], name="odin_test")
    assert not again.cache.compiled
    assert time.time() - library.stat().st_mtime < 60
    assert caches.prune(older_than_days=30).removed == ()


def test_the_command_prints_and_refuses_bad_limits(home, capsys):
    made = _filled(home)
    assert main(["cache", "info"]) == 0
    out = capsys.readouterr().out
    assert f"solver cache: {home / 'nmpc'}" in out and "solver" in out and "total" in out
    assert main(["cache", "prune", "--max-size", "-1"]) == 2
    assert "--max-size -1: must be a finite number >= 0" in capsys.readouterr().err
    assert all(path.exists() for path in made.values())  # refused before anything was removed
    assert main(["cache", "prune", "--dry-run"]) == 0  # the default: unused for 30 days
    assert "would remove 5 items" in capsys.readouterr().out and made["old solver"].exists()
    assert main(["cache", "prune"]) == 0
    assert f"removed {made['old solver']} (solver, " in capsys.readouterr().out and not made["old solver"].exists()
