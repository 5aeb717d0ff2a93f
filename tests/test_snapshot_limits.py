"""The shared-memory snapshot's fixed sizes never overflow and its readers never raise:
a long faults text is shortened to valid JSON, integers beyond float64 travel exactly,
a frame found mid-write (the writer preempted or killed there) or undecodable is
skipped; the live loop stats are a rolling window."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from app.devices.fake_set import FakeClock, make_fake_devices
from app.runtime.clock import RollingPeriods
from app.runtime.core import Core
from app.runtime.fakes import FakeAssist, FakeGazePipeline
from app.runtime.shm import TEXT_BYTES, SnapshotReader, SnapshotWriter


@pytest.fixture
def base_snapshot():
    clock = FakeClock(0.0)
    core = Core(make_fake_devices(clock), assist=FakeAssist(), gaze_pipeline=FakeGazePipeline())
    for _ in range(20):
        clock.t_s += 0.001
        core.tick(clock.t_s)
    return core.snapshot()


@pytest.fixture
def block():
    w = SnapshotWriter(max_nq=16)
    r = SnapshotReader(w.name, max_nq=16)
    yield w, r
    r.close()
    w.close()


def seq_view(reader: SnapshotReader) -> np.ndarray:
    return np.ndarray((1,), dtype=np.uint64, buffer=reader.shm.buf, offset=0)


def test_a_faults_text_far_over_the_area_is_shortened_and_later_reads_work(base_snapshot, block):
    w, r = block
    faults = tuple(f"fault {i}: " + "y" * 200 for i in range(400))  # ~80 KB of text
    w.write(dataclasses.replace(base_snapshot, faults=faults, failure_reason="z" * 20_000))
    s = r.read()
    assert s is not None and s.faults[0].startswith("fault 0: ")
    assert len(s.faults) < len(faults) and "more (snapshot text full)" in s.faults[-1]
    assert len(s.failure_reason) <= 300
    assert {lp.name for lp in s.loops} == {lp.name for lp in base_snapshot.loops}
    # and the next, ordinary frame reads as usual
    w.write(dataclasses.replace(base_snapshot, faults=("one",), t_s=99.0))
    s2 = r.read()
    assert s2.faults == ("one",) and s2.t_s == 99.0


def test_one_enormous_fault_is_cut_not_the_frame(base_snapshot, block):
    w, r = block
    w.write(dataclasses.replace(base_snapshot, faults=("e" * 1_000_000, "after")))
    s = r.read()
    assert s.faults[0].endswith("...") and len(s.faults[0]) <= 300 and s.faults[1] == "after"


def test_non_ascii_and_surrogates_fit_and_decode(base_snapshot, block):
    w, r = block
    faults = ("\ud800 lone surrogate", "é" * (TEXT_BYTES // 2))
    w.write(dataclasses.replace(base_snapshot, faults=faults))
    s = r.read()
    assert s.faults[0] == faults[0] and s.faults[1].startswith("éé")


@pytest.mark.parametrize("seed", [0, 2**31 - 1, 2**53 + 1, 10**400])
def test_the_scene_seed_travels_exactly(base_snapshot, block, seed):
    w, r = block
    w.write(dataclasses.replace(base_snapshot, extra={**base_snapshot.extra, "scene_seed": seed}))
    assert r.read().extra["scene_seed"] == seed


def test_a_frame_left_mid_write_is_skipped_not_raised(base_snapshot, block):
    w, r = block
    w.write(base_snapshot)
    first = r.read()
    assert first is not None
    seq = seq_view(r)
    seq[0] += 1  # odd: a writer stopped (or killed) inside a write
    assert r.read() is first and r.skipped == 1  # the last frame again, no TimeoutError
    seq[0] += 2  # a "new" frame, still odd
    assert r.read() is first and r.skipped == 2
    late = SnapshotReader(w.name, max_nq=16)  # a reader with no frame yet: None, no raise
    assert late.read() is None and late.skipped == 1
    late.close()
    # a new writer on the block (a restarted core) makes it readable again
    w_new = SnapshotWriter(name=w.name, max_nq=16)
    w_new.write(dataclasses.replace(base_snapshot, t_s=5.0))
    assert r.read().t_s == 5.0
    w_new.close()


def test_an_undecodable_frame_is_skipped(base_snapshot, block):
    w, r = block
    w.write(base_snapshot)
    first = r.read()
    # garbage in the text area under a valid seqlock
    off = len(r.shm.buf) - TEXT_BYTES
    seq = seq_view(r)
    seq[0] += 1
    r.shm.buf[off : off + 4] = b"\xff{[x"
    seq[0] += 1
    assert r.read() is first and r.skipped == 1


def test_rolling_periods_follow_the_latest_window():
    w = RollingPeriods(2000)
    for _ in range(700_000):  # longer than the old 600 s report buffer at 1 kHz
        w.add(0.001)
    hz, p99 = w.rate_and_p99()
    assert hz == pytest.approx(1000.0) and p99 == pytest.approx(1.0)
    for _ in range(2000):
        w.add(0.004)
    hz, p99 = w.rate_and_p99()
    assert hz == pytest.approx(250.0) and p99 == pytest.approx(4.0)
    assert len(w) == 2000
