"""A command that raises while the core applies it is a latched fault ("command <Name>
refused: <msg>"), never a dead loop; seeds out of range are refused by the core itself.
Fake devices, in-process core, simulated clock."""

from __future__ import annotations

import pytest

from app.devices.fake_set import FakeClock, make_fake_devices
from app.runtime.api import (
    CountAttempt,
    EStop,
    MarkOutcome,
    ParamsUpdate,
    Rearm,
    ResetTrial,
    SetParams,
    StartTrial,
    StopTrial,
)
from app.runtime.core import Core
from app.runtime.fakes import FakeAssist, FakeGazePipeline
from app.runtime.safety import MAX_FAULT_CHARS

DT = 0.001
ZERO3 = (0.0, 0.0, 0.0)


class BrokenAssist(FakeAssist):
    """Raises in ``set_params`` / ``reset`` once ``broken`` is set."""

    broken: str | None = None

    def set_params(self, params):
        if self.broken:
            raise RuntimeError(self.broken)
        super().set_params(params)

    def reset(self):
        if self.broken:
            raise RuntimeError(self.broken)
        super().reset()


class BrokenRecorder:
    """A record sink whose trial rows fail (the trial book does not catch them)."""

    def __init__(self) -> None:
        self.fail_close = False

    def haptic(self, row): ...
    def gaze(self, row): ...
    def robot(self, row): ...
    def scene(self, row): ...
    def event(self, *a): ...
    def poll(self, now_s): ...

    def trial_started(self, t_s, number, info):
        pass

    def trial_relabeled(self, t_s, number, outcome, *, reason=None): ...

    def trial_closed(self, t_s, number, outcome, *, reason=None, elapsed_s=None):
        if self.fail_close:
            raise OSError("disk gone")


def make(recorder=None):
    clock = FakeClock(0.0)
    dev = make_fake_devices(clock)
    assist = BrokenAssist()
    core = Core(dev, assist=assist, gaze_pipeline=FakeGazePipeline(), recorder=recorder)
    return clock, assist, core


def run(core, clock, seconds):
    for _ in range(int(round(seconds / DT))):
        clock.t_s += DT
        core.tick(clock.t_s)


def refused(snap, name):
    return [f for f in snap.faults if f.startswith(f"command {name} refused: ")]


def assert_latched_then_rearmed(core, clock, assist, name, text):
    steps = assist.steps
    run(core, clock, 0.05)
    s = core.snapshot()
    msgs = refused(s, name)
    assert msgs and text in msgs[0], s.faults
    assert s.force_device_n == ZERO3 and s.extra["holding"]
    assert assist.steps > steps  # the loop ticks on
    run(core, clock, 0.05)
    assert refused(core.snapshot(), name)  # latched, not a one-tick message
    assist.broken = None
    core.submit(Rearm(who="sup"))
    run(core, clock, 0.02)
    assert not refused(core.snapshot(), name)


def test_set_params_that_raises_is_a_latched_fault():
    clock, assist, core = make()
    run(core, clock, 0.05)
    assist.broken = "controller refused the update"
    core.submit(SetParams(ParamsUpdate(mode="guidance"), who="t"))
    assert_latched_then_rearmed(core, clock, assist, "SetParams", "controller refused the update")


def test_reset_trial_that_raises_is_a_latched_fault():
    clock, assist, core = make()
    assist.broken = "reset failed"
    core.submit(ResetTrial(who="t"))
    assert_latched_then_rearmed(core, clock, assist, "ResetTrial", "reset failed")


def test_mark_outcome_whose_row_fails_is_a_latched_fault():
    rec = BrokenRecorder()
    clock, assist, core = make(recorder=rec)
    core.submit(StartTrial(who="t"))
    run(core, clock, 0.02)
    rec.fail_close = True
    core.submit(MarkOutcome(success=True, who="t"))
    assert_latched_then_rearmed(core, clock, assist, "MarkOutcome", "disk gone")


def test_an_unknown_command_is_a_latched_fault():
    clock, assist, core = make()
    core.submit(object())
    assert_latched_then_rearmed(core, clock, assist, "object", "unknown command type object")


def unchecked_start(who: str, seed) -> StartTrial:
    """A StartTrial that skipped its own field check, as one unpickled from the command
    queue does (unpickling never runs ``__post_init__``): the core must check again."""
    cmd = object.__new__(StartTrial)
    for name, value in (("who", who), ("seed", seed), ("study_trial_id", None)):
        object.__setattr__(cmd, name, value)
    return cmd


def test_the_command_checks_its_seed_itself():
    for bad in (-1, 2**31, True, 1.5):
        with pytest.raises(ValueError, match="StartTrial.seed"):
            StartTrial(who="t", seed=bad)


@pytest.mark.parametrize(
    "seed", [-1, 2**31, 2**53 + 1, 10**400, True, 1.5], ids=lambda s: str(s)[:12]
)
def test_a_seed_out_of_range_is_refused_and_changes_nothing(seed):
    clock, assist, core = make()
    core.submit(StartTrial(who="t", seed=3))
    run(core, clock, 0.02)
    before = core.snapshot()
    assert before.trial_state == "running" and before.extra["scene_seed"] == 3
    core.submit(unchecked_start("t", seed))
    run(core, clock, 0.02)
    s = core.snapshot()
    assert refused(s, "StartTrial") and "seed" in refused(s, "StartTrial")[0]
    assert s.trial_number == before.trial_number  # no new trial, no new scene
    assert s.extra["scene_seed"] == 3
    # the fault ended the open trial as aborted (never the participant's failure)
    assert s.trial_state == "aborted"


def test_the_largest_seed_is_accepted():
    clock, assist, core = make()
    core.submit(StartTrial(who="t", seed=2**31 - 1))
    run(core, clock, 0.02)
    s = core.snapshot()
    assert not s.faults and s.extra["scene_seed"] == 2**31 - 1


def test_a_huge_fault_message_is_cut():
    clock, assist, core = make()
    assist.broken = "x" * 100_000
    core.submit(SetParams(ParamsUpdate(mode="guidance"), who="t"))
    run(core, clock, 0.02)
    (msg,) = refused(core.snapshot(), "SetParams")
    assert len(msg) == MAX_FAULT_CHARS and msg.endswith("...")


def test_every_other_command_still_applies_after_a_refused_one():
    clock, assist, core = make()
    core.submit(unchecked_start("t", -5))
    core.submit(EStop(who="t"))  # same tick, after the refused one
    run(core, clock, 0.02)
    s = core.snapshot()
    assert s.estop and refused(s, "StartTrial")
    core.submit(Rearm(who="t"))
    core.submit(StartTrial(who="t"))
    core.submit(CountAttempt(who="t"))
    run(core, clock, 0.02)
    s = core.snapshot()
    assert not s.faults and s.trial_state == "running" and s.attempts == 1
    core.submit(StopTrial(who="t"))
    run(core, clock, 0.02)
    assert core.snapshot().trial_state == "stopped"
