"""The core in its own process: shared-memory snapshot, command queue, recorder
process, bounded idempotent close. Fake devices; no timing asserted."""

from __future__ import annotations

import queue
import threading
from multiprocessing import shared_memory

import pytest
from waiting import wait_for

from app.runtime.api import EStop, ParamsUpdate, Rearm, SetParams, StartTrial, StopTrial
from app.runtime.config import RuntimeConfig
from app.runtime.core_process import drain_commands
from app.runtime.fakes import FakeFrameRenderer, fake_core_factory, fake_device_factory
from app.runtime.process import start_runtime
from app.runtime.recorder import read_trial
from app.runtime.shm import SnapshotReader
from app.runtime.study_index import StudyIndex


class _NoBlockQueue:
    """A command queue that fails the test on any blocking get."""

    def __init__(self, items):
        self.items = list(items)
        self.nowait_calls = 0

    def get(self, *a, **kw):
        raise AssertionError(f"blocking get({a}, {kw}) in the real-time loop")

    def get_nowait(self):
        self.nowait_calls += 1
        if not self.items:
            raise queue.Empty
        return self.items.pop(0)


def test_drain_commands_never_blocks_and_resumes_next_tick():
    q = _NoBlockQueue(["a"])
    got = []
    # three announced, one through the pipe so far: take it, stop at Empty
    seen = drain_commands(q, got.append, seen=0, announced=3)
    assert (seen, got) == (1, ["a"])
    q.items += ["b", "c"]  # the rest arrives: picked up on the next tick
    seen = drain_commands(q, got.append, seen=seen, announced=3)
    assert (seen, got) == (3, ["a", "b", "c"])
    calls = q.nowait_calls
    assert drain_commands(q, got.append, seen=3, announced=3) == 3
    assert q.nowait_calls == calls  # nothing announced: the queue is not touched


@pytest.mark.slow  # ~3.5 s on an idle 2-core machine: two spawned processes
def test_process_runtime_end_to_end(tmp_path):
    cfg = RuntimeConfig(realtime={"priority_enabled": False})
    h = start_runtime(
        device_factory=fake_device_factory,
        core_factory=fake_core_factory,
        runtime_config=cfg,
        record=True,  # recording is off unless asked for
        recording_dir=str(tmp_path),
        frame_renderer_factory=FakeFrameRenderer,
    )
    try:
        wait_for(lambda: h.ticks() > 300)
        s = h.snapshot()
        assert s.simulated and s.t_s > 0 and s.qpos is not None
        assert {lp.name for lp in s.loops} >= {"haptic", "gaze", "robot", "haptic_wall"}
        assert wait_for(lambda: h.snapshot().target_world_m is not None)
        # a second reader (another console, a bench reader) attaches by name
        r = SnapshotReader(h.shm_name)
        assert r.read().trial_state == "idle"
        r.close()
        h.submit(SetParams(ParamsUpdate(mode="guidance"), who="t"))
        assert h.params().mode == "guidance"
        wait_for(lambda: h.snapshot().mode == "guidance")
        h.submit(StartTrial(who="t"))
        wait_for(lambda: h.snapshot().trial_state == "running")
        h.submit(EStop(who="t"))
        s = wait_for(lambda: (x := h.snapshot()).estop and x)
        assert s.force_device_n == (0.0, 0.0, 0.0) and s.faults
        h.submit(Rearm(who="t"))
        wait_for(lambda: not h.snapshot().estop)
        n0 = h.ticks()  # record a while: counted in ticks, not wall time (load varies)
        wait_for(lambda: h.ticks() > n0 + 200)
        h.submit(StopTrial(who="t"))
        wait_for(lambda: h.snapshot().trial_state == "stopped")
        t, img = h.camera_frame()
        assert img.shape == (48, 64, 3)
        with pytest.raises(TypeError):
            h.submit("estop")
    finally:
        report = h.close()
    assert h.close() is report  # idempotent
    assert report["ticks"] > 300 and report["period_p50_ms"] > 0.0
    assert report["sched_fifo"] is False
    assert not h.core_alive and not h.recorder_alive
    with pytest.raises(FileNotFoundError):
        shared_memory.SharedMemory(name=h.shm_name)
    with pytest.raises(RuntimeError, match="closed"):
        h.submit(EStop())
    (trial,) = StudyIndex(tmp_path / "default").trials()
    assert trial["complete"] == 1 and trial["outcome"] == "aborted"
    h_rows = read_trial(tmp_path / "default" / trial["trace_dir"])["haptic"]
    assert len(h_rows) > 100 and (h_rows["mode"] == "guidance").all()
    assert h_rows["hold"].any() and not h_rows["hold"].all()  # the e-stop is in the trace


def _bad_factory():
    raise RuntimeError("no such device")


def test_start_failure_is_reported():
    with pytest.raises(RuntimeError, match="no such device"):
        start_runtime(
            device_factory=_bad_factory,
            core_factory=fake_core_factory,
            runtime_config=RuntimeConfig(realtime={"priority_enabled": False}),
            record=False,
        )


def test_runtime_from_system_config_fake_devices_and_bad_config(tmp_path):
    """``gazeguide serve``'s path: the system config names fake devices, the composition
    root starts the core process with the real controller over them."""
    from app.config.base import ConfigError
    from app.system.config import load_system_config
    from app.system.runtime import start_runtime as start_system

    with pytest.raises(ConfigError, match="unknown gaze device type 'eyelink'"):
        load_system_config(None, ["devices.gaze.type=eyelink"])
    cfg = load_system_config(
        None,
        [f"devices.{kind}.type=fake" for kind in ("gaze", "haptic", "depth", "robot")]
        + [
            "devices.gaze.fixate_px=[400, 300]",
            "runtime.realtime.priority_enabled=false",
            f"runtime.recording.dir={tmp_path}",
        ],
    )
    h = start_system(cfg)
    try:
        wait_for(lambda: h.ticks() > 50)
        snap = h.snapshot()
        assert snap.simulated and snap.qpos is not None  # the fakes' stand-in world
        assert h.param_schema().ranges["height_m"].hi == cfg.controller.ranges.height_m[1]
    finally:
        h.close()


def test_core_process_death_shows_fault_and_close_stays_bounded():
    import os
    import signal

    h = start_runtime(
        device_factory=fake_device_factory,
        core_factory=fake_core_factory,
        runtime_config=RuntimeConfig(realtime={"priority_enabled": False}),
        record=False,
    )
    try:
        wait_for(lambda: h.ticks() > 50)
        os.kill(h.core_pid, signal.SIGKILL)
        s = wait_for(lambda: (x := h.snapshot()).extra["core"]["exit_code"] is not None and x)
        assert "core process died: killed by SIGKILL" in s.faults and s.estop
        assert s.extra["core"] == {
            "alive": False,
            "exit_code": -9,
            "restarts": 0,
            "reason": "killed by SIGKILL",
        }
    finally:
        closer = threading.Thread(target=h.close, daemon=True)
        closer.start()
        closer.join(timeout=60.0)  # a hang guard only: fails if close() never returns
    assert not closer.is_alive(), "close() hung"
    assert not h.core_alive and not h.recorder_alive
    with pytest.raises(FileNotFoundError):  # the snapshot block is freed
        shared_memory.SharedMemory(name=h.shm_name)
