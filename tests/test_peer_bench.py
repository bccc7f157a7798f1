"""``odin-cosim bench --peer acados``: ours beside acados where the peer environment exists, ours alone where not."""

from __future__ import annotations

import pytest

from odin_cosim.cosim import peer_bench


def test_without_a_peer_environment_the_bench_says_so_in_one_line_and_gives_ours(tmp_path, monkeypatch):
    monkeypatch.setenv("ODIN_COSIM_PEER_VENV", str(tmp_path / "none"))
    document = peer_bench.peer_bench(duration=0.5)
    assert document["peer"].startswith("skipped: no peer environment at")
    assert set(document["solvers"]) == {"ours fast SQP", "ours RTI (feedback)"}
    for stats in document["solvers"].values():
        assert stats["updates"] >= 5 and 0.0 < stats["median_ms"] <= stats["p99_ms"] <= stats["max_ms"]
    table = peer_bench.format_table(document)
    assert "ours RTI (feedback)" in table and "skipped" in table.splitlines()[0]


def test_a_peer_environment_without_acados_is_named(tmp_path, monkeypatch):
    python = tmp_path / "venv" / "bin" / "python"
    python.parent.mkdir(parents=True)
    python.write_text("")
    monkeypatch.setenv("ODIN_COSIM_PEER_VENV", str(tmp_path / "venv"))
    result, why = peer_bench._run_peer(peer_bench.peer_python(), {})
    assert result is None and "no acados in" in why


def test_a_relative_peer_environment_is_found_from_the_peers_own_build_folder(tmp_path, monkeypatch):
    # the default is relative (build/peer-venv); the peer runs with its build folder as working directory
    target = tmp_path / "base-python"
    target.write_text("")
    python = tmp_path / "build" / "peer-venv" / "bin" / "python"
    python.parent.mkdir(parents=True)
    python.symlink_to(target)
    monkeypatch.chdir(tmp_path)
    monkeypatch.delenv("ODIN_COSIM_PEER_VENV", raising=False)
    assert peer_bench.peer_python() == python  # absolute, and the venv's own link, not the Python it points to
    result, why = peer_bench._run_peer(peer_bench.peer_python(), {})
    assert result is None and "no acados in" in why


@pytest.mark.slow
@pytest.mark.skipif(peer_bench.peer_python() is None, reason="no peer environment (make peer-bench)")
def test_acados_solves_the_same_updates():
    document = peer_bench.peer_bench(duration=1.0)
    assert {"acados SQP", "acados SQP-RTI"} <= set(document["solvers"]), document["peer"]
    assert document["solvers"]["acados SQP"]["updates"] >= 10
