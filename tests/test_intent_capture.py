"""Server-side capture of a collection run from a gaze source (app.intent.capture): the
samples and the presses are on the tracker's own clock."""

from __future__ import annotations

import time

import numpy as np
import pytest

from app.devices.base import GazeSample
from app.devices.gaze.fake import FakeGaze
from app.intent.capture import CaptureError, GazeCapture

OFFSET_S = 5000.0  # the tracker's clock is not the server's


def tracker_clock() -> float:
    return time.monotonic() + OFFSET_S


def test_presses_are_stamped_on_the_trackers_clock():
    gaze = FakeGaze(tracker_clock, rate_hz=120.0)
    gaze.fixate_px = (400.0, 300.0)
    cap = GazeCapture(gaze, poll_s=0.002)
    with pytest.raises(CaptureError, match="not started"):
        cap.press()
    cap.start()
    deadline = time.monotonic() + 30.0
    while time.monotonic() < deadline and not cap.press_ready():
        time.sleep(0.01)
    before = tracker_clock()
    t_press = cap.press()
    after = tracker_clock()
    assert before - 0.05 <= t_press <= after  # the newest sample, on the tracker's clock
    time.sleep(0.1)
    t, x, y, valid, presses = cap.stop()
    assert presses.tolist() == [t_press]
    assert t_press in t.tolist()
    assert np.all(np.diff(t) > 0) and t[0] > OFFSET_S
    assert valid.all() and np.all(x == 400.0) and np.all(y == 300.0)
    assert not gaze.is_connected  # stop closes the source


def test_repeated_stamps_are_dropped_and_a_failing_tracker_is_named():
    gaze = FakeGaze(tracker_clock)
    gaze.connect()
    gaze.feed(GazeSample(1.0, 1, 1), GazeSample(1.0, 2, 2), GazeSample(0.5, 3, 3),
              GazeSample(2.0, 4, 4))  # fmt: skip
    cap = GazeCapture(gaze, poll_s=0.002)
    cap.start()
    time.sleep(0.05)
    gaze.fail = OSError("cable pulled")
    time.sleep(0.05)
    t, x, *_ = cap.stop()
    assert t.tolist() == [1.0, 2.0] and x.tolist() == [1.0, 4.0]
    assert "cable pulled" in cap.error
