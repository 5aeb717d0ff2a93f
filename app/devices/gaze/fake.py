"""A scriptable fake eye tracker (no eye model), for tests and runtime development:
tests queue samples with ``feed(...)`` or set ``fixate_px`` for a steady gaze."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Literal

from pydantic import Field

from app.config.base import ConfigModel
from app.devices.base import GazeSample
from app.devices.connection import Connection
from app.devices.reads import SyncGazeReads


class FakeGazeConfig(ConfigModel):
    """``fixate_px``: a steady gaze on this screen point from the start (None: none)."""

    type: Literal["fake"] = "fake"
    rate_hz: float = Field(60.0, ge=1.0, le=2000.0)
    fixate_px: tuple[float, float] | None = None


class FakeGaze(SyncGazeReads, Connection):
    """A tracker whose samples are queued by the test (``feed``) or produced by
    ``fixate_px`` (a steady gaze on a screen point at ``rate_hz``)."""

    device_name = "fake eye tracker"

    def __init__(self, clock: Callable[[], float], *, rate_hz: float = 60.0) -> None:
        super().__init__()
        self.clock = clock
        self.rate_hz = rate_hz
        self.screen_width_px = 640
        self.screen_height_px = 480
        self._queue: list[GazeSample] = []
        self.fixate_px: tuple[float, float] | None = None  # auto-generate while set
        self.fixate_until_s: float | None = None  # after this the auto samples are lost
        self._next_auto_t_s: float | None = None
        self.fail: BaseException | None = None

    def feed(self, *samples: GazeSample) -> None:
        self._queue.extend(samples)

    def reads_now(self) -> float:
        return self.clock()

    def read_new(self) -> list[GazeSample]:
        if self.fail is not None:
            raise self.fail
        now = self.clock()
        if self.fixate_px is not None:
            if self._next_auto_t_s is None:
                self._next_auto_t_s = now
            while self._next_auto_t_s <= now:
                x, y = self.fixate_px
                t = self._next_auto_t_s
                if self.fixate_until_s is not None and t > self.fixate_until_s:
                    self._queue.append(GazeSample(t, math.nan, math.nan, False, False))
                else:
                    self._queue.append(GazeSample(t_s=t, x_px=x, y_px=y))
                self._next_auto_t_s += 1.0 / self.rate_hz
        else:
            self._next_auto_t_s = None
        out, self._queue = self._queue, []
        return self.remember(out)


def build(cfg: FakeGazeConfig, context) -> FakeGaze:
    g = FakeGaze(context.clock, rate_hz=cfg.rate_hz)
    g.fixate_px = cfg.fixate_px
    return g
