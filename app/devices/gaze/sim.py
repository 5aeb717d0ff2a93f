"""The simulated eye tracker (SIMULATION): a :class:`~app.devices.base.GazeSource` over
the running simulated world (the simulated eye, or a browser operator's mouse)."""

from __future__ import annotations

from typing import Literal, Protocol

from app.config.base import ConfigModel
from app.devices.base import GazeSample
from app.devices.connection import Connection
from app.devices.entry import require_sim_world
from app.devices.reads import SyncGazeReads


class SimGazeConfig(ConfigModel):
    """The simulated tracker (its rate and noise are the simulated eye's, ``sim.eye``)."""

    type: Literal["sim"] = "sim"


class EyeWorld(Protocol):
    """What the simulated tracker needs of the world."""

    def gaze_rate_hz(self) -> float: ...
    def screen_size_px(self) -> tuple[int, int]: ...
    def drain_gaze_samples(self) -> list[GazeSample]: ...


class SimGaze(SyncGazeReads, Connection):
    """Samples on the operator's screen (px) at the simulated eye's rate."""

    device_name = "simulated eye tracker"

    def __init__(self, world: EyeWorld) -> None:
        super().__init__()
        self.world = world
        self.rate_hz = float(world.gaze_rate_hz())
        self.screen_width_px, self.screen_height_px = world.screen_size_px()

    def reads_now(self) -> float:
        return self.world.t_s  # lockstep: stamped on the world's time

    def read_new(self) -> list[GazeSample]:
        self.check()
        return self.remember(self.world.drain_gaze_samples())


def build(cfg: SimGazeConfig, context) -> SimGaze:
    return SimGaze(require_sim_world("gaze", context))
