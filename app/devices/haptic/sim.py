"""The simulated operator's hand holding the stylus (SIMULATION): a
:class:`~app.devices.base.HapticDevice` over the running simulated world."""

from __future__ import annotations

import math
from typing import Literal, Protocol

from app.config.base import ConfigModel
from app.devices.base import StylusSample
from app.devices.connection import Connection
from app.devices.entry import require_sim_world
from app.devices.reads import SyncStylusReads

Vec3 = tuple[float, float, float]


class SimHapticConfig(ConfigModel):
    """The simulated hand (its dynamics are the simulated operator's, ``sim.operator``)."""

    type: Literal["sim"] = "sim"


class HandWorld(Protocol):
    """What the simulated stylus needs of the world."""

    t_s: float

    def stylus_state(self) -> tuple[Vec3, Vec3, bool]: ...
    def set_hand_force(self, force_device_n: Vec3) -> None: ...


class SimHaptic(SyncStylusReads, Connection):
    """Reads the hand (or a browser operator's virtual stylus), renders the force on it."""

    device_name = "simulated haptic stylus"

    def __init__(self, world: HandWorld) -> None:
        super().__init__()
        self.world = world

    def reads_now(self) -> float:
        return self.world.t_s  # lockstep: stamped on the world's time

    def read(self) -> StylusSample:
        self.check()
        x, v, button = self.world.stylus_state()
        return StylusSample(
            t_s=self.world.t_s,
            pos_device_m=(float(x[0]), float(x[1]), float(x[2])),
            vel_device_m_s=(float(v[0]), float(v[1]), float(v[2])),
            button_close=bool(button),
        )

    def write_force(self, force_device_n: Vec3) -> None:
        self.check()
        f = force_device_n
        if len(f) != 3 or not all(math.isfinite(v) for v in f):
            self.world.set_hand_force((0.0, 0.0, 0.0))
            raise ValueError(f"force must be 3 finite numbers, got {force_device_n!r}")
        self.world.set_hand_force((float(f[0]), float(f[1]), float(f[2])))


def build(cfg: SimHapticConfig, context) -> SimHaptic:
    return SimHaptic(require_sim_world("haptic", context))
