"""Recording on purpose (issue #13): off by default (the demo writes no file in the
working directory), on with ``demo --record STUDY``; a recorded study's trial numbers
continue across runs, and each stream is kept once per trial (Parquet after close)."""

from __future__ import annotations

import os
import re
import signal
import socket
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

from app.runtime.api import StartTrial, StopTrial
from app.system.config import load_system_config
from app.system.runtime import start_runtime

REPO = Path(__file__).resolve().parents[1]
FAKES = [f"devices.{k}.type=fake" for k in ("gaze", "haptic", "depth", "robot")]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def run_one_trial(cfg, *, ticks: int = 300) -> int:
    """Start the runtime, run one trial a little, stop it; the trial's number."""
    h = start_runtime(cfg)
    try:
        h.submit(StartTrial(who="test"))
        end = time.monotonic() + 30.0
        while (h.ticks() < ticks or h.snapshot().trial_state != "running") and (
            time.monotonic() < end
        ):
            time.sleep(0.02)
        number = h.snapshot().trial_number
        h.submit(StopTrial(who="test"))
        time.sleep(0.3)
    finally:
        h.close()
    return number


def test_recording_is_off_by_default():
    assert load_system_config(None).runtime.recording.enabled is False


def test_trial_numbers_continue_and_each_stream_is_kept_once(tmp_path):
    runs = tmp_path / "runs"
    sets = [*FAKES, "runtime.recording.enabled=true", f"runtime.recording.dir={runs}"]
    cfg = load_system_config(None, [*sets, "runtime.study=s1"])
    assert run_one_trial(cfg) == 1
    assert run_one_trial(cfg) == 2  # the second run of the study goes on counting
    other = load_system_config(None, [*sets, "runtime.study=s2"])
    assert run_one_trial(other) == 1  # another study counts on its own
    rows = []
    for study in ("s1", "s2"):
        db = sqlite3.connect(runs / study / "study.sqlite")
        q = "SELECT trial_number, trace_dir FROM trials ORDER BY id"
        rows += [(study, n, d) for n, d in db.execute(q).fetchall()]
        db.close()
    assert [(s, n) for s, n, _ in rows] == [("s1", 1), ("s1", 2), ("s2", 1)]
    for study, _, d in rows:
        names = sorted(p.name for p in (runs / study / d).iterdir())
        assert names and all(n.endswith(".parquet") for n in names), names
        assert len({n.split(".")[0] for n in names}) == len(names)  # one file per stream


def _demo(cwd: Path, *extra: str) -> tuple[int, str]:
    """Run ``gazeguide demo`` in ``cwd`` until its first trial runs, then Ctrl-C."""
    env = {**os.environ, "MUJOCO_GL": "egl", "PYOPENGL_PLATFORM": "egl", "PYTHONPATH": str(REPO)}
    args = ["--port", str(free_port()), "--api-port", str(free_port())]
    args += ["--estop-port", str(free_port()), *extra]
    p = subprocess.Popen(
        [sys.executable, "-m", "app.cli", "demo", *args],
        cwd=cwd,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    out = []
    try:
        end = time.monotonic() + 120.0
        for line in p.stdout:
            out.append(line)
            if "Ctrl-C to stop" in line or time.monotonic() > end:
                break
        time.sleep(4.0)  # the demo loop starts a trial; the recorder would write now
        p.send_signal(signal.SIGINT)
        rest, _ = p.communicate(timeout=30)
        out.append(rest)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    return p.returncode, "".join(out)


def test_the_demo_writes_no_file_without_record(tmp_path):
    code, out = _demo(tmp_path)
    assert code == 0, out
    assert "operator screen" in out and re.search(r"recording: +off", out), out
    assert sorted(p.name for p in tmp_path.rglob("*")) == []
    # the banner's operator link carries the operator's token, not the supervisor's
    link_token = re.search(r"operator screen: +\S+\?token=(\S+)", out).group(1)
    supervisor = re.search(r"supervisor token: +(\S+)", out).group(1)
    operator = re.search(r"operator token \(operator only\): +(\S+)", out).group(1)
    assert link_token == operator != supervisor


def test_demo_record_writes_the_study_folder(tmp_path):
    code, out = _demo(tmp_path, "--record", "pilot")
    assert code == 0, out
    assert re.search(r"recording: +on: study 'pilot'", out), out
    found = [p.relative_to(tmp_path).as_posix() for p in tmp_path.rglob("*") if p.is_file()]
    assert found and all(f.startswith("runs/") for f in found), found
    assert any("pilot" in f for f in found), found
