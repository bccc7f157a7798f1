"""Ctrl-C (SIGINT to the foreground process group) ends a command like a fault: what ran is kept and said."""

from __future__ import annotations

import os
import shlex
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

from campaign_helpers import HOLD, write_holding

REPO = Path(__file__).resolve().parent.parent
CODE = ("import faulthandler, signal, sys; faulthandler.register(signal.SIGUSR1, all_threads=True); "
        "signal.signal(signal.SIGINT, signal.default_int_handler); "
        "from odin_cosim.cli import main; sys.exit(main(sys.argv[1:]))")
"""The command as a terminal's foreground job starts it: Ctrl-C raises KeyboardInterrupt.  A suite started in the
background of a non-interactive shell (``nohup make test &``) hands its children SIGINT ignored, as POSIX says
for background jobs, and the command would then rightly not see the test's Ctrl-C; on SIGUSR1 the command
prints every thread's stack (a command that does not end after the interrupt shows where it stands)."""

# The campaign's controller (campaign_helpers.HOLDING, written next to it) lets the first run go and holds the second
# from its start until the test's Ctrl-C lands, having said so in a file: the interrupt is sent once the
# first row is stored and the second run is held, so the campaign cannot end before it, however slow
# the machine.  The resumed campaign runs without the hold.
CAMPAIGN = """
name = "interrupted"
seed = 4
runs = 4
[fields]
vehicles = ["hydro"]
min_obstacles = 1
max_obstacles = 2
box_m = 3.0
start_box_m = 0.0
speeds = [0.3]
duration_s = 2.0
[requirements]
min_clearance_m = 0.2
[[configs]]
name = "holding"
python = "holding:factory"
"""

def _env(**extra: str) -> dict:
    return {**os.environ, "PYTHONPATH": str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""), **extra}


def _rows(db: Path) -> int:
    try:
        with sqlite3.connect(db, timeout=1) as con:
            return con.execute("SELECT COUNT(*) FROM runs").fetchone()[0]
    except sqlite3.OperationalError:
        return 0


def _interrupt_when(proc: subprocess.Popen, ready, timeout_s: float = 240.0) -> None:
    deadline = time.monotonic() + timeout_s
    try:
        while time.monotonic() < deadline and proc.poll() is None and not ready():
            time.sleep(0.05)
        assert proc.poll() is None, "the command ended before it could be interrupted"
        os.killpg(proc.pid, signal.SIGINT)
        try:
            proc.wait(timeout=120)
        except subprocess.TimeoutExpired:
            os.kill(proc.pid, signal.SIGUSR1)  # CODE's faulthandler: every thread's stack to stderr
            time.sleep(2.0)
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=30)
            raise AssertionError(f"the command did not end within 120 s of Ctrl-C; its stderr: {proc.stderr.read()}")
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=30)


def test_ctrl_c_in_a_campaign_keeps_its_rows_and_says_how_to_resume(tmp_path, fmu_path):
    campaign = tmp_path / "interrupted.toml"
    campaign.write_text(CAMPAIGN, encoding="utf-8")
    write_holding(tmp_path)
    held = tmp_path / "held"
    out = tmp_path / "out"
    db = out / "campaign.db"
    args = ["campaign", str(campaign), "--workers", "1", "--out", str(out), "--no-progress"]
    proc = subprocess.Popen([sys.executable, "-c", CODE, *args], env=_env(**{HOLD: str(held)}), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)
    _interrupt_when(proc, lambda: held.exists() and db.exists() and _rows(db) >= 1)
    err = proc.stderr.read()
    assert proc.returncode == 130, err
    kept = _rows(db)
    assert kept == 1  # the first run; the second was held until the interrupt
    lines = err.strip().splitlines()
    assert "stored" in err and lines[-1].strip().startswith("odin-cosim campaign")
    again = shlex.split(lines[-1].strip())[1:]
    assert again[-1] == "--resume" and again[:-1] == args
    resumed = subprocess.run([sys.executable, "-c", CODE, *again], env=_env(), capture_output=True, text=True, timeout=300)
    assert resumed.returncode in (0, 1), resumed.stderr
    assert f"({kept} resumed)" in resumed.stdout
    assert _rows(db) == 4


def test_ctrl_c_during_a_run_ends_it_like_a_fault_and_writes_what_ran(tmp_path, fmu_path, monkeypatch, capsys):
    import json

    from odin_cosim.cli import main
    from odin_cosim.fmu.plant import Plant

    real_step = Plant.step
    calls = {"n": 0}

    def step(self, h):
        calls["n"] += 1
        if calls["n"] == 150:
            raise KeyboardInterrupt
        return real_step(self, h)

    monkeypatch.setattr(Plant, "step", step)
    out = tmp_path / "run"
    assert main(["run", "paper-xy", "--out", str(out), "--no-progress"]) == 130
    err = capsys.readouterr().err
    assert "interrupted" in err
    written = sorted(p.name for p in out.iterdir())
    assert written == ["metrics.json", "report.html", "scenario.toml", "trajectory.csv"]
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["error"]["kind"] == "interrupted" and metrics["error"]["step"] == 149
    rows = (out / "trajectory.csv").read_text().strip().splitlines()
    assert len(rows) - 1 == 150  # the 149 stepped states and the one measured before the interrupted step


def test_ctrl_c_during_verify_writes_the_report_of_what_ran(tmp_path, fmu_path, monkeypatch, capsys):
    import json

    from odin_cosim.cli import main
    from odin_cosim.fmu.plant import Plant

    real_step = Plant.step
    calls = {"n": 0}

    def step(self, h):
        calls["n"] += 1
        if calls["n"] == 2500:  # in the second or a later run of the search
            raise KeyboardInterrupt
        return real_step(self, h)

    monkeypatch.setattr(Plant, "step", step)
    out = tmp_path / "verification"
    assert main(["verify", "--seed", "0", "--max-examples", "3", "--out", str(out), "--no-progress"]) == 130
    assert "interrupted" in capsys.readouterr().err
    doc = json.loads((out / "verification.json").read_text())
    assert doc["interrupted"] is True and doc["runs"] >= 1
    assert "interrupted (Ctrl-C)" in (out / "verification.html").read_text()
