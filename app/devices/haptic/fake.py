"""A scriptable fake stylus (no physics), for tests and runtime development: tests set
``pos_device_m``, ``button_close``, ``stale_by_s``, ``fail`` and read ``forces``."""

from __future__ import annotations

from collections.abc import Callable
from typing import Literal

from app.config.base import ConfigModel
from app.devices.base import StylusSample
from app.devices.connection import Connection
from app.devices.reads import SyncStylusReads

Vec3 = tuple[float, float, float]
ZERO3: Vec3 = (0.0, 0.0, 0.0)


class FakeHapticConfig(ConfigModel):
    type: Literal["fake"] = "fake"


class FakeHaptic(SyncStylusReads, Connection):
    """A stylus at ``pos_device_m``; records every force written."""

    device_name = "fake haptic"

    def __init__(self, clock: Callable[[], float]) -> None:
        super().__init__()
        self.clock = clock
        self.pos_device_m: Vec3 = ZERO3
        self.button_close = False
        self.stale_by_s = 0.0  # sample timestamps lag the clock by this much
        self.fail: BaseException | None = None  # raised by read() when set
        self.forces: list[Vec3] = []
        self.max_forces_kept = 10_000

    def reads_now(self) -> float:
        return self.clock()

    def read(self) -> StylusSample:
        if self.fail is not None:
            raise self.fail
        self.check()
        return StylusSample(
            t_s=self.clock() - self.stale_by_s,
            pos_device_m=self.pos_device_m,
            vel_device_m_s=ZERO3,
            button_close=self.button_close,
        )

    def write_force(self, force_device_n: Vec3) -> None:
        if len(self.forces) >= self.max_forces_kept:
            del self.forces[: self.max_forces_kept // 2]
        self.forces.append(tuple(force_device_n))

    @property
    def last_force(self) -> Vec3 | None:
        return self.forces[-1] if self.forces else None


def build(cfg: FakeHapticConfig, context) -> FakeHaptic:
    return FakeHaptic(context.clock)
