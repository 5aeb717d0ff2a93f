"""The device process: hosts the haptic device's servo callback and the arm's command
loop, fed by the core through a :class:`~app.devices.watchdog.link.DeviceLink`.

Safety rules (each checked where the output is made, not by the core):

- force: the servo callback outputs the core's last force command only while
  ``now - t_command <= force_timeout_s``; older (a frozen, slow or dead core), NaN,
  or no command yet -> zero force. Each fresh-to-stale change counts a ``force_trip``.
- arm: a new motion command is forwarded; when the last one is older than
  ``robot_timeout_s``, or the core asked to hold, the arm is stopped (``hold()``) once,
  and stays stopped until the next new command. Each stale stop counts a
  ``robot_trip``.
- the core's end of the pipe closing (the core exited or was killed) ends the process:
  zero force, arm stopped, devices closed, then exit 0.
"""

from __future__ import annotations

import importlib
import logging
import math
import time
from dataclasses import dataclass
from typing import Any

from app.devices.base import RobotCommand, StylusSample
from app.devices.haptic.touch import clamp_force
from app.devices.watchdog.link import (
    STATUS_FAILED,
    STATUS_RUNNING,
    STATUS_STOPPED,
    DeviceLink,
)

ZERO3 = (0.0, 0.0, 0.0)
FIRST_TICK_TIMEOUT_S = 10.0  # the haptic scheduler's first servo callback after connect
log = logging.getLogger("app.devices.watchdog")


@dataclass(frozen=True)
class DeviceProcessSpec:
    """What the device process builds: ``factory`` strings are ``module:function``
    called as ``function(config, context)``; ``context`` must pickle. The haptic
    device must have a settable ``servo_tick`` (see :class:`~app.devices.haptic.
    touch.TouchHaptic`)."""

    haptic_factory: str | None = None
    haptic_config: Any = None
    robot_factory: str | None = None
    robot_config: Any = None
    context: Any = None
    force_timeout_s: float = 0.005
    robot_timeout_s: float = 0.15
    robot_loop_hz: float = 250.0

    def __post_init__(self) -> None:
        if self.haptic_factory is None and self.robot_factory is None:
            raise ValueError("a device process needs a haptic device, an arm or both")
        if not (0.0 < self.force_timeout_s <= 0.1):
            raise ValueError(f"force_timeout_s {self.force_timeout_s}: expected (0, 0.1] s")
        if not (0.0 < self.robot_timeout_s <= 5.0):
            raise ValueError(f"robot_timeout_s {self.robot_timeout_s}: expected (0, 5] s")


def resolve_factory(path: str):
    module, _, name = path.partition(":")
    if not module or not name:
        raise ValueError(f"factory {path!r}: expected 'module.path:function'")
    return getattr(importlib.import_module(module), name)


class ForceGate:
    """The servo tick: publish the stylus sample, return the core's force if fresh."""

    def __init__(self, link: DeviceLink, timeout_s: float, force_limit_n: float) -> None:
        self._link = link
        self._timeout_s = timeout_s
        self._limit_n = force_limit_n
        self._stale = True
        self.trips = 0
        self.ticks = 0

    def __call__(self, s: StylusSample) -> tuple[float, float, float]:
        cmd = self._link.force.read()
        now = time.monotonic()
        f = (cmd["fx"], cmd["fy"], cmd["fz"])
        fresh = now - cmd["t_s"] <= self._timeout_s and all(math.isfinite(v) for v in f)
        if not fresh:
            if not self._stale:
                self.trips += 1
            f = ZERO3
        else:
            f = clamp_force(f, self._limit_n)  # the device clamps too; report what it outputs
        self._stale = not fresh
        self.ticks += 1
        p, v = s.pos_device_m, s.vel_device_m_s
        self._link.stylus.write(
            t_s=s.t_s, px=p[0], py=p[1], pz=p[2], vx=v[0], vy=v[1], vz=v[2],
            button=float(s.button_close), out_fx=f[0], out_fy=f[1], out_fz=f[2],
            ticks=float(self.ticks), force_trips=float(self.trips),
        )  # fmt: skip
        return f


