"""The device-side force watchdog, with the fake Touch and the fake Kortex arm: fresh
commands pass (clamped), stale ones give zero force and stop the arm, and the device
process exits cleanly when the core is killed (kill -9); a frozen core (SIGSTOP) gets
zero force and a stopped arm, and resumes after SIGCONT."""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from waiting import wait_for

from app.devices.base import DeviceDisconnected, RobotCommand
from app.devices.haptic.config import TouchHapticConfig
from app.devices.robot.config import KortexRobotConfig
from app.devices.sdk_fakes.eventlog import read_events
from app.devices.sdk_fakes.factories import FakeSdkOptions
from app.devices.watchdog.process import DeviceProcessSpec
from app.devices.watchdog.proxies import DeviceError, start_device_process

CORE_SCRIPT = Path(__file__).parent / "device_helpers" / "watchdog_core.py"
HANG_GUARD_S = 30.0  # bounded waits: a broken watchdog fails, it never hangs the suite


def _spec(log_path=None, **kw) -> DeviceProcessSpec:
    return DeviceProcessSpec(
        haptic_factory="app.devices.sdk_fakes.factories:touch_on_fake_sdk",
        haptic_config=TouchHapticConfig(),
        robot_factory="app.devices.sdk_fakes.factories:kortex_on_fake_sdk",
        robot_config=KortexRobotConfig(),
        context=FakeSdkOptions(log_path=log_path, force_limit_n=2.0),
        **kw,
    )


def test_fresh_commands_pass_clamped_stale_ones_zero_and_stop(tmp_path):
    log = tmp_path / "dev.log"
    # 50 ms: the test's own writes may be paused by a loaded machine; staleness is the
    # same rule at any timeout (the 5 ms default is used by the core-process tests)
    with start_device_process(_spec(str(log), force_timeout_s=0.05)) as dp:
        h, r = dp.haptic, dp.robot
        h.connect()
        r.connect()
        s = h.read_fresh(5.0)
        assert s.pos_device_m == pytest.approx((0.010, 0.020, 0.030))  # mm -> m

        def output_after_writing(f):
            h.write_force(f)
            return h.force_output_n

        wait_for(lambda: output_after_writing((0.5, 0.0, 0.0)) == (0.5, 0.0, 0.0), "0.5 N out")
        # beyond the 2 N limit: clamped to it
        wait_for(lambda: output_after_writing((0.0, 30.0, 0.0)) == (0.0, 2.0, 0.0), "clamped")
        # no command for a while: the servo callback outputs zero on its own, and counts
        # the fresh-to-stale change
        wait_for(lambda: h.force_output_n == (0.0, 0.0, 0.0), "zero force when stale")
        assert dp.watchdog_counts()["force_trips"] >= 1
        with pytest.raises(ValueError):
            h.write_force((math.nan, 0.0, 0.0))
        assert h.force_output_n == (0.0, 0.0, 0.0)

        # A command is taken only while it is fresh (robot_timeout_s, 0.15 s), and the arm
        # stops again once it goes stale: on a loaded machine this test, or the device
        # loop, can be paused past that between the write and a read. So command until a
        # state record shows the arm moving, and take that record's trip count: the
        # holding flag and the count come from one consistent copy of the link.
        def moving_record():
            r.command(RobotCommand(tool_pos_world_m=(0.5, 0.0, 0.3), gripper_closed=True))
            rec = dp.link.robot.read()
            return rec if rec["holding"] < 0.5 else None

        trips_while_moving = wait_for(moving_record, "the arm to take a command")["robot_trips"]
        # no further command: the arm is stopped after robot_timeout_s, once
        wait_for(lambda: r.read_state().holding, "the arm stopped when stale")
        assert dp.watchdog_counts()["robot_trips"] == trips_while_moving + 1
        pid = dp.pid
    assert not dp.alive
    ev = read_events(log)
    names = [e[1] for e in ev]
    assert "gripper" in names and "twist" in names and "stop" in names
    # the shutdown order: zero force and the Touch closed, then the arm stopped and let go
    assert names[-1] == "disconnect"
    assert names.index("close") < len(names) - 1 - names[::-1].index("stop")
    assert names[-2] == "session_close"
    assert pid is not None


def test_ready_only_once_the_stylus_can_be_read():
    # the Touch scheduler's first servo callback comes late (its thread starts when the
    # OS gets round to it; on a loaded machine, after the process said ready): the core
    # reads the stylus as soon as it is told ready, and must get a sample
    spec = DeviceProcessSpec(
        haptic_factory="app.devices.sdk_fakes.factories:touch_on_fake_sdk",
        haptic_config=TouchHapticConfig(),
        context=FakeSdkOptions(first_tick_delay_s=0.5),
    )
    with start_device_process(spec) as dp:
        dp.haptic.connect()
        assert dp.haptic.read().pos_device_m == pytest.approx((0.010, 0.020, 0.030))


def test_failed_init_says_what_to_check(tmp_path):
    spec = DeviceProcessSpec(
        haptic_factory="app.devices.sdk_fakes.factories:touch_on_fake_sdk",
        haptic_config=TouchHapticConfig(),
        context=FakeSdkOptions(fail_init=True),
    )
    with pytest.raises(DeviceError, match="failed to initialize.*dialout"):
        start_device_process(spec)


