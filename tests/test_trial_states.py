"""Honest trial states: an e-stop pauses (clock stopped) or aborts the trial, a fault
aborts it, never a participant failure; re-arm resumes or restarts (issue #13)."""

from __future__ import annotations

import pytest

from app.devices.fake_set import FakeClock, make_fake_devices
from app.runtime.api import EStop, MarkOutcome, Rearm, StartTrial, StopTrial
from app.runtime.core import Core
from app.runtime.fakes import FakeAssist, FakeGazePipeline

DT = 0.001


class TimeoutMonitor:
    """A trial monitor with the real one's timeout rule: fails ``timeout_s`` after the
    trial's start, plus whatever pause it was told to leave out."""

    def __init__(self, timeout_s: float) -> None:
        self.timeout_s = timeout_s
        self.t0_s = 0.0

    def update(self, t_s):
        return (False, "timeout") if t_s - self.t0_s >= self.timeout_s else None

    def reset(self, t_s):
        self.t0_s = t_s

    def extend_timeout(self, paused_s):
        self.t0_s += paused_s


class Trials:
    """A RecordSink that keeps the trial rows and events."""

    def __init__(self):
        self.events, self.started, self.closed = [], [], []
        self.close_details, self.relabeled = [], []

    def event(self, t_s, kind, who, detail):
        self.events.append((kind, who, detail))

    def trial_started(self, t_s, number, info):
        self.started.append((number, info.get("seed")))

    def trial_closed(self, t_s, number, outcome, *, reason=None, elapsed_s=None):
        self.closed.append((number, outcome))
        self.close_details.append((number, reason, elapsed_s))

    def trial_relabeled(self, t_s, number, outcome, *, reason=None):
        self.relabeled.append((number, outcome, reason))

    def haptic(self, row): ...
    def gaze(self, row): ...
    def robot(self, row): ...
    def scene(self, row): ...
    def poll(self, t_s): ...


def make(monitor=None):
    clock = FakeClock(0.0)
    dev = make_fake_devices(clock)
    if monitor is not None:
        dev.sim.trial_monitor = monitor
    assist = FakeAssist()
    rec = Trials()
    core = Core(dev, assist=assist, gaze_pipeline=FakeGazePipeline(), recorder=rec)
    return clock, dev, assist, core, rec


def run(core, clock, seconds):
    for _ in range(int(round(seconds / DT))):
        clock.t_s += DT
        core.tick(clock.t_s)


def test_estop_pauses_the_clock_and_rearm_resumes_it():
    mon = TimeoutMonitor(timeout_s=2.0)
    clock, dev, _, core, rec = make(mon)
    core.submit(StartTrial(who="t"))
    run(core, clock, 1.5)
    core.submit(EStop(who="sup"))
    run(core, clock, 0.01)
    s = core.snapshot()
    assert s.estop and s.trial_state == "paused"
    frozen = s.trial_elapsed_s
    assert frozen == pytest.approx(1.5, abs=0.02)
    run(core, clock, 5.0)  # longer than the timeout: a paused trial does not time out
    s = core.snapshot()
    assert s.trial_state == "paused" and s.trial_elapsed_s == pytest.approx(frozen)
    assert rec.closed == []
    core.submit(Rearm(who="sup"))
    run(core, clock, 0.3)
    s = core.snapshot()
    assert not s.estop and s.trial_state == "running"
    assert s.trial_elapsed_s == pytest.approx(frozen + 0.3, abs=0.02)
    run(core, clock, 0.5)  # 1.5 + 0.3 + 0.5 > 2 s of trial time: now the timeout
    s = core.snapshot()
    assert s.trial_state == "failed" and s.failure_reason == "timeout"
    assert s.trial_elapsed_s == pytest.approx(2.0, abs=0.06)  # the monitor runs at 20-50 Hz
    kinds = [k for k, _, _ in rec.events]
    assert "trial_pause" in kinds and "trial_resume" in kinds


def test_state_is_never_running_while_estopped():
    clock, dev, _, core, _ = make()
    core.submit(StartTrial(who="t"))
    run(core, clock, 0.1)
    core.submit(EStop(who="sup"))
    for _ in range(50):
        run(core, clock, 0.02)
        s = core.snapshot()
        assert s.estop and s.trial_state != "running"


def test_estop_abort_records_aborted_with_reason():
    clock, dev, _, core, rec = make(TimeoutMonitor(timeout_s=60.0))
    core.submit(StartTrial(who="t"))
    run(core, clock, 0.2)
    core.submit(EStop(who="sup", trial="abort"))
    run(core, clock, 0.05)
    s = core.snapshot()
    assert s.trial_state == "aborted" and "e-stop" in s.failure_reason
    assert rec.closed == [(1, "aborted")]
    assert ("trial_end", "sup", "aborted e-stop by sup") in rec.events
    core.submit(Rearm(who="sup"))
    run(core, clock, 0.05)
    assert core.snapshot().trial_state == "aborted"  # re-arm does not reopen it


def test_rearm_restart_aborts_and_starts_the_same_scene_again():
    clock, dev, _, core, rec = make(TimeoutMonitor(timeout_s=60.0))
    core.submit(StartTrial(who="t", seed=7))
    run(core, clock, 0.5)
    core.submit(EStop(who="sup"))
    run(core, clock, 0.05)
    core.submit(Rearm(who="sup", trial="restart"))
    run(core, clock, 0.1)
    s = core.snapshot()
    assert s.trial_state == "running" and s.trial_number == 2
    assert s.trial_elapsed_s == pytest.approx(0.1, abs=0.01)
    assert rec.closed == [(1, "aborted")]
    assert rec.started == [(1, 7), (2, 7)]  # the same scene seed again


def test_fault_aborts_the_trial_not_a_participant_failure():
    clock, dev, assist, core, rec = make(TimeoutMonitor(timeout_s=60.0))
    core.submit(StartTrial(who="t"))
    run(core, clock, 0.2)
    assist.fail = ZeroDivisionError("boom")
    run(core, clock, 0.05)
    s = core.snapshot()
    assert s.trial_state == "aborted"
    assert s.failure_reason.startswith("fault: ") and "boom" in s.failure_reason
    assert rec.closed == [(1, "aborted")]


def test_stop_and_verdict_of_a_paused_trial_end_at_the_pause():
    clock, dev, _, core, rec = make()
    core.submit(StartTrial(who="t"))
    run(core, clock, 0.4)
    core.submit(EStop(who="sup"))
    run(core, clock, 1.0)
    core.submit(StopTrial(who="sup"))
    run(core, clock, 0.01)
    s = core.snapshot()
    assert s.trial_state == "stopped"
    assert s.trial_elapsed_s == pytest.approx(0.4, abs=0.01)
    core.submit(Rearm(who="sup"))
    core.submit(StartTrial(who="t"))
    run(core, clock, 0.2)
    core.submit(EStop(who="sup"))
    run(core, clock, 0.5)
    core.submit(MarkOutcome(success=True, who="sup"))
    run(core, clock, 0.01)
    s = core.snapshot()
    assert s.trial_state == "succeeded" and s.trial_elapsed_s == pytest.approx(0.2, abs=0.01)
