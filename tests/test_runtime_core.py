"""Core.tick with fake devices: composition, multi-rate tasks, watchdogs, safe state,
commands. Simulated clock, no threads, no timing asserted."""

from __future__ import annotations

import dataclasses
import math

import pytest

from app.config.base import ConfigError, validate_config
from app.devices.base import DeviceDisconnected, GazeSample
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
from app.runtime.config import RuntimeConfig
from app.runtime.core import Core
from app.runtime.fakes import FakeAssist, FakeGazePipeline

DT = 0.001
NAN, INF = float("nan"), float("inf")


def make(**cfg):
    clock = FakeClock(0.0)
    dev = make_fake_devices(clock)
    assist = FakeAssist()
    core = Core(
        dev,
        runtime_config=RuntimeConfig(**cfg),
        assist=assist,
        gaze_pipeline=FakeGazePipeline(),
    )
    return clock, dev, assist, core


def run(core, clock, seconds):
    n = int(round(seconds / DT))
    for _ in range(n):
        clock.t_s += DT
        core.tick(clock.t_s)


def norm(v):
    return math.sqrt(sum(x * x for x in v))


def test_composes_devices_and_rates():
    clock, dev, assist, core = make()
    dev.gaze.fixate_px = (400.0, 300.0)
    run(core, clock, 1.0)
    s = core.snapshot()
    assert assist.steps == 1000
    assert dev.sim.world.steps == 1000  # lockstep with the haptic tick
    assert 19 <= len(dev.robot.commands) <= 21  # 20 Hz robot task
    assert s.target_world_m is not None
    # fake camera: 1 m above a table at z=0, looking down; grasping offset 3.3 cm
    assert s.target_world_m[2] == pytest.approx(-0.033)
    assert s.target_world_m[0] == pytest.approx((400 - 320) / 500.0)
    assert s.confidence > 0.5 and s.gaze_valid and s.fixating
    assert norm(dev.haptic.last_force) > 0.0  # pulled toward the target
    assert not s.faults and not s.estop
    assert s.simulated
    names = {lp.name: lp for lp in s.loops}
    assert names["gaze"].rate_hz == 60.0
    assert names["haptic"].measured_hz == pytest.approx(1000.0, rel=1e-3)
    assert s.qpos is not None and s.qpos[0] == pytest.approx(1.0)


def test_target_offset_follows_task():
    clock, dev, assist, core = make()
    core.submit(SetParams(ParamsUpdate(task="cutting"), who="t"))
    dev.gaze.fixate_px = (320.0, 240.0)
    run(core, clock, 0.3)
    assert core.snapshot().target_world_m == pytest.approx((0.0, 0.0, 0.0))


def test_stale_stylus_zero_force_robot_holds_then_recovers():
    clock, dev, assist, core = make()
    dev.gaze.fixate_px = (400.0, 300.0)
    run(core, clock, 0.5)
    assert norm(dev.haptic.last_force) > 0.0
    n_cmd = len(dev.robot.commands)
    dev.haptic.stale_by_s = 0.006  # older than 5 ms
    run(core, clock, 0.3)
    s = core.snapshot()
    assert dev.haptic.last_force == (0.0, 0.0, 0.0)
    assert all(f == (0.0, 0.0, 0.0) for f in dev.haptic.forces[-290:])
    assert dev.robot.holding and len(dev.robot.commands) == n_cmd
    assert any("stylus" in f for f in s.faults)
    dev.haptic.stale_by_s = 0.004  # within the limit again: not latched
    run(core, clock, 0.3)
    assert norm(dev.haptic.last_force) > 0.0
    assert len(dev.robot.commands) > n_cmd and not core.snapshot().faults


