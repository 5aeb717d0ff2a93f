"""The core's side of the device process: :func:`start_device_process` and the
``HapticDevice`` / ``RobotArm`` objects the runtime drives (writes go to shared memory
with the core's ``time.monotonic()``; reads come from it)."""

from __future__ import annotations

import contextlib
import math
import multiprocessing as mp
import time
from collections.abc import Callable
from typing import Any

from app.devices.base import DeviceDisconnected, DeviceError, RobotCommand, RobotState, StylusSample
from app.devices.reads import check_age, host_to_clock, poll_fresh
from app.devices.watchdog.link import STATUS_RUNNING, DeviceLink
from app.devices.watchdog.process import DeviceProcessSpec, device_process_main


class DeviceProcess:
    """A running device process; ``haptic`` / ``robot`` are None where the spec has none.
    ``close()`` is bounded and idempotent: it asks the process to stop (zero force, arm
    stopped, devices closed), waits, kills it if it does not go, frees the link."""

    def __init__(
        self,
        spec: DeviceProcessSpec,
        *,
        start_timeout_s: float = 30.0,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        ctx = mp.get_context("spawn")
        self.spec = spec
        self.clock = clock  # the runtime's: readings are mapped onto it
        self.to_clock = host_to_clock(clock)
        self.link = DeviceLink.create()
        self._conn, child = ctx.Pipe(duplex=True)
        self._proc = ctx.Process(
            target=device_process_main,
            args=(spec, self.link.name, child),
            name="gazeguide-devices",
            daemon=True,
        )
        self._proc.start()
        child.close()  # only the device process holds that end now: its EOF is our death
        self._closed = False
        if not self._conn.poll(start_timeout_s):
            self.close()
            raise DeviceError(f"device process did not start within {start_timeout_s} s")
        try:
            state, detail = self._conn.recv()
        except EOFError:
            state, detail = "failed", f"it exited (code {self._proc.exitcode})"
        if state != "ready":
            self.close()
            raise DeviceError(f"device process failed to connect the devices: {detail}")
        self.haptic = LinkedHaptic(self) if spec.haptic_factory else None
        self.robot = LinkedRobot(self) if spec.robot_factory else None
        self._open_proxies = sum(p is not None for p in (self.haptic, self.robot))

    def _proxy_closed(self) -> None:
        """The runtime closes its devices one by one: the last one stops the process."""
        self._open_proxies -= 1
        if self._open_proxies <= 0:
            self.close()

    @property
    def pid(self) -> int | None:
        return self._proc.pid

    @property
    def alive(self) -> bool:
        return not self._closed and self._proc.is_alive()

    def ok(self) -> bool:
        return self.alive and self.link.robot.get("status") == STATUS_RUNNING

    def watchdog_counts(self) -> dict[str, int]:
        """Fresh-to-stale changes seen by the device side so far, and servo ticks."""
        s, r = self.link.stylus.read(), self.link.robot.read()
        return {
            "force_trips": int(s["force_trips"]),
            "robot_trips": int(r["robot_trips"]),
            "servo_ticks": int(s["ticks"]),
        }

    def close(self, timeout_s: float = 5.0) -> int | None:
        if self._closed:
            return self._proc.exitcode
        self._closed = True
        with contextlib.suppress(BrokenPipeError, OSError):  # it may be gone already
            self._conn.send("stop")
        self._proc.join(timeout_s)
        if self._proc.is_alive():
            self._proc.kill()
            self._proc.join(timeout_s)
        self._conn.close()
        self.link.close()
        return self._proc.exitcode

    def __enter__(self) -> DeviceProcess:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class _Linked:
    def __init__(self, owner: DeviceProcess, what: str) -> None:
        self._owner = owner
        self._what = what
        self._connected = False
        self._closed = False
        self._last_fresh_t: float | None = None

    def connect(self) -> None:
        if self._closed:
            raise DeviceDisconnected(f"{self._what}: closed (its device process stopped)")
        if not self._owner.ok():
            raise DeviceDisconnected(f"{self._what}: the device process is not running")
        self._connected = True

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        self._connected = False
        self._owner._proxy_closed()

    @property
    def is_connected(self) -> bool:
        return self._connected and self._owner.ok()

    def _check(self) -> None:
        if not self._connected:
            raise DeviceDisconnected(f"{self._what} not connected")
        if not self._owner.ok():
            raise DeviceDisconnected(f"{self._what}: the device process stopped")


class LinkedHaptic(_Linked):
    """The haptic device in the device process, as a HapticDevice."""

    def __init__(self, owner: DeviceProcess) -> None:
        super().__init__(owner, "haptic device (device process)")

    def read(self) -> StylusSample:
        self._check()
        s = self._owner.link.stylus.read()
        if s["ticks"] == 0:
            raise DeviceDisconnected(f"{self._what}: no servo tick yet")
        return StylusSample(
            t_s=self._owner.to_clock(s["t_s"]),
            pos_device_m=(s["px"], s["py"], s["pz"]),
            vel_device_m_s=(s["vx"], s["vy"], s["vz"]),
            button_close=s["button"] > 0.5,
        )

    def read_fresh(self, timeout_s: float) -> StylusSample:
        s = poll_fresh(self.read, lambda x: x.t_s, self._last_fresh_t, timeout_s, self._what)
        self._last_fresh_t = s.t_s
        return s

    def read_latest(self, max_age_s: float) -> StylusSample:
        s = self.read()
        check_age(s.t_s, self._owner.clock(), max_age_s, self._what)
        return s

    def write_force(self, force_device_n) -> None:
        self._check()
        f = tuple(float(v) for v in force_device_n)
        if len(f) != 3 or not all(math.isfinite(v) for v in f):
            self._owner.link.force.write(t_s=-math.inf, fx=0.0, fy=0.0, fz=0.0)
            raise ValueError(f"force must be 3 finite numbers, got {force_device_n!r}")
        self._owner.link.force.write(t_s=time.monotonic(), fx=f[0], fy=f[1], fz=f[2])

    @property
    def force_output_n(self) -> tuple[float, float, float]:
        """What the servo callback last output (after the watchdog and the clamp)."""
        s = self._owner.link.stylus.read()
        return (s["out_fx"], s["out_fy"], s["out_fz"])


class LinkedRobot(_Linked):
    """The arm in the device process, as a RobotArm."""

    def __init__(self, owner: DeviceProcess) -> None:
        super().__init__(owner, "robot arm (device process)")
        self._count = 0
        self._holds = 0

    def command(self, cmd: RobotCommand) -> None:
        self._check()
        p = cmd.tool_pos_world_m
        if not all(math.isfinite(v) for v in p):
            self.hold()
            raise ValueError(f"robot command must be finite, got {p!r}")
        self._count += 1
        self._owner.link.motion.write(
            t_s=time.monotonic(), x=p[0], y=p[1], z=p[2],
            gripper=float(cmd.gripper_closed), count=float(self._count),
        )  # fmt: skip

    def hold(self) -> None:
        if self._owner.alive:  # the safe state is always allowed
            self._holds += 1
            self._owner.link.motion.write(holds=float(self._holds))

    def read_state(self) -> RobotState:
        self._check()
        r = self._owner.link.robot.read()
        return RobotState(
            t_s=self._owner.to_clock(r["t_s"]),
            tool_pos_world_m=(r["x"], r["y"], r["z"]),
            gripper_closed=r["gripper"] > 0.5,
            holding=r["holding"] > 0.5,
        )

    def read_fresh(self, timeout_s: float) -> RobotState:
        s = poll_fresh(self.read_state, lambda x: x.t_s, self._last_fresh_t, timeout_s, self._what)
        self._last_fresh_t = s.t_s
        return s

    def read_latest(self, max_age_s: float) -> RobotState:
        s = self.read_state()
        check_age(s.t_s, self._owner.clock(), max_age_s, self._what)
        return s


def start_device_process(spec: DeviceProcessSpec, **kw: Any) -> DeviceProcess:
    """Start the device process and wait until its devices are connected."""
    return DeviceProcess(spec, **kw)