class MotionGate:
    """One step of the arm loop: forward new commands, stop on stale or hold."""

    def __init__(self, link: DeviceLink, robot: Any, timeout_s: float) -> None:
        self._link, self._robot, self._timeout_s = link, robot, timeout_s
        self._count = 0.0
        self._holds = 0.0
        self.holding = True  # no command yet
        self.trips = 0

    def step(self) -> None:
        cmd = self._link.motion.read()
        now = time.monotonic()
        robot = self._robot
        if cmd["holds"] != self._holds:
            self._holds = cmd["holds"]
            robot.hold()
            self.holding = True
        fresh = now - cmd["t_s"] <= self._timeout_s
        if cmd["count"] != self._count and fresh:
            self._count = cmd["count"]
            pos = (cmd["x"], cmd["y"], cmd["z"])
            if all(math.isfinite(v) for v in pos):
                robot.command(
                    RobotCommand(tool_pos_world_m=pos, gripper_closed=cmd["gripper"] > 0.5)
                )
                self.holding = False
        elif not fresh and not self.holding:
            robot.hold()
            self.holding = True
            self.trips += 1
        st = robot.read_state()
        p = st.tool_pos_world_m
        self._link.robot.write(
            t_s=st.t_s, x=p[0], y=p[1], z=p[2], gripper=float(st.gripper_closed),
            holding=float(self.holding or st.holding), robot_trips=float(self.trips),
            status=STATUS_RUNNING,
        )  # fmt: skip


def device_process_main(spec: DeviceProcessSpec, link_name: str, conn) -> None:
    """Entry point of the device process (multiprocessing, spawn context)."""
    link = DeviceLink.attach(link_name)
    haptic = robot = None
    try:
        if spec.haptic_factory is not None:
            haptic = resolve_factory(spec.haptic_factory)(spec.haptic_config, spec.context)
            gate = ForceGate(link, spec.force_timeout_s, haptic.force_limit_n)
            haptic.servo_tick = gate
            haptic.connect()
            _wait_first_tick(gate)
        motion = None
        if spec.robot_factory is not None:
            robot = resolve_factory(spec.robot_factory)(spec.robot_config, spec.context)
            robot.connect()
            robot.hold()
            motion = MotionGate(link, robot, spec.robot_timeout_s)
            motion.step()
        else:
            link.robot.write(status=STATUS_RUNNING)
    except Exception as exc:
        link.robot.write(status=STATUS_FAILED)
        _shutdown(haptic, robot)
        conn.send(("failed", f"{type(exc).__name__}: {exc}"))
        link.close()
        return
    conn.send(("ready", None))
    period = 1.0 / spec.robot_loop_hz
    nxt = time.monotonic()
    try:
        while True:
            if conn.poll():
                try:
                    msg = conn.recv()
                except (EOFError, OSError):
                    break  # the core is gone
                if msg == "stop":
                    break
            if motion is not None:
                motion.step()
            nxt += period
            delay = nxt - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            else:
                nxt = time.monotonic()
    finally:
        _shutdown(haptic, robot)
        link.robot.write(status=STATUS_STOPPED)
        link.close()


def _wait_first_tick(gate: ForceGate) -> None:
    """Ready means readable: connect() only starts the scheduler, whose thread may not
    have run yet, and the core reads the stylus as soon as it is told ready (a read
    before the first tick is refused: no sample yet)."""
    deadline = time.monotonic() + FIRST_TICK_TIMEOUT_S
    while gate.ticks == 0:
        if time.monotonic() > deadline:
            raise TimeoutError(
                f"the haptic device gave no servo tick within {FIRST_TICK_TIMEOUT_S} s of connect"
            )
        time.sleep(0.001)


def _shutdown(haptic: Any, robot: Any) -> None:
    """Zero force (the device's close writes it), stop the arm, close both."""
    if haptic is not None:
        haptic.servo_tick = lambda _s: ZERO3
        try:
            haptic.close()
        except Exception:  # the arm must still be stopped
            log.exception("device process: closing the haptic device failed")
    if robot is not None:
        try:
            robot.hold()
        finally:
            robot.close()