def test_nan_stylus_timestamp_counts_as_stale():
    clock, dev, assist, core = make()
    dev.gaze.fixate_px = (400.0, 300.0)
    run(core, clock, 0.5)
    assert norm(dev.haptic.last_force) > 0.0
    n_cmd = len(dev.robot.commands)
    dev.haptic.stale_by_s = float("nan")  # the sample's t_s is NaN
    run(core, clock, 0.2)
    assert core.holding and any("stylus" in f for f in core.snapshot().faults)
    assert all(f == (0.0, 0.0, 0.0) for f in dev.haptic.forces[-190:])
    assert dev.robot.holding and len(dev.robot.commands) == n_cmd
    dev.haptic.stale_by_s = 0.0  # a good timestamp again: stale is not latched
    run(core, clock, 0.2)
    assert not core.holding and norm(dev.haptic.last_force) > 0.0


@pytest.mark.parametrize("field", ["pos", "vel"])
def test_nan_stylus_sample_zero_force_and_robot_holds(field):
    clock, dev, assist, core = make()
    dev.gaze.fixate_px = (400.0, 300.0)
    run(core, clock, 0.5)
    n_cmd, n_steps = len(dev.robot.commands), assist.steps
    if field == "pos":
        dev.haptic.pos_device_m = (float("nan"), 0.0, 0.0)
    else:
        read = dev.haptic.read
        dev.haptic.read = lambda: dataclasses.replace(
            read(), vel_device_m_s=(0.0, float("inf"), 0.0)
        )
    run(core, clock, 0.2)
    faults = core.snapshot().faults
    assert any(f.startswith("haptic") and "stylus sample not finite" in f for f in faults)
    assert assist.steps == n_steps  # the controller never stepped on it
    assert all(f == (0.0, 0.0, 0.0) for f in dev.haptic.forces[-200:])
    assert dev.robot.holding and len(dev.robot.commands) == n_cmd


@pytest.mark.parametrize(
    "x,y,left,want",
    [
        (1.0, 2.0, True, True),
        (NAN, 2.0, True, False),
        (1.0, INF, True, False),
        (1.0, 2.0, False, False),
    ],
)
def test_gaze_sample_valid_is_a_plain_bool(x, y, left, want):
    v = GazeSample(0.0, x, y, left_valid=left).valid
    assert type(v) is bool and v is want


def test_haptic_disconnect_writes_one_zero_force_per_tick():
    clock, dev, assist, core = make()
    run(core, clock, 0.1)
    dev.haptic.fail = DeviceDisconnected("unplugged")
    run(core, clock, 0.01)  # entering the safe state may add its own zero write
    n0 = len(dev.haptic.forces)
    run(core, clock, 0.02)
    assert len(dev.haptic.forces) - n0 == 20
    assert all(f == (0.0, 0.0, 0.0) for f in dev.haptic.forces[n0:])


def test_gaze_older_than_limit_gives_zero_confidence():
    clock, dev, assist, core = make()
    dev.gaze.fixate_px = (400.0, 300.0)
    run(core, clock, 1.0)
    assert core.snapshot().confidence > 0.5
    dev.gaze.fixate_px = None  # tracker delivers nothing
    run(core, clock, 0.7)
    assert core.snapshot().confidence > 0.5  # still within 0.75 s
    run(core, clock, 0.1)
    s = core.snapshot()
    assert s.confidence == 0.0 and not s.gaze_valid
    assert dev.haptic.last_force == (0.0, 0.0, 0.0)  # the fake's pull scales with ci
    assert any("gaze" in w for w in s.extra["warnings"])


def test_invalid_gaze_samples_count_as_lost():
    clock, dev, assist, core = make()
    dev.gaze.fixate_px = (400.0, 300.0)
    run(core, clock, 0.5)
    dev.gaze.fixate_px = None
    for i in range(60):  # a full second of invalid samples
        dev.gaze.feed(GazeSample(t_s=clock.t_s + i / 60, x_px=float("nan"), y_px=float("nan")))
        run(core, clock, 1 / 60)
    assert core.snapshot().confidence == 0.0


