"""Pupil Labs Neon / Invisible through the Realtime API
(``pip install gazeguide[pupil]``: ``pupil-labs-realtime-api``).

The simple (blocking) client: a thread calls ``receive_gaze_datum`` and queues each
datum. Gaze comes in scene-camera px; ``scene_to_screen`` (a homography) maps it onto
the operator's screen. ``worn == False`` counts as lost. The companion device's clock
(``timestamp_unix_seconds``) is mapped onto ``time.monotonic()`` with the API's own
clock-offset estimate (``estimate_time_offset``) and one offset between this host's
wall clock and its monotonic clock.
"""

from __future__ import annotations

import importlib
import math
import threading
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from app.devices.base import DeviceDisconnected, DeviceUnavailable, GazeSample
from app.devices.gaze.config import PupilGazeConfig
from app.devices.gaze.queue import GazeQueue, QueuedGazeSource
from app.devices.reads import host_to_clock

SDK_MODULE = "pupil_labs.realtime_api"  # the SDK `gazeguide devices list` checks


def import_pupil() -> Any:
    try:
        return importlib.import_module("pupil_labs.realtime_api.simple")
    except ImportError as exc:
        raise DeviceUnavailable(
            f"Pupil Labs gaze needs the Realtime API: pip install 'gazeguide[pupil]' ({exc})"
        ) from exc


class PupilGaze(QueuedGazeSource):
    """:class:`~app.devices.base.GazeSource` over the Pupil Labs Realtime API."""

    def __init__(
        self,
        config: PupilGazeConfig,
        *,
        sdk: Any = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.config = config
        self._to_clock = host_to_clock(clock)
        self.rate_hz = float(config.rate_hz)
        self.screen_width_px = config.screen_width_px
        self.screen_height_px = config.screen_height_px
        self._sdk = sdk
        self._device: Any = None
        self._q = GazeQueue("Pupil Labs gaze", clock)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        if config.scene_to_screen is not None:
            self._H = np.asarray(config.scene_to_screen, dtype=float)
        else:
            self._H = np.diag(
                [
                    config.screen_width_px / config.scene_width_px,
                    config.screen_height_px / config.scene_height_px,
                    1.0,
                ]
            )
        self._offset_s = 0.0

    def connect(self) -> None:
        if self._device is not None:
            return
        api = self._sdk or import_pupil()
        self._sdk = api
        cfg = self.config
        if cfg.address:
            device = api.Device(cfg.address, cfg.port)
        else:
            device = api.discover_one_device(max_search_duration_seconds=cfg.discover_timeout_s)
            if device is None:
                raise DeviceDisconnected(
                    f"no Pupil Labs companion device found in {cfg.discover_timeout_s} s: is "
                    "the Companion app open, on the same network (mDNS allowed), with "
                    "streaming enabled? Or give address: <phone ip>"
                )
        est = device.estimate_time_offset()
        companion_minus_host_s = 0.0 if est is None else est.time_offset_ms.mean * 1e-3
        # device unix time -> host unix time -> host monotonic time
        self._offset_s = -companion_minus_host_s + (time.monotonic() - time.time())
        self._device = device
        self._q.set_open(True)
        self._stop.clear()
        self._thread = threading.Thread(target=self._pull, name="pupil-gaze", daemon=True)
        self._thread.start()

    def close(self) -> None:
        device, self._device = self._device, None
        if device is None:
            return
        self._stop.set()
        self._q.set_open(False)
        t, self._thread = self._thread, None
        if t is not None:
            t.join(timeout=2.0)
        device.close()

    def scene_to_screen(self, x: float, y: float) -> tuple[float, float]:
        p = self._H @ np.array([x, y, 1.0])
        return float(p[0] / p[2]), float(p[1] / p[2])

    def _pull(self) -> None:
        device = self._device
        try:
            while not self._stop.is_set():
                d = device.receive_gaze_datum(timeout_seconds=0.1)
                if d is None:
                    continue
                t = self._to_clock(float(d.timestamp_unix_seconds) + self._offset_s)
                if not d.worn or not (math.isfinite(d.x) and math.isfinite(d.y)):
                    self._q.push([GazeSample(t, math.nan, math.nan, False, False)])
                    continue
                x, y = self.scene_to_screen(float(d.x), float(d.y))
                self._q.push([GazeSample(t_s=t, x_px=x, y_px=y)])
        except Exception as exc:
            self._q.fail(exc)


def build(config: PupilGazeConfig, context: Any = None) -> PupilGaze:
    return PupilGaze(config, clock=getattr(context, "clock", time.monotonic))


def discover(timeout_s: float = 1.0) -> list[str]:
    api = import_pupil()
    return [f"Pupil Labs {d.phone_name} at {d.phone_ip}" for d in api.discover_devices(timeout_s)]
