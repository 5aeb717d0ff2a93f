"""The operator page's mouse (``/operator``, a person at a browser) as the eye tracker,
for labs without one at hand or to mix a real part with the browser. The page sends
:class:`~app.runtime.api.OperatorInput`; the core hands each one to every device that
is an :class:`~app.devices.base.OperatorInputSink` (plain values: this layer knows
nothing of the runtime). Host clock.

Samples come at ``rate_hz`` from the latest mouse position (sample and hold, so the
intent model sees the regular stream it was trained on), mapped image px -> screen px
through the video pane the gaze pipeline maps back with; they are lost (NaN, invalid)
while no mouse position came for more than ``gaze_timeout_s`` or while the mouse is
outside the image. Mouse gaze is not eye gaze: the intent model trained on a tracker
does not transfer to it (say so in a study's notes).
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from typing import Any

from app.devices.base import GazeSample
from app.devices.connection import Connection
from app.devices.gaze.config import BrowserGazeConfig
from app.devices.reads import SyncGazeReads

Vec3 = tuple[float, float, float]


class BrowserGaze(SyncGazeReads, Connection):
    """:class:`~app.devices.base.GazeSource` fed by the operator page's mouse."""

    device_name = "browser gaze (mouse)"

    def __init__(self, config: BrowserGazeConfig, *, pane: Any, clock: Callable[[], float]) -> None:
        super().__init__()
        self.config = config
        self.rate_hz = float(config.rate_hz)
        self.screen_width_px = config.screen_width_px
        self.screen_height_px = config.screen_height_px
        self._pane = pane  # image px -> screen px (app.gaze.geometry.VideoPane)
        self._clock = clock
        self._lock = threading.Lock()
        self._mouse_screen_px: tuple[float, float] | None = None
        self._mouse_t_s = -math.inf
        self._next_t_s: float | None = None

    def take_operator_input(
        self,
        gaze_px: tuple[float, float] | None,
        stylus_delta_device_m: Vec3 | None,
        close: bool | None,
    ) -> None:
        if gaze_px is None:
            return
        u, v = float(gaze_px[0]), float(gaze_px[1])
        if not (math.isfinite(u) and math.isfinite(v)):
            raise ValueError(f"gaze must be finite image px, got ({u!r}, {v!r})")
        screen = self._pane.image_to_screen(u, v)  # None: outside the image
        with self._lock:
            self._mouse_screen_px = screen
            self._mouse_t_s = self._clock()

    def reads_now(self) -> float:
        return self._clock()

    def read_new(self) -> list[GazeSample]:
        self.check()
        now = self._clock()
        period = 1.0 / self.rate_hz
        with self._lock:
            if self._next_t_s is None:
                self._next_t_s = now
            # a reader that paused longer than max_samples_per_read periods skips ahead
            earliest = now - (self.config.max_samples_per_read - 1) * period
            t = max(self._next_t_s, earliest)
            out = []
            while t <= now:
                xy = self._mouse_screen_px
                if xy is not None and t - self._mouse_t_s <= self.config.gaze_timeout_s:
                    out.append(GazeSample(t, xy[0], xy[1], True, True))
                else:
                    out.append(GazeSample(t, math.nan, math.nan, False, False))
                t += period
            self._next_t_s = t
        return self.remember(out)

    def close(self) -> None:
        super().close()
        with self._lock:
            self._next_t_s = None


def build(config: BrowserGazeConfig, context: Any = None) -> BrowserGaze:
    pane = getattr(context, "gaze_pane", None)
    if pane is None:
        raise ValueError("browser gaze needs the gaze pipeline's video pane (gaze.video_pane)")
    return BrowserGaze(config, pane=pane, clock=getattr(context, "clock", time.monotonic))
