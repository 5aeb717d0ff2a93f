"""The two read modes of :mod:`app.devices.base`, written once.

:class:`LatestSlot` is for adapters whose SDK delivers readings on its own thread (an
LSL pull thread, a Tobii callback, a RealSense frame queue): the thread ``put``s, the
control path waits on ``wait_fresh``, the display takes ``latest``.

:func:`poll_fresh` and :func:`check_age` are for devices read synchronously (the
simulation, the fakes, SDKs with a blocking getter).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from typing import Generic, TypeVar

from app.devices.base import DeviceTimeout, StaleReading

T = TypeVar("T")

POLL_INTERVAL_S = 0.0002  # between polls of a synchronous device in read_fresh


def check_age(t_s: float, now_s: float, max_age_s: float, what: str) -> None:
    """Raise :class:`StaleReading` unless ``now_s - t_s <= max_age_s`` (NaN is stale)."""
    age = now_s - t_s
    if not age <= max_age_s:  # NaN compares false: stale
        raise StaleReading(f"{what}: newest reading is {age:.4f} s old (max {max_age_s} s)")


def poll_fresh(
    read: Callable[[], T],
    stamp: Callable[[T], float],
    last_t_s: float | None,
    timeout_s: float,
    what: str,
) -> T:
    """Call ``read`` until its reading's ``stamp`` is later than ``last_t_s`` (None: any
    reading is new), for at most ``timeout_s`` of wall-clock time."""
    deadline = time.monotonic() + max(0.0, timeout_s)
    while True:
        sample = read()
        if last_t_s is None or stamp(sample) > last_t_s:
            return sample
        if time.monotonic() >= deadline:
            raise DeviceTimeout(f"{what}: no new reading within {timeout_s} s")
        time.sleep(POLL_INTERVAL_S)


class LatestSlot(Generic[T]):
    """The newest reading of a device whose SDK delivers on another thread.

    ``put`` (any thread) stores a reading with its time on the device clock;
    ``wait_fresh`` returns the newest reading put after the last one it returned;
    ``latest`` the newest whatever the caller saw before. Thread-safe.
    """

    def __init__(self, what: str, clock: Callable[[], float] = time.monotonic) -> None:
        self._what = what
        self._clock = clock
        self._cond = threading.Condition()
        self._value: T | None = None
        self._t_s = float("nan")
        self._seq = 0
        self._seen_seq = 0

    def put(self, value: T, t_s: float) -> None:
        with self._cond:
            self._value, self._t_s = value, float(t_s)
            self._seq += 1
            self._cond.notify_all()

    @property
    def count(self) -> int:
        """Readings put so far."""
        return self._seq

    def wait_fresh(self, timeout_s: float) -> T:
        with self._cond:
            ok = self._cond.wait_for(lambda: self._seq > self._seen_seq, max(0.0, timeout_s))
            if not ok:
                raise DeviceTimeout(f"{self._what}: no new reading within {timeout_s} s")
            self._seen_seq = self._seq
            return self._value  # type: ignore[return-value]

    def latest(self, max_age_s: float) -> T:
        with self._cond:
            value, t_s = self._value, self._t_s
        if value is None:
            raise StaleReading(f"{self._what}: no reading yet")
        check_age(t_s, self._clock(), max_age_s, self._what)
        return value


def host_to_clock(clock: Callable[[], float]) -> Callable[[float], float]:
    """A map from ``time.monotonic()`` times onto ``clock`` (the runtime's clock, which is
    the simulated world's in a mix of real and simulated devices): the offset is read
    at each call, so a clock that drifts from the host's is followed. Identity (no
    call) when ``clock`` is ``time.monotonic`` itself."""
    if clock is time.monotonic:
        return lambda t_host_s: t_host_s
    return lambda t_host_s: t_host_s + (clock() - time.monotonic())


# ---- the two read modes over a synchronous device's plain reads ---------------------
# Mixins for the simulated devices and the fakes: each needs the device's plain read
# and ``reads_now()``, the clock its samples are stamped on (the world's time for the
# simulation). A lockstep device makes a new reading only when its world steps.


class SyncStylusReads:
    """``read_fresh``/``read_latest`` over ``read()``."""

    _fresh_t_s: float | None = None

    def read_fresh(self, timeout_s: float):
        s = poll_fresh(self.read, _stamp, self._fresh_t_s, timeout_s, type(self).__name__)
        self._fresh_t_s = s.t_s
        return s

    def read_latest(self, max_age_s: float):
        s = self.read()
        check_age(s.t_s, self.reads_now(), max_age_s, type(self).__name__)
        return s


class SyncRobotReads:
    """``read_fresh``/``read_latest`` over ``read_state()``."""

    _fresh_t_s: float | None = None

    def read_fresh(self, timeout_s: float):
        s = poll_fresh(self.read_state, _stamp, self._fresh_t_s, timeout_s, type(self).__name__)
        self._fresh_t_s = s.t_s
        return s

    def read_latest(self, max_age_s: float):
        s = self.read_state()
        check_age(s.t_s, self.reads_now(), max_age_s, type(self).__name__)
        return s


class SyncGazeReads:
    """``read_fresh`` over ``read_new()`` (waits for a non-empty batch); ``read_latest``
    is the newest sample any read returned: ``read_new`` must pass its batch through
    ``self.remember(batch)``."""

    _latest_gaze = None

    def remember(self, batch: list) -> list:
        if batch:
            self._latest_gaze = batch[-1]
        return batch

    def read_fresh(self, timeout_s: float) -> list:
        deadline = time.monotonic() + max(0.0, timeout_s)
        while True:
            batch = self.read_new()
            if batch:
                return batch
            if time.monotonic() >= deadline:
                raise DeviceTimeout(f"{type(self).__name__}: no sample within {timeout_s} s")
            time.sleep(POLL_INTERVAL_S)

    def read_latest(self, max_age_s: float):
        s = self._latest_gaze
        if s is None:
            raise StaleReading(f"{type(self).__name__}: no sample yet")
        check_age(s.t_s, self.reads_now(), max_age_s, type(self).__name__)
        return s


class SyncDepthReads:
    """``read_fresh``/``read_latest`` over ``read_color()``/``read_depth()``: a frame is
    made on demand and stamped ``reads_now()``; fresh means the clock moved since the
    last fresh frame; latest reuses the last frame while it is young enough."""

    _frame = None
    _fresh_t_s: float | None = None

    def _make_frame(self):
        from app.devices.base import DepthFrame

        t = self.reads_now()
        self._frame = DepthFrame(t_s=t, color=self.read_color(), depth_m=self.read_depth())
        return self._frame

    def read_fresh(self, timeout_s: float):
        deadline = time.monotonic() + max(0.0, timeout_s)
        while self._fresh_t_s is not None and not self.reads_now() > self._fresh_t_s:
            if time.monotonic() >= deadline:
                raise DeviceTimeout(f"{type(self).__name__}: no new frame within {timeout_s} s")
            time.sleep(POLL_INTERVAL_S)
        f = self._make_frame()
        self._fresh_t_s = f.t_s
        return f

    def read_latest(self, max_age_s: float):
        f = self._frame
        if f is not None and self.reads_now() - f.t_s <= max_age_s:
            return f
        return self._make_frame()  # a synchronous camera always has a frame now


def _stamp(sample) -> float:
    return sample.t_s
