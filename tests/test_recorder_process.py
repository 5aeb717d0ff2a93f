"""The recorder process as the runtime runs it: its health in the snapshot, the status
and the console; a dead recorder is said and later trials get a 'not recorded' row; a
core killed mid-trial leaves an incomplete trial whose lost tail is measured; the
recorder never outlives a killed console. Fake devices; waits are bounded, no timing
is asserted (the figures come from bench/recording_loss.py)."""

from __future__ import annotations

import logging
import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from waiting import wait_for

from app.runtime.api import StartTrial, StopTrial
from app.runtime.config import RuntimeConfig
from app.runtime.fakes import fake_core_factory, fake_device_factory
from app.runtime.process import RECORDER_DEAD_FAULT, start_runtime
from app.runtime.recorder import read_trial
from app.runtime.study_index import StudyIndex
from app.server.panel_text import recorder_markdown
from app.server.telemetry import snapshot_to_json

pytestmark = pytest.mark.slow  # spawned processes


def running(pid: int) -> bool:
    """The process exists and is not a zombie (an exited child nobody reaped yet)."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (FileNotFoundError, IndexError):
        return False
    return state not in ("Z", "X")


def _start(tmp_path):
    return start_runtime(
        device_factory=fake_device_factory,
        core_factory=fake_core_factory,
        runtime_config=RuntimeConfig(realtime={"priority_enabled": False}),
        record=True,
        recording_dir=str(tmp_path),
    )


def test_health_in_snapshot_status_and_console(tmp_path):
    h = _start(tmp_path)
    try:
        wait_for(lambda: h.ticks() > 200)
        s = wait_for(lambda: (x := h.snapshot()).extra["recorder"]["lag_s"] > 0 and x)
        rec = s.extra["recorder"]
        assert set(rec) >= {"alive", "recording", "dropped_rows", "lag_s", "pid"}
        assert rec["alive"] and rec["recording"] and rec["pid"] == h.recorder_pid
        assert rec["dropped_rows"] == 0 and RECORDER_DEAD_FAULT not in s.faults
        assert snapshot_to_json(s)["recorder"]["pid"] == h.recorder_pid
        line = recorder_markdown(s)
        assert "recorder ok" in line and "color" not in line
    finally:
        h.close()


def test_dead_recorder_is_said_and_later_trials_are_marked_not_recorded(tmp_path, caplog):
    caplog.set_level(logging.WARNING)
    h = _start(tmp_path)
    try:
        wait_for(lambda: h.ticks() > 200)
        h.submit(StartTrial(who="t"))
        wait_for(lambda: h.snapshot().trial_state == "running")
        wait_for(lambda: StudyIndex(tmp_path / "default").trials())
        os.kill(h.recorder_pid, signal.SIGKILL)
        s = wait_for(lambda: (x := h.snapshot()) and not x.extra["recorder"]["alive"] and x)
        assert not s.extra["recorder"]["recording"] and RECORDER_DEAD_FAULT in s.faults
        assert "recorder DEAD" in recorder_markdown(s) and "color" in recorder_markdown(s)
        assert snapshot_to_json(s)["recorder"]["alive"] is False
        h.submit(StopTrial(who="t"))
        wait_for(lambda: h.snapshot().trial_state == "stopped")
        h.submit(StartTrial(who="t"))  # runs, but nothing records it
        wait_for(lambda: h.snapshot().trial_number == 2)
        rows = wait_for(lambda: len(t := StudyIndex(tmp_path / "default").trials()) == 2 and t)
    finally:
        h.close()
    first, second = rows
    assert first["complete"] == 0 and "recorder process died" in first["recording_error"]
    assert second["recorded"] == 0 and second["complete"] == 0
    assert second["trial_number"] == 2 and "not recorded" in second["recording_error"]
    logged = " ".join(r.getMessage() for r in caplog.records)
    assert "recorder process died" in logged and "NOT recorded" in logged


def _kill_core_mid_trial(study):
    h = _start(study)
    try:
        wait_for(lambda: h.ticks() > 200)
        h.submit(StartTrial(who="t"))
        wait_for(lambda: h.snapshot().trial_state == "running")
        n0 = h.ticks()
        wait_for(lambda: h.ticks() > n0 + 500)
        os.kill(h.core_pid, signal.SIGKILL)
        wait_for(lambda: not h.core_alive)
        last_core_t = h.snapshot().t_s  # the core's last published time
        index = StudyIndex(study / "default")
        row = wait_for(lambda: (t := index.trials()) and t[0]["recording_error"] and t[0])
        index.close()
        assert h.snapshot().extra["recorder"]["alive"]  # the recorder outlives the core
    finally:
        h.close()
    return row, last_core_t


def test_core_killed_mid_trial_leaves_an_incomplete_trial_with_its_lost_tail(tmp_path):
    for run in range(2):  # several kills; each its own runtime and study
        study = tmp_path / f"run{run}"
        row, last_core_t = _kill_core_mid_trial(study)
        assert row["complete"] == 0 and "core process died" in row["recording_error"]
        haptic = read_trial(study / "default" / row["trace_dir"])["haptic"]
        assert len(haptic) > 300
        # the row states at least the tail the traces miss up to the core's last
        # snapshot (plus any batch dropped earlier under load; the last recorded row may
        # be one tick past the snapshot: then no tail is claimed)
        lost_s = last_core_t - float(haptic["t_s"].max())
        assert row["haptic_seconds_missing"] >= max(0.0, lost_s) - 0.0011


CONSOLE = textwrap.dedent(
    """
    import sys, time
    from app.runtime.config import RuntimeConfig
    from app.runtime.fakes import fake_core_factory, fake_device_factory
    from app.runtime.process import start_runtime
    h = start_runtime(device_factory=fake_device_factory, core_factory=fake_core_factory,
                      runtime_config=RuntimeConfig(realtime={"priority_enabled": False}),
                      record=True, recording_dir=sys.argv[1])
    print(h.recorder_pid, flush=True)
    for _ in range(600):  # bounded: the test kills us long before
        time.sleep(0.1)
    """
)


def test_recorder_exits_when_the_console_is_killed(tmp_path):
    env = dict(os.environ, PYTHONPATH=os.getcwd())
    p = subprocess.Popen(
        [sys.executable, "-c", CONSOLE, str(tmp_path)], stdout=subprocess.PIPE, env=env, text=True
    )
    try:
        rec_pid = int(p.stdout.readline())
        assert running(rec_pid)
        os.kill(p.pid, signal.SIGKILL)
        p.wait(timeout=10)
        wait_for(lambda: not running(rec_pid), timeout_s=20.0)
    finally:
        if p.poll() is None:
            p.kill()