def test_no_valid_depth_keeps_previous_target():
    clock, dev, assist, core = make()
    dev.gaze.fixate_px = (400.0, 300.0)
    run(core, clock, 0.3)
    first = core.snapshot().target_world_m
    assert first is not None
    dev.camera.depth_m = 0.0  # invalid depth everywhere
    dev.gaze.fixate_px = (100.0, 100.0)  # a new fixation elsewhere
    run(core, clock, 0.3)
    s = core.snapshot()
    assert s.target_world_m == first
    assert s.extra["no_depth_count"] >= 1
    dev.camera.depth_m = 1.0
    dev.gaze.fixate_px = (200.0, 100.0)
    run(core, clock, 0.3)
    assert core.snapshot().target_world_m != first


def test_no_target_shows_zero_confidence():
    clock, dev, assist, core = make()
    dev.camera.depth_m = 0.0
    dev.gaze.fixate_px = (400.0, 300.0)
    run(core, clock, 1.0)
    s = core.snapshot()
    assert s.target_world_m is None and s.confidence == 0.0


@pytest.mark.parametrize("max_step,max_speed", [(0.02, 0.3), (0.005, 2.0)])
def test_robot_command_step_and_speed_limited(max_step, max_speed):
    clock, dev, assist, core = make(robot_max_step_m=max_step, robot_max_speed_m_s=max_speed)
    run(core, clock, 0.2)
    dev.haptic.pos_device_m = (0.5, 0.0, 0.0)  # 1 m jump in world
    run(core, clock, 2.0)
    cmds = [c.tool_pos_world_m for c in dev.robot.commands]
    limit = min(max_step, max_speed / 20.0) + 1e-9
    steps = [norm([b[i] - a[i] for i in range(3)]) for a, b in zip(cmds, cmds[1:], strict=False)]
    assert max(steps) <= limit
    assert max(steps) == pytest.approx(limit, rel=1e-3)  # it does move, at the limit
    assert cmds[-1][0] > cmds[0][0]


def _finite_cmds(dev):
    return all(math.isfinite(x) for c in dev.robot.commands for x in c.tool_pos_world_m)


def test_nan_measured_tool_position_never_reaches_a_command():
    clock, dev, assist, core = make()
    dev.robot.tool_pos_world_m = (float("nan"), 0.0, 0.3)  # before the first command
    run(core, clock, 0.3)
    assert _finite_cmds(dev) and not dev.robot.commands
    assert any(f.startswith("robot") and "not finite" in f for f in core.snapshot().faults)
    assert dev.robot.holding and dev.haptic.last_force == (0.0, 0.0, 0.0)
    # a NaN measurement while holding, then Rearm: the limiter is not seeded with it
    dev.robot.tool_pos_world_m = (0.0, 0.0, 0.3)
    core.submit(Rearm(who="t"))
    run(core, clock, 0.2)
    assert dev.robot.commands and _finite_cmds(dev) and not core.holding


def test_non_finite_robot_command_is_never_sent(monkeypatch):
    import app.runtime.robot_task as robot_task

    clock, dev, assist, core = make()
    run(core, clock, 0.2)
    n_cmd = len(dev.robot.commands)
    assert n_cmd > 0
    monkeypatch.setattr(robot_task, "limit_step", lambda *a: (float("nan"), 0.0, 0.0))
    run(core, clock, 0.2)
    assert len(dev.robot.commands) == n_cmd and _finite_cmds(dev)
    assert any("robot command not finite" in f for f in core.snapshot().faults)
    assert dev.robot.holding


