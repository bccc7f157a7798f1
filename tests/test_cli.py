"""The command line: bad input gives exit code 2, a message naming file and field, and no output."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import pytest

from odin_cosim.cli import main

VALID = """
name = "cli-check"
duration = 2.0
vehicle = "paper"
[path]
waypoints = [[0, 0, 0], [1, 0, 0], [2, 1, 0]]
speed = 0.5
[[obstacles]]
center = [1.0, 1.0, 0.0]
radius = 0.3
"""

BAD_CASES = [
    ("radius", VALID.replace("radius = 0.3", "radius = -0.3"), ["obstacles[0].radius", "-0.3"]),
    ("waypoints", VALID.replace("[[0, 0, 0], [1, 0, 0], [2, 1, 0]]", "[[0, 0, 0]]"), ["path.waypoints"]),
    ("repeat", VALID.replace("[[0, 0, 0], [1, 0, 0], [2, 1, 0]]", "[[0, 0, 0], [0, 0, 0], [2, 1, 0]]"), ["waypoints"]),
    ("nan", VALID.replace("speed = 0.5", "speed = nan"), ["path.speed"]),
    ("start-inside", VALID.replace("center = [1.0, 1.0, 0.0]", "center = [0.1, 0.0, 0.0]"), ["obstacles[0]"]),
    ("goal-inside", VALID.replace("center = [1.0, 1.0, 0.0]", "center = [2.0, 1.1, 0.0]"), ["obstacles[0]"]),
    ("sample-time", VALID + "[controller]\nsample_time = 0.015\n", ["controller.sample_time", "0.015"]),
    ("horizon", VALID + "[controller]\nhorizon = 5\ncontrol_horizon = 8\n", ["control_horizon"]),
    ("control-horizon", VALID + "[controller]\ncontrol_horizon = 0\n", ["control_horizon"]),
    ("malformed", VALID.replace("speed = 0.5", "speed = = 0.5"), ["line"]),
    ("unknown-key", VALID.replace("speed = 0.5", "speed = 0.5\nspeeed = 1"), ["speeed"]),
]


@pytest.mark.parametrize("label,text,needles", BAD_CASES, ids=[c[0] for c in BAD_CASES])
def test_bad_scenario_exits_2_names_field_and_writes_nothing(tmp_path, capsys, label, text, needles):
    path = tmp_path / f"{label}.toml"
    path.write_text(textwrap.dedent(text))
    out = tmp_path / "out"
    code = main(["run", str(path), "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2
    assert path.name in err
    for needle in needles:
        assert needle in err, f"{needle!r} not in {err!r}"
    assert "Traceback" not in err
    assert not out.exists()


def test_missing_file_and_unknown_builtin_exit_2(tmp_path, capsys):
    assert main(["run", str(tmp_path / "nope.toml"), "--out", str(tmp_path / "o")]) == 2
    assert "nope.toml" in capsys.readouterr().err
    assert main(["run", "no-such-builtin", "--out", str(tmp_path / "o")]) == 2
    assert "no-such-builtin" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_console_script_reports_without_traceback(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text(VALID.replace("radius = 0.3", "radius = 0"))
    proc = subprocess.run(
        [sys.executable, "-m", "odin_cosim.cli", "run", str(path), "--out", str(tmp_path / "o")],
        capture_output=True,
        text=True,
        check=False,
    )
    assert proc.returncode == 2
    assert "obstacles[0].radius" in proc.stderr
    assert "Traceback" not in proc.stderr


def test_scenarios_lists_the_builtins(capsys):
    assert main(["scenarios"]) == 0
    out = capsys.readouterr().out
    for name in ("paper-3d", "paper-xy", "paper-climb"):
        assert name in out
