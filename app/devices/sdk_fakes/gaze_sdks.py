"""Fakes of the eye-tracker SDKs' surfaces: ``tobii_research`` (``find_all_eyetrackers``,
``EyeTracker(address)`` with ``subscribe_to`` / ``unsubscribe_from`` /
``get_gaze_output_frequency`` / ``set_gaze_output_frequency`` / ``model``,
``get_system_time_stamp`` in us, ``EYETRACKER_GAZE_DATA``, gaze-data dictionaries with
the SDK's keys) and ``pupil_labs.realtime_api.simple`` (``discover_one_device``,
``Device(address, port)`` with ``receive_gaze_datum(timeout_seconds)`` returning
``GazeData(x, y, worn, timestamp_unix_seconds)``, ``estimate_time_offset()``, ``close``).
Tests call ``emit(...)`` to deliver a sample the way the SDK would."""

from __future__ import annotations

import queue
import time
from types import SimpleNamespace
from typing import NamedTuple


class FakeTobii:
    EYETRACKER_GAZE_DATA = "eyetracker_gaze_data"

    def __init__(self, *, trackers: int = 1, frequency_hz: float = 120.0, clock_us_offset=5e9):
        self._clock_us_offset = clock_us_offset  # the SDK's clock is not ours
        self.trackers = [
            self._tracker(f"tet-tcp://10.0.0.{i}", frequency_hz) for i in range(trackers)
        ]
        self.EyeTracker = lambda address: self._tracker(address, frequency_hz)

    def get_system_time_stamp(self) -> int:
        return int(time.monotonic() * 1e6 + self._clock_us_offset)

    def find_all_eyetrackers(self):
        return tuple(self.trackers)

    def _tracker(self, address: str, frequency_hz: float):
        fake = self

        class EyeTracker:
            def __init__(self):
                self.address, self.model = address, "Tobii Pro Spectrum (fake)"
                self.frequency = frequency_hz
                self.callbacks = []

            def get_gaze_output_frequency(self):
                return self.frequency

            def set_gaze_output_frequency(self, f):
                self.frequency = float(f)

            def subscribe_to(self, kind, callback, as_dictionary=False):
                assert kind == fake.EYETRACKER_GAZE_DATA and as_dictionary
                self.callbacks.append(callback)

            def unsubscribe_from(self, kind, callback=None):
                self.callbacks = [c for c in self.callbacks if callback not in (None, c)]

            def emit(self, left, right, *, lv=1, rv=1, age_s: float = 0.0):
                d = {
                    "device_time_stamp": 0,
                    "system_time_stamp": fake.get_system_time_stamp() - int(age_s * 1e6),
                    "left_gaze_point_on_display_area": left,
                    "left_gaze_point_validity": lv,
                    "right_gaze_point_on_display_area": right,
                    "right_gaze_point_validity": rv,
                }
                for cb in list(self.callbacks):
                    cb(d)

        return EyeTracker()


class GazeData(NamedTuple):
    x: float
    y: float
    worn: bool
    timestamp_unix_seconds: float


class FakePupilApi:
    """``pupil_labs.realtime_api.simple``: the companion's clock runs ``offset_s``
    ahead of this host's wall clock."""

    def __init__(self, *, found: bool = True, offset_s: float = 2.5) -> None:
        self.found = found
        self.offset_s = offset_s
        self.devices: list = []
        self.Device = self._device_class()

    def discover_one_device(self, max_search_duration_seconds=10.0):
        return self.Device("192.168.0.7", 8080) if self.found else None

    def _device_class(self):
        fake = self

        class Device:
            def __init__(self, address, port, *a, **kw):
                self.address, self.port = address, port
                self._q: queue.Queue = queue.Queue()
                self.closed = False
                fake.devices.append(self)

            def estimate_time_offset(self):
                est = SimpleNamespace(mean=fake.offset_s * 1e3, std=0.1)
                return SimpleNamespace(time_offset_ms=est, roundtrip_duration_ms=est)

            def receive_gaze_datum(self, timeout_seconds=None):
                try:
                    return self._q.get(timeout=timeout_seconds)
                except queue.Empty:
                    return None

            def emit(self, x, y, worn=True, age_s: float = 0.0):
                t = time.time() + fake.offset_s - age_s
                self._q.put(GazeData(float(x), float(y), bool(worn), t))

            def close(self):
                self.closed = True

        return Device
