"""The operator page's keyboard / drag / gamepad steps (``/operator``, a person at a
browser) as the stylus, position only, for labs without a stylus at hand or to drive a
real arm from a browser. The page sends :class:`~app.runtime.api.OperatorInput`; the
core hands each one to every :class:`~app.devices.base.OperatorInputSink`. Host clock.

The stylus is where the summed displacements put it (device m; one input moves it at
most ``max_step_m``), inside ``half_extent_m``; its velocity a low-pass of that motion.
A browser cannot render a force: ``force_feedback = False``; the written force is kept
for display (the console shows the aids; the hand does not feel them).
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from typing import Any

from app.devices.base import StylusSample
from app.devices.connection import Connection
from app.devices.haptic.config import BrowserStylusConfig
from app.devices.reads import SyncStylusReads

Vec3 = tuple[float, float, float]


class BrowserStylus(SyncStylusReads, Connection):
    """:class:`~app.devices.base.HapticDevice` fed by the operator page (no force)."""

    device_name = "browser stylus (keyboard / drag / gamepad)"
    force_feedback = False

    def __init__(self, config: BrowserStylusConfig, *, clock: Callable[[], float]) -> None:
        super().__init__()
        self.config = config
        self._clock = clock
        self._lock = threading.Lock()
        self._pos = [0.0, 0.0, 0.0]
        self._prev = [0.0, 0.0, 0.0]
        self._vel = [0.0, 0.0, 0.0]
        self._button = False
        self._t_s = clock()
        self.presses = 0
        self.last_force_device_n: Vec3 = (0.0, 0.0, 0.0)  # shown, never felt

    def take_operator_input(
        self,
        gaze_px: tuple[float, float] | None,
        stylus_delta_device_m: Vec3 | None,
        close: bool | None,
    ) -> None:
        with self._lock:
            if stylus_delta_device_m is not None:
                d = tuple(float(x) for x in stylus_delta_device_m)
                if len(d) != 3 or not all(math.isfinite(x) for x in d):
                    raise ValueError(f"stylus delta must be 3 finite numbers (m), got {d!r}")
                lim = self.config.max_step_m
                he = self.config.half_extent_m
                for i in range(3):
                    step = min(max(d[i], -lim), lim)
                    self._pos[i] = min(max(self._pos[i] + step, -he[i]), he[i])
            if close is not None:
                closed = bool(close)
                if closed and not self._button:
                    self.presses += 1
                self._button = closed

    def reads_now(self) -> float:
        return self._clock()

    def read(self) -> StylusSample:
        self.check()
        now = self._clock()
        with self._lock:
            dt = now - self._t_s
            if dt > 0.0:
                a = dt / (self.config.velocity_tau_s + dt)
                for i in range(3):
                    self._vel[i] += a * ((self._pos[i] - self._prev[i]) / dt - self._vel[i])
                    self._prev[i] = self._pos[i]
                self._t_s = now
            p, v = self._pos, self._vel
            return StylusSample(
                t_s=now,
                pos_device_m=(p[0], p[1], p[2]),
                vel_device_m_s=(v[0], v[1], v[2]),
                button_close=self._button,
            )

    def write_force(self, force_device_n: Vec3) -> None:
        self.check()
        self.last_force_device_n = tuple(float(f) for f in force_device_n)


def build(config: BrowserStylusConfig, context: Any = None) -> BrowserStylus:
    return BrowserStylus(config, clock=getattr(context, "clock", time.monotonic))