def test_exception_in_controller_latches_safe_state_until_rearm(caplog):
    clock, dev, assist, core = make()
    dev.gaze.fixate_px = (400.0, 300.0)
    run(core, clock, 0.5)
    n_cmd = len(dev.robot.commands)
    assist.fail = ZeroDivisionError("boom")
    with caplog.at_level("ERROR"):
        run(core, clock, 0.2)
    assert "boom" in caplog.text
    s = core.snapshot()
    assert any("ZeroDivisionError" in f for f in s.faults)
    assert dev.haptic.last_force == (0.0, 0.0, 0.0) and dev.robot.holding
    assert len(dev.robot.commands) == n_cmd
    assist.fail = None
    run(core, clock, 0.2)  # latched: still holding after the cause is gone
    assert core.snapshot().faults and dev.haptic.last_force == (0.0, 0.0, 0.0)
    core.submit(Rearm(who="t"))
    run(core, clock, 0.2)
    assert not core.snapshot().faults and norm(dev.haptic.last_force) > 0.0
    assert len(dev.robot.commands) > n_cmd


class _Events:
    """A RecordSink that keeps only the events."""

    def __init__(self):
        self.events = []

    def event(self, t_s, kind, who, detail):
        self.events.append((kind, who, detail))

    def haptic(self, row): ...
    def gaze(self, row): ...
    def robot(self, row): ...
    def scene(self, row): ...
    def trial_started(self, t_s, trial_number, info): ...
    def trial_closed(self, t_s, trial_number, outcome, *, reason=None, elapsed_s=None): ...
    def trial_relabeled(self, t_s, trial_number, outcome, *, reason=None): ...
    def poll(self, now_s): ...


def test_changing_fault_message_logs_and_records_once_while_latched(caplog):
    clock = FakeClock(0.0)
    dev = make_fake_devices(clock)
    assist = FakeAssist()
    rec = _Events()
    core = Core(dev, assist=assist, gaze_pipeline=FakeGazePipeline(), recorder=rec)
    run(core, clock, 0.1)
    with caplog.at_level("ERROR", logger="app.runtime.core"):
        for i in range(200):
            assist.fail = RuntimeError(f"diverged at tick {i}")
            run(core, clock, DT)
    faults = [e for e in rec.events if e[0] == "fault"]
    assert len(faults) == 1 and "tick 0" in faults[0][2]
    assert caplog.text.count("diverged at tick") == 1
    assert any("tick 199" in f for f in core.snapshot().faults)  # shown text is current
    assist.fail = None
    core.submit(Rearm(who="t"))
    run(core, clock, 0.01)
    assist.fail = RuntimeError("again")  # a new latch after Rearm is a new event
    run(core, clock, 0.01)
    assert len([e for e in rec.events if e[0] == "fault"]) == 2


def test_non_finite_force_is_a_fault():
    clock, dev, assist, core = make()
    assist.force_override = (float("nan"), 0.0, 0.0)
    run(core, clock, 0.1)
    assert core.snapshot().faults
    assert all(math.isfinite(x) for f in dev.haptic.forces for x in f)
    assert dev.haptic.last_force == (0.0, 0.0, 0.0)


@pytest.mark.parametrize("where", ["haptic", "gaze", "world"])
def test_device_failures_go_to_safe_state(where):
    clock, dev, assist, core = make()
    dev.gaze.fixate_px = (400.0, 300.0)
    run(core, clock, 0.5)
    exc = DeviceDisconnected(f"{where} unplugged")
    if where == "haptic":
        dev.haptic.fail = exc
    elif where == "gaze":
        dev.gaze.fail = exc
    else:
        dev.sim.world.fail = RuntimeError("mj_step diverged")
    run(core, clock, 0.2)
    s = core.snapshot()
    assert any(f.startswith(where) for f in s.faults), s.faults
    assert dev.haptic.last_force == (0.0, 0.0, 0.0) and dev.robot.holding


def test_estop_latches_until_rearm():
    clock, dev, assist, core = make()
    dev.gaze.fixate_px = (400.0, 300.0)
    run(core, clock, 0.5)
    core.submit(EStop(who="supervisor"))
    run(core, clock, 0.001)
    assert dev.haptic.last_force == (0.0, 0.0, 0.0) and dev.robot.holding
    n_cmd = len(dev.robot.commands)
    run(core, clock, 1.0)
    s = core.snapshot()
    assert s.estop and len(dev.robot.commands) == n_cmd
    assert all(f == (0.0, 0.0, 0.0) for f in dev.haptic.forces[-1000:])
    core.submit(Rearm(who="supervisor"))
    run(core, clock, 0.2)
    assert not core.snapshot().estop and norm(dev.haptic.last_force) > 0.0


