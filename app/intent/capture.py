"""Server-side capture of a collection run from a real gaze source.

With a real eye tracker the collection page cannot see the gaze: the server reads the
configured :class:`~app.devices.base.GazeSource` while the page shows the numbers, and
each press the page reports is stamped with the newest sample's time, so samples and
presses are both on the tracker's own clock (a press lands up to one request's latency
late: a few ms on loopback, under one sample period at 60-120 Hz).
"""

from __future__ import annotations

import threading
import time

import numpy as np

from app.devices.base import GazeSource

MAX_CAPTURE_SAMPLES = 500_000


class CaptureError(RuntimeError):
    """The capture cannot do what was asked (not started, no samples yet, ...)."""


class GazeCapture:
    """Reads ``source.read_new()`` on a background thread until :meth:`stop` (or
    ``max_samples``); :meth:`press` stamps a press on the tracker's clock."""

    def __init__(
        self, source: GazeSource, *, poll_s: float = 0.004, max_samples: int = MAX_CAPTURE_SAMPLES
    ) -> None:
        self._source = source
        self._poll_s = float(poll_s)
        self._max = int(max_samples)
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._t: list[float] = []
        self._x: list[float] = []
        self._y: list[float] = []
        self._valid: list[bool] = []
        self._presses: list[float] = []
        self.truncated = False
        self.error: str | None = None

    @property
    def rate_hz(self) -> float:
        return float(self._source.rate_hz)

    def start(self) -> None:
        if self._thread is not None:
            raise CaptureError("capture already started")
        if not self._source.is_connected:
            self._source.connect()
        self._thread = threading.Thread(target=self._run, name="gaze-capture", daemon=True)
        self._thread.start()

    def _drain(self) -> None:
        try:
            samples = self._source.read_new()
        except Exception as exc:  # noqa: BLE001 - a dying tracker ends the capture, named
            self.error = f"gaze source failed: {exc!r}"
            self._stop.set()
            return
        with self._lock:
            for s in samples:
                if len(self._t) >= self._max:
                    self.truncated = True
                    self._stop.set()
                    return
                if self._t and not (s.t_s > self._t[-1]):
                    continue  # a repeated or backwards stamp: dropped, not reordered
                self._t.append(float(s.t_s))
                self._x.append(float(s.x_px))
                self._y.append(float(s.y_px))
                self._valid.append(bool(s.valid))

    def _run(self) -> None:
        while not self._stop.is_set():
            self._drain()
            time.sleep(self._poll_s)

    def press_ready(self) -> bool:
        """True once a sample has come (a press needs one for its time)."""
        with self._lock:
            return bool(self._t)

    def press(self) -> float:
        """Record a press now; returns its time on the tracker's clock."""
        if self._thread is None:
            raise CaptureError("capture not started")
        self._drain()
        with self._lock:
            if not self._t:
                raise CaptureError("no gaze sample yet: the press has no time on the tracker")
            t = self._t[-1]
            self._presses.append(t)
            return t

    def stop(self, *, timeout_s: float = 2.0) -> tuple[np.ndarray, ...]:
        """Stop and return ``t_s, x_px, y_px, valid, presses_t_s`` (arrays)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=timeout_s)
            self._drain()  # what arrived since the last poll
        try:
            self._source.close()
        except Exception as exc:  # noqa: BLE001
            self.error = self.error or f"closing the gaze source failed: {exc!r}"
        with self._lock:
            return (
                np.asarray(self._t, float),
                np.asarray(self._x, float),
                np.asarray(self._y, float),
                np.asarray(self._valid, bool),
                np.asarray(self._presses, float),
            )
