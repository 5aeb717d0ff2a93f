"""No silent recording loss: sequence numbers and nominal rates find every missing row of
a trial, and a trial missing anything is not complete; its row says what is missing per
stream. Pure bookkeeping and the writer, driven by a BatchingSink; no processes."""

from __future__ import annotations

import json
import sqlite3

import pytest

from app.runtime.recorder import RecordingWriter
from app.runtime.recording_loss import StreamLossTracker
from app.runtime.recording_sink import BatchingSink
from app.runtime.study_index import LOSS_STREAMS, SCHEMA, StudyIndex

RATES = {"haptic": 1000.0, "robot": 20.0, "gaze": None, "scene": 30.0}


def test_contiguous_rows_lose_nothing():
    t = StreamLossTracker(0, 0.001, start_t=0.0)
    t.add(0, [i * 0.001 for i in range(50)])
    t.add(50, [i * 0.001 for i in range(50, 100)])
    loss = t.finish(100, 0.1)
    assert (loss.rows_missing, loss.seconds_missing, loss.rows_recorded) == (0, 0.0, 100)


def test_sequence_gap_counts_rows_and_seconds():
    t = StreamLossTracker(0, 0.001, start_t=0.0)
    t.add(0, [i * 0.001 for i in range(50)])  # rows 50..99 never arrive
    t.add(100, [i * 0.001 for i in range(100, 150)])
    loss = t.finish(150, 0.15)
    assert loss.seq_rows_missing == 50 and loss.rows_missing == 50
    assert loss.seconds_missing == pytest.approx(0.050, abs=1e-9)


def test_time_hole_without_sequence_gap_is_found_against_the_nominal_rate():
    t = StreamLossTracker(0, 0.001, start_t=0.0)
    times = [i * 0.001 for i in range(20)] + [0.5 + i * 0.001 for i in range(20)]
    t.add(0, times)  # numbers contiguous, but half a second without rows
    loss = t.finish(40, 0.52)
    assert loss.seq_rows_missing == 0 and loss.gap_rows_missing > 400
    assert loss.seconds_missing == pytest.approx(0.5 - 0.019 - 0.001, abs=1e-6)


def test_stream_without_nominal_rate_uses_its_own_spacing():
    t = StreamLossTracker(0, None, start_t=0.0)
    times = [i / 120 for i in range(60)] + [2.0 + i / 120 for i in range(60)]
    t.add(0, times)
    assert t.finish(120, 2.5).gap_rows_missing > 100


def test_lost_tail_at_close_and_after_a_crash():
    t = StreamLossTracker(0, 0.001, start_t=0.0)
    t.add(0, [i * 0.001 for i in range(100)])
    closed = t.finish(130, 0.13)  # the sink numbered 130 rows: the last 30 never came
    assert closed.rows_missing == 30 and closed.seconds_missing == pytest.approx(0.031)
    t2 = StreamLossTracker(0, 0.001, start_t=0.0)
    t2.add(0, [i * 0.001 for i in range(100)])
    crashed = t2.finish(None, 0.2)  # never closed; the core's last snapshot at 0.2 s
    assert crashed.rows_missing == 101 and crashed.seconds_missing == pytest.approx(0.101)
    t3 = StreamLossTracker(0, 0.001, start_t=1.0)
    assert t3.finish(None, 1.05).rows_missing == 50  # no row ever reached the writer


class _Link:
    """The queue between sink and writer: ``drop`` decides per message (True = lost)."""

    def __init__(self, writer, drop=lambda m: False):
        self.writer, self.drop, self.lost = writer, drop, 0

    def send(self, msg):
        if msg[0] == "rows" and self.drop(msg):
            return False
        self.writer.handle(msg)
        return True


def _run_trial(tmp_path, drop, *, ticks=1000, close=True):
    w = RecordingWriter(tmp_path, study="s", parquet=False, rates_hz=RATES)
    link = _Link(w, drop)
    sink = BatchingSink(link.send, flush_interval_s=0.05)
    sink.trial_started(0.0, 1, {"params": {"mode": "none"}})
    for i in range(1, ticks + 1):
        t = i * 0.001
        sink.haptic((t, *([0.0] * 16), "none", False, False))
        if i % 50 == 0:
            sink.robot((t, *([0.0] * 6), False, False, False))
        if i % 8 == 0:
            sink.gaze((t, *([0.0] * 2), True, *([0.0] * 2), False, *([0.0] * 10)))
        sink.poll(t)
    if close:
        sink.trial_closed(ticks * 0.001, 1, "stopped")
    return w, sink