def test_set_params_reaches_controller():
    clock, dev, assist, core = make()
    core.submit(SetParams(ParamsUpdate(mode="guidance", height_m=0.1), who="ui"))
    assert core.params().mode == "boundary"  # applied at the tick edge, not before
    run(core, clock, 0.001)
    assert core.params().mode == "guidance" and assist.params.height_m == 0.1
    assert core.snapshot().mode == "guidance"


def test_trial_lifecycle_and_attempts():
    clock, dev, assist, core = make()
    core.submit(StartTrial(who="ui", seed=7))
    run(core, clock, 0.5)
    s = core.snapshot()
    assert s.trial_state == "running" and s.trial_number == 1
    assert s.trial_elapsed_s == pytest.approx(0.499, abs=2e-3)
    assert dev.sim.world.resets == [7]
    dev.haptic.button_close = True  # rising edge = one attempt
    run(core, clock, 0.1)
    dev.haptic.button_close = False
    run(core, clock, 0.1)
    core.submit(CountAttempt(who="ui"))
    run(core, clock, 0.1)
    assert core.snapshot().attempts == 2
    core.submit(MarkOutcome(success=False, who="ui", reason="ball fell"))
    run(core, clock, 0.1)
    s = core.snapshot()
    assert s.trial_state == "failed" and s.failure_reason == "ball fell"
    core.submit(StartTrial(who="ui"))
    core.submit(StopTrial(who="ui"))
    run(core, clock, 0.01)
    s = core.snapshot()
    assert s.trial_number == 2 and s.trial_state == "stopped" and s.attempts == 0
    core.submit(ResetTrial(who="ui"))
    run(core, clock, 0.01)
    assert core.snapshot().trial_state == "idle" and assist.resets >= 1


def test_trial_monitor_closes_trial():
    clock, dev, assist, core = make()

    class Monitor:
        def __init__(self):
            self.verdict = None

        def update(self, t_s):
            return self.verdict

        def reset(self, t_s):  # a new trial is judged afresh
            self.verdict = None

    mon = Monitor()
    dev.sim.trial_monitor = mon
    core = Core(dev, assist=assist, gaze_pipeline=FakeGazePipeline())
    core.submit(StartTrial())
    run(core, clock, 0.2)
    assert core.snapshot().trial_state == "running"
    mon.verdict = (False, "obstacle disturbed")
    run(core, clock, 0.2)
    s = core.snapshot()
    assert s.trial_state == "failed" and s.failure_reason == "obstacle disturbed"


def test_bad_command_does_not_stop_the_loop_and_latches_a_fault():
    clock, dev, assist, core = make()
    core.submit("not a command")
    run(core, clock, 0.01)
    s = core.snapshot()
    assert "command str refused: unknown command type str" in s.faults
    assert s.force_device_n == (0.0, 0.0, 0.0) and s.extra["holding"]
    assert assist.steps == 10  # the loop ran on
    core.submit(Rearm(who="sup"))
    run(core, clock, 0.01)
    assert not core.snapshot().faults


def test_runtime_config_rejects_out_of_range():
    with pytest.raises(ConfigError, match="stylus_max_age_s"):
        validate_config(RuntimeConfig, {"stylus_max_age_s": 1.0})
    with pytest.raises(ConfigError, match="robot_rate_hz"):
        validate_config(RuntimeConfig, {"robot_rate_hz": 2000.0, "haptic_rate_hz": 1000.0})
    with pytest.raises(ConfigError, match="unknown key"):
        validate_config(RuntimeConfig, {"haptic_hz": 1000})
