"""Operator routing in the core (SetOperator / OperatorInput -> devices.extras
["operator_input"]) with fake devices; the snapshot's operator, scene seed and gaze
sample count through shared memory; the process publishes on each new gaze sample.
No timing asserted."""

from __future__ import annotations

import dataclasses

import pytest
from waiting import wait_for

from app.devices.fake_set import FakeClock, make_fake_devices
from app.runtime.api import CountAttempt, OperatorInput, SetOperator, StartTrial
from app.runtime.config import RuntimeConfig
from app.runtime.core import Core
from app.runtime.fakes import FakeAssist, FakeGazePipeline
from app.runtime.shm import SnapshotReader, SnapshotWriter

DT = 0.001


def make():
    clock = FakeClock(0.0)
    dev = make_fake_devices(clock)
    core = Core(dev, assist=FakeAssist(), gaze_pipeline=FakeGazePipeline())
    return clock, dev, core


def run(core, clock, seconds):
    for _ in range(int(round(seconds / DT))):
        clock.t_s += DT
        core.tick(clock.t_s)


def test_set_operator_person_routes_mouse_stylus_and_close_to_the_fakes():
    clock, dev, core = make()
    dev.gaze.fixate_px = (100.0, 100.0)  # the test's script ("simulated")
    run(core, clock, 0.2)
    assert core.snapshot().extra["operator"] == "simulated"
    core.submit(SetOperator("person", who="t"))
    core.submit(StartTrial(who="t"))
    core.submit(OperatorInput(gaze_x_px=400.0, gaze_y_px=300.0))
    run(core, clock, 0.3)
    s = core.snapshot()
    assert s.extra["operator"] == "person"
    assert s.gaze_px == (400.0, 300.0)
    x0 = dev.haptic.pos_device_m
    core.submit(OperatorInput(stylus_delta_device_m=(0.01, -0.02, 0.0)))
    core.submit(OperatorInput(close=True))
    run(core, clock, 0.01)
    assert dev.haptic.pos_device_m == pytest.approx((x0[0] + 0.01, x0[1] - 0.02, x0[2]))
    assert core.snapshot().attempts == 1
    # no mouse for longer than the timeout: the gaze is lost, then stale
    run(core, clock, 1.5)
    assert core.snapshot().gaze_px is None
    core.submit(SetOperator("simulated", who="t"))
    run(core, clock, 0.3)
    s = core.snapshot()
    assert s.extra["operator"] == "simulated" and s.gaze_px == (100.0, 100.0)  # script back


def test_person_only_input_is_ignored_while_simulated():
    clock, dev, core = make()
    op = dev.sim.operator_input
    core.submit(OperatorInput(stylus_delta_device_m=(0.01, 0.0, 0.0)))
    run(core, clock, 0.01)
    assert op.ignored_inputs == 1 and dev.haptic.pos_device_m == (0.0, 0.0, 0.0)


def test_no_sink_warns_and_the_loop_goes_on():
    clock, dev, _ = make()
    dev.sim.operator_input = None
    core = Core(dev, assist=FakeAssist(), gaze_pipeline=FakeGazePipeline())
    core.submit(OperatorInput(gaze_x_px=1.0, gaze_y_px=2.0))
    core.submit(CountAttempt(who="t"))
    run(core, clock, 0.01)
    s = core.snapshot()
    assert any("no browser operator input" in w for w in s.extra["warnings"])
    assert s.attempts == 1 and not s.faults


def test_operator_scene_seed_and_gaze_count_cross_shared_memory():
    clock, dev, core = make()
    dev.sim.world.seed = 42
    core.submit(SetOperator("person", who="t"))
    core.submit(OperatorInput(gaze_x_px=400.0, gaze_y_px=300.0))
    run(core, clock, 0.2)
    s = core.snapshot()
    assert s.extra["scene_seed"] == 42 and s.extra["gaze_samples"] > 5
    w = SnapshotWriter(max_nq=16)
    r = SnapshotReader(w.name, max_nq=16)
    try:
        w.write(s)
        got = r.read()
        for k in ("operator", "scene_seed", "gaze_samples"):
            assert got.extra[k] == s.extra[k], k
        extra = {k: v for k, v in s.extra.items() if k != "scene_seed"}
        w.write(dataclasses.replace(s, extra=extra))
        assert "scene_seed" not in r.read().extra  # no seed -> none reported
    finally:
        r.close()
        w.close()


def test_the_process_publishes_on_each_new_gaze_sample():
    from app.runtime.fakes import fake_core_factory, fake_device_factory
    from app.runtime.process import start_runtime

    got = {}
    for on_gaze in (True, False):
        # a 1 Hz timer: more publishes than the timer gives come from the gaze samples
        cfg = RuntimeConfig(
            publish_rate_hz=1.0, publish_on_gaze=on_gaze, realtime={"priority_enabled": False}
        )
        with start_runtime(
            device_factory=fake_device_factory,
            core_factory=fake_core_factory,
            runtime_config=cfg,
            record=False,
        ) as h:
            t0_s = wait_for(h.snapshot).t_s
            s = wait_for(lambda: (x := h.snapshot()).extra["gaze_samples"] >= 30 and x)
            # counters, read after that snapshot: publishes so far vs. what it saw
            got[on_gaze] = (h.snapshots_published(), s.extra["gaze_samples"], s.t_s - t0_s)
            if on_gaze:  # SetOperator crosses the process boundary too
                h.submit(SetOperator("person", who="t"))
                wait_for(lambda: h.snapshot().extra["operator"] == "person")
    pubs, gaze, _ = got[True]
    # one publish per tick with a new sample; catching up on a loaded machine may put
    # several samples in one tick, hence the half
    assert pubs >= gaze // 2
    pubs, gaze, core_elapsed_s = got[False]
    # timer only: the first publish, one per core-clock second, one after the read
    assert pubs <= 2 + int(core_elapsed_s * 1.0) + 1
    assert pubs < gaze // 4