def test_trial_with_dropped_batches_is_incomplete_and_says_what_is_missing(tmp_path):
    n = {"haptic": 0}

    def drop(msg):  # every 5th haptic batch is lost on a full queue
        if msg[1] != "haptic":
            return False
        n["haptic"] += 1
        return n["haptic"] % 5 == 0

    w, sink = _run_trial(tmp_path, drop)
    w.close()
    (row,) = StudyIndex(tmp_path / "s").trials()
    assert sink.dropped_rows_by_stream["haptic"] > 0
    assert row["haptic_rows_missing"] == sink.dropped_rows_by_stream["haptic"]
    assert row["haptic_seconds_missing"] == pytest.approx(
        sink.dropped_rows_by_stream["haptic"] * 0.001, abs=0.002
    )
    assert row["gaze_rows_missing"] == 0 and row["robot_rows_missing"] == 0
    assert row["complete"] == 0 and row["recorded"] == 1
    assert "haptic" in row["recording_error"] and row["outcome"] == "aborted"


def test_trial_losing_its_last_batch_at_close_is_incomplete(tmp_path):
    def drop(msg):  # only the final flush of haptic rows (the one ending at t = 1.0 s)
        return msg[1] == "haptic" and msg[2][-1][0] == pytest.approx(1.0)

    w, sink = _run_trial(tmp_path, drop)
    w.close()
    (row,) = StudyIndex(tmp_path / "s").trials()
    lost = sink.dropped_rows_by_stream["haptic"]
    assert lost > 0 and sink.dropped_batches == 1  # the one batch at close
    assert row["complete"] == 0 and row["haptic_rows_missing"] == lost


def test_whole_trial_is_complete_with_zero_missing(tmp_path):
    w, _ = _run_trial(tmp_path, lambda m: False)
    w.close()
    (row,) = StudyIndex(tmp_path / "s").trials()
    assert row["complete"] == 1 and row["recording_error"] is None
    for s in ("haptic", "gaze", "robot"):
        assert row[f"{s}_rows_missing"] == 0 and row[f"{s}_seconds_missing"] == 0.0


def test_core_death_closes_the_trial_incomplete_with_its_lost_tail(tmp_path):
    w, _ = _run_trial(tmp_path, lambda m: False, close=False)
    last_t = w.last_t_s  # the newest row that reached the writer (the rest is unflushed)
    w.handle(("core_died", 1.08, "killed"))  # the core ran on 80 ms past the trial's rows
    w.close()
    (row,) = StudyIndex(tmp_path / "s").trials()
    assert row["complete"] == 0 and "core process died" in row["recording_error"]
    assert 0.08 < last_t + 0.08 < 1.08
    assert row["haptic_seconds_missing"] == pytest.approx(1.08 - last_t, abs=1e-6)
    assert row["haptic_rows_missing"] == pytest.approx((1.08 - last_t) * 1000, abs=1.5)
    assert row["scene_rows_missing"] == 0  # no scene stream here: nothing claimed lost


def test_writer_counts_drops_outside_trials_too(tmp_path):
    w = RecordingWriter(tmp_path, study="s", parquet=False, rates_hz=RATES)
    w.handle(("rows", "haptic", [(0.001,)] * 10, 0))
    w.handle(("rows", "haptic", [(0.03,)] * 10, 20))
    assert w.dropped_rows == 10 and w.last_t_s == 0.03
    w.close()


def test_old_index_gets_the_loss_columns(tmp_path):
    folder = tmp_path / "old"
    folder.mkdir()
    db = sqlite3.connect(folder / "study.sqlite")
    old = "\n".join(  # the layout before the recorded / recording_error columns
        line for line in SCHEMA.splitlines() if not line.strip().startswith("record")
    )
    db.executescript(old)
    assert "recorded" not in {r[1] for r in db.execute("PRAGMA table_info(trials)")}
    db.commit()
    db.close()
    with StudyIndex(folder) as idx:
        cols = {r[1] for r in idx.db.execute("PRAGMA table_info(trials)")}
    assert {"recorded", "recording_error"} <= cols
    assert {f"{s}_rows_missing" for s in LOSS_STREAMS} <= cols


def test_study_outside_the_runs_folder_is_refused(tmp_path):
    with pytest.raises(ValueError, match="not inside"):
        RecordingWriter(tmp_path / "runs", study="../elsewhere")


def test_start_message_carries_sink_counters():
    got = []
    sink = BatchingSink(lambda m: got.append(m) or True)
    sink.haptic((0.001,))
    sink.trial_started(0.001, 1, {})
    start = next(m for m in got if m[0] == "trial_start")
    assert start[4]["haptic"] == 1 and json.loads(start[3]) == {}


def test_console_recorder_line_is_an_alarm_when_dead_or_dropping():
    from app.runtime.recorder_process import recorder_status

    ok = {"alive": True, "recording": True, "dropped_rows": 0, "lag_s": 0.05, "pid": 7}
    assert recorder_status(ok) == ("recorder ok (pid 7), lag 0.05 s, 0 rows dropped", False)
    text, alarm = recorder_status({**ok, "dropped_rows": 12})
    assert alarm and "12" in text and "DROPPING" in text
    text, alarm = recorder_status({**ok, "alive": False, "recording": False})
    assert alarm and "NOT recorded" in text
    assert recorder_status({"alive": False, "pid": None}) is None  # not recording: no line
