"""Every command that writes checks its ``--out`` (and ``--db``) before any work: exit 2, one line, nothing done."""

from __future__ import annotations

from pathlib import Path

import pytest

from odin_cosim.cli import main

CAMPAIGN = Path(__file__).resolve().parent.parent / "campaigns" / "fields-200.toml"


def _forbid(monkeypatch, target: str) -> None:
    def refuse(*args, **kwargs):
        raise AssertionError(f"{target} ran although --out was unusable")

    monkeypatch.setattr(target, refuse)


@pytest.fixture
def a_file(tmp_path) -> Path:
    path = tmp_path / "plain-file"
    path.write_text("not a folder\n", encoding="utf-8")
    return path


@pytest.mark.parametrize(
    ("argv", "forbidden"),
    [
        (["verify", "--out", "{file}/sub", "--no-progress"], "odin_cosim.verify.verification.run_verification"),
        (["linearize", "--out", "{file}/sub/lin.json"], "odin_cosim.verify.linear.analyze"),
        (["linearize", "--out", "{tmp}"], "odin_cosim.verify.linear.analyze"),
        (["bench", "--short", "--out", "{file}/bench.json"], "odin_cosim.cosim.bench.bench"),
        (["fmu", "build", "--out", "{file}/ODIN.fmu"], "odin_cosim.fmu.build.build_fmu"),
        (["campaign", str(CAMPAIGN), "--out", "{file}/c", "--no-progress"], "odin_cosim.verify.campaign.runner.run_campaign"),
        (["campaign", str(CAMPAIGN), "--out", "{tmp}/c", "--db", "{file}/x.db", "--no-progress"],
         "odin_cosim.verify.campaign.runner.run_campaign"),
        (["run", "paper-xy", "--out", "{file}/run", "--no-progress"], "odin_cosim.cosim.master.run_scenario"),
    ],
    ids=["verify", "linearize", "linearize-folder", "bench", "fmu-build", "campaign", "campaign-db", "run"],
)
def test_unusable_out_is_refused_before_any_work(argv, forbidden, a_file, tmp_path, monkeypatch, capsys):
    _forbid(monkeypatch, forbidden)
    args = [a.format(file=a_file, tmp=tmp_path) for a in argv]
    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert err.startswith("odin-cosim: error: --") and str(a_file if "{file}" in " ".join(argv) else tmp_path) in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["plain-file"]


def test_fmu_validate_of_a_missing_file_exits_2(tmp_path, capsys):
    assert main(["fmu", "validate", str(tmp_path / "none.fmu")]) == 2
    assert "none.fmu: does not exist" in capsys.readouterr().err
    assert main(["fmu", "validate", str(tmp_path)]) == 2
    assert "is a folder" in capsys.readouterr().err


def test_version_and_a_plain_help(capsys):
    from odin_cosim import __version__

    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0 and capsys.readouterr().out.strip() == f"odin-cosim {__version__}"
    with pytest.raises(SystemExit):
        main(["--help"])
    text = capsys.readouterr().out
    assert "``" not in text and ":mod:" not in text and "Exit codes" in text


def test_a_requirements_error_names_the_key_once(tmp_path, capsys):
    """``requirements.foo is not a requirement``: not ``[requirements] unknown key 'foo' in [requirements]``."""
    path = tmp_path / "needs.toml"
    path.write_text("[requirements]\nfoo = 1\n", encoding="utf-8")
    assert main(["verify", "--requirements", str(path), "--out", str(tmp_path / "v")]) == 2
    err = capsys.readouterr().err
    assert f"{path}: requirements.foo is not a requirement" in err
    assert "[requirements]" not in err and "unknown key" not in err


def test_an_output_folder_in_use_is_refused_and_concurrent_writes_stay_whole(tmp_path, capsys, fmu_path):
    """Two runs into one folder: the second is refused (exit 2); library writers never collide."""
    import json
    import threading

    import odin_cosim
    from odin_cosim.files import folder_lock

    out = tmp_path / "busy"
    with folder_lock(out, wait=True):
        import subprocess
        import sys

        code = "import sys; from odin_cosim.cli import main; sys.exit(main(sys.argv[1:]))"
        proc = subprocess.run([sys.executable, "-c", code, "run", "paper-xy", "--out", str(out), "--no-progress"],
                              capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and "is in use by another odin-cosim run" in proc.stderr
    assert not (out / "metrics.json").exists()

    short = {"name": "w", "duration": 0.5, "path": {"waypoints": [[0, 0, 0], [1, 0, 0]]}}
    results = [odin_cosim.run_scenario({**short, "duration": d}) for d in (0.3, 0.6)]
    errors = []

    def write(result):
        try:
            for _ in range(30):
                result.write(tmp_path / "shared")
        except Exception as exc:  # noqa: BLE001 - the test collects what a writer raised
            errors.append(exc)

    threads = [threading.Thread(target=write, args=(r,)) for r in results for _ in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert errors == []
    back = odin_cosim.RunResult.read(tmp_path / "shared")  # one run's set, whole: its length matches its scenario
    assert len(back.trajectory) == round(back.scenario.duration / back.scenario.communication_step) + 1
    assert json.loads((tmp_path / "shared" / "metrics.json").read_text())["simulated_s"] == back.scenario.duration
    assert not [p for p in (tmp_path / "shared").iterdir() if p.name.endswith(".tmp")]
