"""The four devices of :mod:`app.devices.base` over one :class:`~app.sim.world.SimWorld`
(simulation): the simulated hand on the stylus, the simulated eye tracker, the simulated
arm, and the world's camera; :func:`make_sim_devices` hands them out as a
:class:`~app.devices.base.DeviceSet` (``simulated=True``).
"""

from __future__ import annotations

import math
from collections.abc import Callable

from app.devices.base import (
    DeviceDisconnected,
    DeviceSet,
    GazeSample,
    RobotCommand,
    RobotState,
    StylusSample,
)
from app.sim.config import SimConfig
from app.sim.world import SimWorld, Vec3


class _Device:
    def __init__(self, world: SimWorld, name: str) -> None:
        self.world = world
        self._name = name
        self._connected = False

    def connect(self) -> None:
        self._connected = True

    def close(self) -> None:
        self._connected = False

    @property
    def is_connected(self) -> bool:
        return self._connected

    def _check(self) -> None:
        if not self._connected:
            raise DeviceDisconnected(f"simulated {self._name} is not connected")


class SimHaptic(_Device):
    """The simulated operator's hand holding the stylus (:class:`HapticDevice`)."""

    def __init__(self, world: SimWorld) -> None:
        super().__init__(world, "haptic stylus")

    def read(self) -> StylusSample:
        self._check()
        w = self.world
        src = w.person if w.person is not None and w.person.active else None
        if src is not None:
            x, v, button = src.stylus_device_m, src.vel_device_m_s, src.button
        else:
            op = w.operator
            x, v, button = op.x, op.v, op.button
        return StylusSample(
            t_s=w.t_s,
            pos_device_m=(float(x[0]), float(x[1]), float(x[2])),
            vel_device_m_s=(float(v[0]), float(v[1]), float(v[2])),
            button_close=bool(button),
        )

    def write_force(self, force_device_n) -> None:
        self._check()
        f = force_device_n
        if len(f) != 3 or not all(math.isfinite(v) for v in f):
            self.world.set_stylus_force((0.0, 0.0, 0.0))
            raise ValueError(f"force must be 3 finite numbers, got {force_device_n!r}")
        self.world.set_stylus_force((float(f[0]), float(f[1]), float(f[2])))


class SimGaze(_Device):
    """The simulated eye tracker (:class:`GazeSource`), operator-screen px."""

    def __init__(self, world: SimWorld) -> None:
        super().__init__(world, "eye tracker")
        s = world.cfg.screen
        self.rate_hz = float(world.cfg.eye.rate_hz)
        self.screen_width_px = int(s.width_px)
        self.screen_height_px = int(s.height_px)

    def read_new(self) -> list[GazeSample]:
        """The simulated eye's samples, or the person's mouse samples (both drained: at
        a switch of operator the older ones come first)."""
        self._check()
        w = self.world
        out = w.eye.drain()
        if w.person is not None and w.person.samples:
            out.extend(w.person.drain())
        return out


class SimRobot(_Device):
    """The simulated arm (:class:`RobotArm`)."""

    def __init__(self, world: SimWorld) -> None:
        super().__init__(world, "robot arm")

    def command(self, cmd: RobotCommand) -> None:
        self._check()
        self.world.command_robot(cmd)

    def hold(self) -> None:
        self.world.hold_robot()  # always allowed, even disconnected: it is the safe state

    def read_state(self) -> RobotState:
        self._check()
        w = self.world
        return RobotState(
            t_s=w.t_s,
            tool_pos_world_m=w.tool_world_m(),
            gripper_closed=w.gripper_closed_cmd,
            holding=w.holding,
        )


class CurrentMonitor:
    """The world's current :class:`TrialMonitor`: ``SimWorld.reset`` builds a new one
    for the new model, and whoever holds this (the runtime core) follows it."""

    def __init__(self, world: SimWorld) -> None:
        self._world = world

    def update(self, t_s: float | None = None):
        return self._world.monitor.update(t_s)

    def reset(self, t_s: float) -> None:
        self._world.monitor.reset(t_s)

    def __getattr__(self, name: str):
        return getattr(self._world.monitor, name)


def make_sim_devices(
    task: str,
    seed: int,
    config: SimConfig | None = None,
    *,
    device_to_world: Callable[[Vec3], Vec3] | None = None,
    connect: bool = True,
) -> DeviceSet:
    """The simulated device set of one trial world: ``simulated=True``,
    ``extras["world"]`` the :class:`SimWorld`, ``extras["trial_monitor"]`` its current
    :class:`TrialMonitor` (:class:`CurrentMonitor`: the same object across resets),
    ``extras["operator_input"]`` its :class:`~app.sim.person.PersonOperator`."""
    world = SimWorld(task, seed=seed, config=config, device_to_world=device_to_world)
    devices = DeviceSet(
        haptic=SimHaptic(world),
        gaze=SimGaze(world),
        camera=world.camera,
        robot=SimRobot(world),
        simulated=True,
        extras={
            "world": world,
            "trial_monitor": CurrentMonitor(world),
            "operator_input": world.person,
        },
    )
    if connect:
        for dev in devices.all():
            dev.connect()
    return devices


__all__ = [
    "SimHaptic",
    "SimGaze",
    "SimRobot",
    "CurrentMonitor",
    "make_sim_devices",
]
