"""The e-stop's own path to the core (issue #12: no other command can queue in front of
it): the e-stop line the console raises before it queues an EStop, read by the core
at every tick edge (app.runtime.core_process.EStopLine), and the core's immediate
e-stop (Core.estop_now). Order is kept: a re-arm sent before an e-stop never undoes it.
Simulated clock or conditions with generous timeouts; no timing asserted."""

from __future__ import annotations

from waiting import wait_for

from app.devices.fake_set import FakeClock, make_fake_devices
from app.runtime.api import EStop, ParamsUpdate, Rearm, SetParams, StartTrial
from app.runtime.config import RuntimeConfig
from app.runtime.core import Core
from app.runtime.core_process import EStopLine
from app.runtime.fakes import FakeAssist, FakeGazePipeline, fake_core_factory, fake_device_factory
from app.runtime.process import start_runtime


class Counter:
    """A stand-in for the shared ``RawValue("q")``."""

    def __init__(self) -> None:
        self.value = 0


def test_the_line_signals_each_raise_once():
    counter = Counter()
    line = EStopLine(counter)
    assert not line.poll()
    counter.value += 1
    assert line.poll() and not line.poll()
    counter.value += 2  # two e-stops between ticks: one signal, both counted
    assert line.poll() and line.signalled == 3


def test_a_rearm_sent_before_a_signalled_estop_is_dropped():
    counter = Counter()
    line = EStopLine(counter)
    # the console sent Rearm, then EStop: the line is read before the queue delivers
    counter.value += 1
    assert line.poll()
    assert not line.admit(Rearm(who="sup"))  # it came before the e-stop: superseded
    assert line.admit(EStop(who="sup"))  # the e-stop's own command goes on
    # a re-arm sent after the e-stop (its command has come through) applies
    assert line.admit(Rearm(who="sup"))
    assert line.dropped_rearms == 1


def test_other_commands_pass_the_line_in_order():
    line = EStopLine(Counter())
    cmds = [SetParams(ParamsUpdate(sigma=0.4), who="a"), StartTrial(who="a"), Rearm(who="a")]
    assert [line.admit(c) for c in cmds] == [True, True, True]
    assert not EStopLine(None).poll()  # no line (an in-process core): never signals


def _core():
    clock = FakeClock(0.0)
    dev = make_fake_devices(clock)
    core = Core(
        dev, runtime_config=RuntimeConfig(), assist=FakeAssist(), gaze_pipeline=FakeGazePipeline()
    )
    return clock, dev, core


def _run(core, clock, ticks: int) -> None:
    for _ in range(ticks):
        clock.t_s += 0.001
        core.tick(clock.t_s)


def test_estop_now_zeroes_the_force_before_any_queued_command(caplog):
    clock, dev, core = _core()
    dev.gaze.fixate_px = (400.0, 300.0)
    _run(core, clock, 500)
    core.submit(StartTrial(who="sup"))
    _run(core, clock, 200)
    assert any(v != 0.0 for v in dev.haptic.last_force)
    core.submit(Rearm(who="sup"))  # queued before; the line is read first
    core.estop_now("the e-stop line")
    assert dev.haptic.last_force == (0.0, 0.0, 0.0)  # written at once, not next tick
    assert core.snapshot().estop
    with caplog.at_level("WARNING", logger="app.runtime.core"):
        core.submit(EStop(who="sup"))  # its command follows: the trial pauses
        _run(core, clock, 1)
    s = core.snapshot()
    assert s.trial_state == "paused"
    # the log names who sent it, though the line latched it first
    assert [r.getMessage() for r in caplog.records if "e-stop by" in r.getMessage()] == [
        "e-stop by sup"
    ]
    # (the process loop drops that earlier Rearm: EStopLine.admit, tested above)


def test_the_core_process_keeps_the_order_of_rearm_and_estop():
    h = start_runtime(
        device_factory=fake_device_factory,
        core_factory=fake_core_factory,
        runtime_config=RuntimeConfig(realtime={"priority_enabled": False}),
    )
    try:
        wait_for(lambda: h.ticks() > 100)
        h.submit(EStop(who="t"))
        wait_for(lambda: h.snapshot().estop)
        # re-arm then e-stop, back to back: it ends e-stopped
        h.submit(Rearm(who="t"))
        h.submit(EStop(who="t"))
        n = h.ticks()
        wait_for(lambda: h.ticks() > n + 50)  # both long through the queue
        assert h.snapshot().estop
        # a re-arm after the e-stop re-arms (the line's count caught up)
        h.submit(Rearm(who="t"))
        wait_for(lambda: not h.snapshot().estop)
        # e-stop then re-arm, back to back: it ends armed
        h.submit(EStop(who="t"))
        h.submit(Rearm(who="t"))
        n = h.ticks()
        wait_for(lambda: h.ticks() > n + 50)
        assert not h.snapshot().estop
    finally:
        h.close()