def test_closing_both_proxies_stops_the_process(tmp_path):
    dp = start_device_process(_spec())
    dp.haptic.connect()
    dp.robot.connect()
    dp.haptic.close()
    assert dp.alive  # the arm is still in use
    dp.robot.close()
    assert not dp.alive  # the runtime closed its last device: the process is gone
    dp.close()  # idempotent
    with pytest.raises(DeviceDisconnected):
        dp.haptic.read()
    with pytest.raises(DeviceDisconnected):
        dp.haptic.connect()


# ---- the core killed or frozen (a real separate core process) ----------------------


def _is_running(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (FileNotFoundError, ProcessLookupError, IndexError):
        return False
    return state not in ("Z", "X")


def _start_core(log: Path):
    env = dict(os.environ)
    err_path = log.with_suffix(".stderr")
    with err_path.open("w") as err:  # the child keeps its own copy of the descriptor
        proc = subprocess.Popen(
            [sys.executable, str(CORE_SCRIPT), str(log)],
            stdout=subprocess.PIPE,
            stderr=err,
            text=True,
            env=env,
        )
    line = proc.stdout.readline()
    # a core that died at start says why (its stderr), instead of an empty line
    assert line.startswith("device_pid "), f"{line!r}; stderr: {err_path.read_text()[-2000:]}"
    dev_pid = int(line.split()[1])
    wait_for(lambda: log.exists() and _forces_after(log, 0.0, nonzero=True), "force output")
    return proc, dev_pid


def _forces_after(log: Path, t: float, *, nonzero: bool):
    out = []
    for ts, name, vals in read_events(log):
        if name == "force" and ts > t:
            mag = sum(abs(float(v)) for v in vals)
            if (mag > 0.0) == nonzero:
                out.append(ts)
    return out


def _events_after(log: Path, name: str, t: float):
    return [ts for ts, n, _ in read_events(log) if n == name and ts > t]


def _force_now(log: Path) -> float:
    """|force| the fake Touch outputs now (it logs every change of its output)."""
    forces = [vals for _, n, vals in read_events(log) if n == "force"]
    return sum(abs(float(v)) for v in forces[-1]) if forces else 0.0


def _arm_stopped(log: Path) -> bool:
    """The arm's last motion call was Stop (the fake logs each call)."""
    calls = [n for _, n, _ in read_events(log) if n in ("twist", "stop", "reach")]
    return bool(calls) and calls[-1] == "stop"


def test_core_killed_device_process_zeroes_force_stops_arm_and_exits(tmp_path):
    log = tmp_path / "dev.log"
    core, dev_pid = _start_core(log)
    try:
        wait_for(lambda: _events_after(log, "twist", 0.0), "robot commands")
        t_kill = time.monotonic()
        core.send_signal(signal.SIGKILL)
        core.wait(HANG_GUARD_S)
        wait_for(lambda: not _is_running(dev_pid), "the device process to exit")
    finally:
        if core.poll() is None:
            core.kill()
        if _is_running(dev_pid):
            os.kill(dev_pid, signal.SIGKILL)
    assert _forces_after(log, 0.0, nonzero=True)  # it was pushing before
    assert _force_now(log) == 0.0  # and outputs zero now
    assert not _forces_after(log, _forces_after(log, 0.0, nonzero=False)[-1], nonzero=True)
    assert _events_after(log, "stop", t_kill) and _arm_stopped(log)  # arm stopped
    # the clean shutdown path ran after the kill: Touch closed, the arm's session closed
    assert _events_after(log, "close", t_kill) and _events_after(log, "session_close", t_kill)


def test_core_frozen_gets_zero_force_and_stopped_arm_then_resumes(tmp_path):
    log = tmp_path / "dev.log"
    core, dev_pid = _start_core(log)
    try:
        wait_for(lambda: _events_after(log, "twist", 0.0), "robot commands")
        core.send_signal(signal.SIGSTOP)
        wait_for(lambda: _force_now(log) == 0.0, "zero force while frozen")
        wait_for(lambda: _arm_stopped(log), "arm stopped while frozen")
        time.sleep(0.2)  # frozen for longer than both timeouts: still zero, still stopped
        assert _force_now(log) == 0.0 and _arm_stopped(log)
        assert _is_running(dev_pid)  # the device process stays up for a frozen core
        t_cont = time.monotonic()
        core.send_signal(signal.SIGCONT)
        wait_for(lambda: _forces_after(log, t_cont, nonzero=True), "force after SIGCONT")
        core.send_signal(signal.SIGKILL)
        core.wait(HANG_GUARD_S)
        wait_for(lambda: not _is_running(dev_pid), "the device process to exit")
    finally:
        if core.poll() is None:
            core.send_signal(signal.SIGCONT)
            core.kill()
        if _is_running(dev_pid):
            os.kill(dev_pid, signal.SIGKILL)
    assert read_events(log)[-1][1] in ("disconnect", "session_close", "close", "stop")
