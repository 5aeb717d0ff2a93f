"""The shared-memory snapshot: round trip of every field, and no torn read while a
writer thread rewrites the block as fast as it can (seqlock)."""

from __future__ import annotations

import numpy as np

from app.devices.fake_set import FakeClock, make_fake_devices
from app.runtime.api import LoopStats
from app.runtime.core import Core
from app.runtime.fakes import FakeAssist, FakeGazePipeline
from app.runtime.shm import SnapshotReader, SnapshotWriter


def _snapshot():
    clock = FakeClock()
    dev = make_fake_devices(clock)
    dev.gaze.fixate_px = (400.0, 300.0)
    core = Core(dev, assist=FakeAssist(), gaze_pipeline=FakeGazePipeline())
    for i in range(600):
        clock.t_s = (i + 1) * 1e-3
        core.tick(clock.t_s)
    return core.snapshot()


def test_round_trip():
    s = _snapshot()
    w = SnapshotWriter(max_nq=16)
    r = SnapshotReader(w.name, max_nq=16)
    try:
        assert r.read() is None  # nothing written yet
        w.write(s)
        got = r.read()
        assert r.read() is got  # unchanged block -> the same object
        for name in (
            "t_s", "simulated", "task", "mode", "trial_state", "trial_number", "gaze_px",
            "fixating", "confidence", "target_world_m", "tool_world_m", "force_device_n",
            "boundary_set", "boundary_rendered", "estop", "faults",
        ):  # fmt: skip
            assert getattr(got, name) == getattr(s, name), name
        assert np.array_equal(got.qpos, s.qpos)
        assert [lp.name for lp in got.loops] == [lp.name for lp in s.loops]
        s2 = s.__class__(**{**s.__dict__, "target_world_m": None, "gaze_px": None})
        w.write(s2)
        got2 = r.read()
        assert got2 is not got and got2.target_world_m is None and got2.gaze_px is None
    finally:
        r.close()
        w.close()


def _writer_proc(name: str, stop, started) -> None:
    base = _snapshot()
    w = SnapshotWriter(max_nq=16, name=name)
    k = 0
    while not stop.is_set():
        k += 1
        v = float(k)
        w.write(
            base.__class__(
                **{
                    **base.__dict__,
                    "t_s": v,
                    "confidence": v,
                    "tool_world_m": (v, v, v),
                    "qpos": np.full(6, v),
                    "loops": (LoopStats("haptic", 1000.0, v, v, k),),
                }
            )
        )
        if k == 10:
            started.set()
    w.close()


def test_no_torn_reads_while_another_process_writes():
    import multiprocessing as mp

    from app.runtime.shm import create_block

    ctx = mp.get_context("spawn")
    block = create_block(max_nq=16)
    stop, started = ctx.Event(), ctx.Event()
    p = ctx.Process(target=_writer_proc, args=(block.name, stop, started))
    p.start()
    r = SnapshotReader(block.name, max_nq=16)
    try:
        assert started.wait(30)
        distinct = set()
        import time

        end = time.monotonic() + 0.5
        while time.monotonic() < end:
            s = r.read()
            v = s.t_s
            assert s.confidence == v and s.tool_world_m == (v, v, v)
            assert np.all(s.qpos == v) and s.loops[0].measured_hz == v
            distinct.add(v)
        assert len(distinct) > 10  # it really read while the writer was writing
    finally:
        stop.set()
        p.join(10)
        r.close()
        block.close()
        block.unlink()
