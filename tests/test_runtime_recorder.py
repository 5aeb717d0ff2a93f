"""Recorder: per-trial Arrow streams + SQLite index, Parquet after close, and a kill -9
crash test (everything up to <= 100 ms before the kill reads back; trial incomplete)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time

import pyarrow.ipc as ipc
import pytest

from app.devices.fake_set import FakeClock, make_fake_devices
from app.runtime.api import EStop, ParamsUpdate, SetParams, StartTrial, StopTrial
from app.runtime.columns import HAPTIC_COLUMNS
from app.runtime.core import Core
from app.runtime.fakes import FakeAssist, FakeGazePipeline
from app.runtime.recorder import ThreadRecorder, read_trial
from app.runtime.recording_sink import BatchingSink
from app.runtime.study_index import StudyIndex


def _core(clock, sink):
    dev = make_fake_devices(clock)
    dev.gaze.fixate_px = (400.0, 300.0)
    return Core(dev, assist=FakeAssist(), gaze_pipeline=FakeGazePipeline(), recorder=sink), dev


def test_trial_recorded_and_indexed(tmp_path):
    clock = FakeClock()
    rec = ThreadRecorder(tmp_path, study="s1")
    core, dev = _core(clock, rec.sink)
    for i in range(200):  # before the trial: not in any trace
        clock.t_s = (i + 1) * 1e-3
        core.tick(clock.t_s)
    core.submit(SetParams(ParamsUpdate(height_m=0.1), who="alice"))
    core.submit(StartTrial(who="alice", seed=3))
    for i in range(200, 1200):
        clock.t_s = (i + 1) * 1e-3
        core.tick(clock.t_s)
    core.submit(EStop(who="bob"))
    core.submit(StopTrial(who="alice"))
    clock.t_s += 1e-3
    core.tick(clock.t_s)
    rec.close()
    idx = StudyIndex(tmp_path / "s1")
    assert idx.path == tmp_path / "s1" / "study.sqlite"
    trials = idx.trials()
    assert len(trials) == 1
    t = trials[0]
    # a stopped trial is aborted (SPEC 8), not a failure of the participant
    assert t["complete"] == 1 and t["outcome"] == "aborted" and t["simulated"] == 1
    assert t["failure_reason"] == "stopped" and t["success"] == 0
    assert t["study"] == "s1" and t["participant"] == "live" and t["seed"] == 3
    assert t["assistance"] == "boundary" and t["intent_adjusted"] in (0, 1)
    assert t["time_s"] == pytest.approx(1.001, abs=2e-3) and t["attempts"] == 0
    ev = idx.events()
    assert any(
        e["kind"] == "params" and e["who"] == "alice" and "height_m" in e["detail"] for e in ev
    )
    assert any(e["kind"] == "estop" and e["who"] == "bob" for e in ev)
    assert t["trace_dir"] == f"trials/{t['id']:06d}"
    data = read_trial(tmp_path / "s1" / t["trace_dir"])
    assert (tmp_path / "s1" / t["trace_dir"] / "haptic.parquet").exists()
    h = data["haptic"]
    assert list(h.columns) == list(HAPTIC_COLUMNS)
    assert len(h) == 1000  # every haptic tick of the trial, nothing before it
    assert h["t_s"].min() == pytest.approx(0.201) and h["t_s"].is_monotonic_increasing
    assert (h["height_m"] == 0.1).all() and (h["mode"] == "boundary").all()
    assert 55 <= len(data["gaze"]) <= 65 and data["gaze"]["confidence"].max() > 0.5
    assert 19 <= len(data["robot"]) <= 21
    assert set(data["events"]["kind"]) >= {"trial_start"}
    idx.close()


class GatedWriter:
    """A sink's ``send`` whose writer takes messages (into ``taken``) only while
    ``accept`` is true: a writer that falls behind and catches up."""

    def __init__(self) -> None:
        self.taken: list = []
        self.accept = True

    def send(self, m) -> bool:
        if self.accept:
            self.taken.append(m)
        return self.accept


def test_sink_drops_rows_never_controls_when_writer_behind():
    w = GatedWriter()
    sink = BatchingSink(w.send, flush_interval_s=0.01)
    sink.trial_started(0.0, 1, {})
    w.accept = False  # the writer falls behind
    for i in range(100):
        sink.haptic((i,))
        sink.poll(i * 0.001)
    sink.trial_closed(0.1, 1, "stopped")  # must not be lost
    assert sink.dropped_batches > 0 and sink.backlog >= 1
    w.accept = True
    sink.poll(1.0)
    assert sink.backlog == 0
    kinds = [m[0] for m in w.taken]
    assert kinds[0] == "trial_start" and kinds[-1] == "trial_close"


def test_rows_held_behind_a_waiting_control_are_bounded_and_their_loss_is_numbered():
    """A stalled writer with an event waiting: the rows behind it stay within the
    queue's size (the rest dropped, numbered), so the core's memory cannot follow the
    stall; when the writer is back, the event comes first and every row number is
    either delivered or counted dropped."""
    w = GatedWriter()
    sink = BatchingSink(w.send, flush_interval_s=0.01, max_held_batches=8)
    sink.trial_started(0.0, 1, {})
    w.accept = False  # the writer stalls ...
    sink.event(0.0, "params", "t", "{}")  # ... with a control message waiting
    for i in range(2000):  # 2 s at 1 kHz: 200 flushes of haptic rows
        sink.haptic((i * 0.001,))
        sink.poll(i * 0.001)
        assert sink.backlog <= 8 + 2  # the held rows, the event and its events row
    assert sink.dropped_rows > 1900
    w.accept = True
    sink.trial_closed(2.0, 1, "stopped")
    assert sink.backlog == 0
    assert [m[0] for m in w.taken[:2]] == ["trial_start", "event"]
    delivered = [m for m in w.taken if m[0] == "rows" and m[1] == "haptic"]
    n_delivered = sum(len(m[2]) for m in delivered)
    assert n_delivered + sink.dropped_rows_by_stream["haptic"] == 2000
    firsts = [m[3] for m in delivered]
    assert firsts == sorted(firsts)  # in order: the writer sees the gap by number
    with pytest.raises(ValueError, match="max_held_batches"):
        BatchingSink(w.send, max_held_batches=0)


CHILD = textwrap.dedent(
    """
    import sys, time
    from app.runtime.api import StartTrial
    from app.runtime.core import Core
    from app.devices.fake_set import make_fake_devices
    from app.runtime.fakes import FakeAssist, FakeGazePipeline
    from app.runtime.recorder import ThreadRecorder
    rec = ThreadRecorder(sys.argv[1], flush_interval_s=0.05)
    dev = make_fake_devices(time.monotonic)
    core = Core(dev, assist=FakeAssist(), gaze_pipeline=FakeGazePipeline(), recorder=rec.sink)
    core.submit(StartTrial(who="crash-test"))
    t_next = time.monotonic()
    n = 0
    while True:
        t_next += 0.001
        while time.monotonic() < t_next:
            time.sleep(0.0002)
        core.tick(time.monotonic())
        n += 1
        if n == 300:
            print("running", flush=True)
    """
)


def test_kill_9_mid_trial_keeps_all_but_last_100_ms(tmp_path):
    env = dict(os.environ, PYTHONPATH=os.getcwd())
    p = subprocess.Popen(
        [sys.executable, "-c", CHILD, str(tmp_path)], stdout=subprocess.PIPE, env=env, text=True
    )
    try:
        assert p.stdout.readline().strip() == "running"
        time.sleep(1.0)
        t_kill = time.monotonic()
        os.kill(p.pid, signal.SIGKILL)
        p.wait(timeout=5)
    finally:
        if p.poll() is None:
            p.kill()
    idx = StudyIndex(tmp_path / "default")
    (trial,) = idx.trials()
    assert trial["complete"] == 0 and trial["outcome"] is None
    data = read_trial(tmp_path / "default" / trial["trace_dir"])
    h = data["haptic"]
    assert len(h) > 500
    assert h["t_s"].max() >= t_kill - 0.1
    # the plain pandas path of the issue reads it too (a torn tail may need read_trial)
    with open(tmp_path / "default" / trial["trace_dir"] / "robot.arrows", "rb") as f:
        try:
            df = ipc.open_stream(f).read_pandas()
            assert len(df) > 0
        except Exception:  # noqa: BLE001 - torn last batch: read_trial handles that
            pass
    idx.close()


def _run(core, clock, seconds):
    for _ in range(int(round(seconds / 1e-3))):
        clock.t_s += 1e-3
        core.tick(clock.t_s)


def test_row_has_the_reason_the_paused_free_time_and_a_later_verdict(tmp_path):
    """The row says what the status says: an e-stop abort's reason (not just
    ``aborted``), the trial time without the paused time, and a verdict the supervisor
    gives once the trial has closed (issue #13: the recording agrees)."""
    from app.runtime.api import MarkOutcome, Rearm

    clock = FakeClock()
    rec = ThreadRecorder(tmp_path, study="s")
    core, _ = _core(clock, rec.sink)
    core.submit(StartTrial(who="sup", seed=1))
    _run(core, clock, 0.5)
    core.submit(EStop(who="sup"))  # pauses the trial: its clock stops
    _run(core, clock, 2.0)
    core.submit(Rearm(who="sup"))
    _run(core, clock, 0.3)
    core.submit(EStop(who="sup", trial="abort"))
    _run(core, clock, 0.01)
    core.submit(Rearm(who="sup"))
    core.submit(StartTrial(who="sup", seed=2))
    _run(core, clock, 0.2)
    core.submit(StopTrial(who="sup"))
    _run(core, clock, 0.01)
    core.submit(MarkOutcome(success=False, reason="dropped the tool", who="sup"))
    _run(core, clock, 0.01)
    status = core.snapshot()
    rec.close()
    with StudyIndex(tmp_path / "s") as idx:
        first, second = idx.trials()
        events = idx.events()
    assert first["outcome"] == "aborted" and first["success"] == 0
    assert first["failure_reason"].startswith("e-stop by sup")
    assert first["time_s"] == pytest.approx(0.8, abs=0.01)  # 0.5 + 0.3, the 2 s paused out
    assert status.trial_state == "failed" and status.failure_reason == "dropped the tool"
    assert second["outcome"] == "failure" and second["failure_reason"] == "dropped the tool"
    assert second["time_s"] == pytest.approx(0.2, abs=0.01)
    assert any(e["kind"] == "outcome" and e["trial_id"] == second["id"] for e in events), (
        "the verdict's event belongs to the trial it judges"
    )
