"""Tobii Pro eye trackers through the Tobii Pro SDK (``tobii_research``).

The SDK's wheels exist only for some Pythons: tobii-research 2.1.0 / 2.0.0 / 1.11.0 /
1.10.2 for CPython 3.10, 1.10.1 / 1.9.0 for 3.8, 1.8.0 for 3.6 (checked with ``pip
download --no-deps --python-version X --only-binary=:all:``, Linux x86_64 and Windows);
none for 3.7, 3.9, 3.11, 3.12 or 3.13. gazeguide needs Python >= 3.11, so there is no
pip extra that can install it: use the tracker through LSL instead (Tobii's "Tobii Pro
Eye Tracker Manager" / the TobiiPro LSL connector, ``devices.gaze.type: lsl``), or put
a CPython 3.10 build of the SDK on the path yourself. The adapter says so when the
import fails.

Gaze arrives by callback on the SDK's thread (``subscribe_to(EYETRACKER_GAZE_DATA,
..., as_dictionary=True)``): the display-area point of each eye (normalized [0, 1]),
averaged over the eyes that are valid; ``left_valid``/``right_valid`` carry the
SDK's validity flags. ``system_time_stamp`` (us, the SDK's system clock) is mapped onto
``time.monotonic()`` with one offset measured at connect (then onto the runtime's
``clock``).
"""

from __future__ import annotations

import importlib
import math
import sys
import time
from collections.abc import Callable
from typing import Any

from app.devices.base import DeviceDisconnected, DeviceUnavailable, GazeSample
from app.devices.gaze.config import TobiiGazeConfig
from app.devices.gaze.queue import GazeQueue, QueuedGazeSource
from app.devices.reads import host_to_clock

WHEELS = "tobii-research has wheels for CPython 3.10 (2.x), 3.8 (1.9-1.10.1) and 3.6 (1.8) only"

SDK_MODULE = "tobii_research"  # the SDK `gazeguide devices list` checks


def import_tobii() -> Any:
    try:
        return importlib.import_module("tobii_research")
    except ImportError as exc:
        py = f"{sys.version_info.major}.{sys.version_info.minor}"
        raise DeviceUnavailable(
            f"Tobii Pro SDK (tobii_research) is not installed and cannot be on this "
            f"Python {py}: {WHEELS}; gazeguide needs >= 3.11. Stream the tracker over LSL "
            "instead (devices.gaze.type: lsl, with Tobii's LSL connector) "
            f"({exc})"
        ) from exc


class TobiiGaze(QueuedGazeSource):
    """:class:`~app.devices.base.GazeSource` over a Tobii Pro tracker."""

    def __init__(
        self,
        config: TobiiGazeConfig,
        *,
        sdk: Any = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.config = config
        self._to_clock = host_to_clock(clock)
        self.screen_width_px = config.screen_width_px
        self.screen_height_px = config.screen_height_px
        self.rate_hz = float(config.rate_hz or 60.0)
        self._sdk = sdk
        self._tracker: Any = None
        self._q = GazeQueue("Tobii gaze", clock)
        self._offset_s = 0.0
        self.model = ""

    def connect(self) -> None:
        if self._tracker is not None:
            return
        tr = self._sdk or import_tobii()
        self._sdk = tr
        if self.config.address:
            tracker = tr.EyeTracker(self.config.address)
        else:
            found = tr.find_all_eyetrackers()
            if not found:
                raise DeviceDisconnected(
                    "no Tobii eye tracker found: is it connected and shown in Tobii Pro Eye "
                    "Tracker Manager (and calibrated there)? A network tracker needs "
                    "address: tet-tcp://<ip>"
                )
            tracker = found[0]
        if self.config.rate_hz is not None:
            tracker.set_gaze_output_frequency(self.config.rate_hz)
        self.rate_hz = float(tracker.get_gaze_output_frequency())
        self.model = str(tracker.model)
        a = time.monotonic()
        sdk_us = tr.get_system_time_stamp()
        b = time.monotonic()
        self._offset_s = 0.5 * (a + b) - sdk_us * 1e-6
        self._tracker = tracker
        self._q.set_open(True)
        tracker.subscribe_to(tr.EYETRACKER_GAZE_DATA, self._on_gaze, as_dictionary=True)

    def close(self) -> None:
        tracker, self._tracker = self._tracker, None
        if tracker is None:
            return
        self._q.set_open(False)
        tracker.unsubscribe_from(self._sdk.EYETRACKER_GAZE_DATA, self._on_gaze)

    def _on_gaze(self, d: dict) -> None:
        try:
            t = self._to_clock(d["system_time_stamp"] * 1e-6 + self._offset_s)
            lv = bool(d["left_gaze_point_validity"])
            rv = bool(d["right_gaze_point_validity"])
            pts = []
            if lv:
                pts.append(d["left_gaze_point_on_display_area"])
            if rv:
                pts.append(d["right_gaze_point_on_display_area"])
            pts = [p for p in pts if math.isfinite(p[0]) and math.isfinite(p[1])]
            if not pts:
                self._q.push([GazeSample(t, math.nan, math.nan, lv, rv)])
                return
            x = sum(p[0] for p in pts) / len(pts) * self.screen_width_px
            y = sum(p[1] for p in pts) / len(pts) * self.screen_height_px
            self._q.push([GazeSample(t_s=t, x_px=x, y_px=y, left_valid=lv, right_valid=rv)])
        except Exception as exc:  # a malformed sample: the next read says so
            self._q.fail(exc)


def build(config: TobiiGazeConfig, context: Any = None) -> TobiiGaze:
    return TobiiGaze(config, clock=getattr(context, "clock", time.monotonic))


def discover(timeout_s: float = 1.0) -> list[str]:
    tr = import_tobii()
    return [f"Tobii {t.model} at {t.address}" for t in tr.find_all_eyetrackers()]
