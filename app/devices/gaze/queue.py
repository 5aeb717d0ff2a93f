"""The sample queue behind every threaded gaze adapter: the SDK's thread or callback
``push``es, the runtime drains (``read_new`` / ``read_fresh``), the display peeks
(``read_latest``). A failure on the SDK side is kept and raised on the next read as
:class:`DeviceDisconnected`."""

from __future__ import annotations

import threading
import time
from collections import deque
from collections.abc import Callable, Iterable

from app.devices.base import DeviceDisconnected, DeviceTimeout, GazeSample
from app.devices.reads import LatestSlot


class GazeQueue:
    def __init__(
        self, what: str, clock: Callable[[], float] = time.monotonic, *, max_samples: int = 50_000
    ) -> None:
        self.what = what
        self._queue: deque[GazeSample] = deque(maxlen=max_samples)
        self._cond = threading.Condition()
        self._slot: LatestSlot[GazeSample] = LatestSlot(what, clock)
        self.error: BaseException | None = None
        self.open = False
        self.received = 0

    def push(self, samples: Iterable[GazeSample]) -> None:
        batch = list(samples)
        if not batch:
            return
        with self._cond:
            self._queue.extend(batch)
            self.received += len(batch)
            self._cond.notify_all()
        self._slot.put(batch[-1], batch[-1].t_s)

    def fail(self, exc: BaseException) -> None:
        with self._cond:
            self.error = exc
            self._cond.notify_all()

    def set_open(self, is_open: bool) -> None:
        with self._cond:
            self.open = is_open
            if is_open:
                self.error = None
            self._cond.notify_all()

    def check(self) -> None:
        if self.error is not None:
            raise DeviceDisconnected(f"{self.what} failed: {self.error}")
        if not self.open:
            raise DeviceDisconnected(f"{self.what} not connected")

    def drain(self) -> list[GazeSample]:
        self.check()
        with self._cond:
            out = list(self._queue)
            self._queue.clear()
        return out

    def wait_drain(self, timeout_s: float) -> list[GazeSample]:
        self.check()
        with self._cond:
            self._cond.wait_for(
                lambda: self._queue or self.error is not None or not self.open, timeout_s
            )
            out = list(self._queue)
            self._queue.clear()
        if not out:
            self.check()
            raise DeviceTimeout(f"{self.what}: no sample within {timeout_s} s")
        return out

    def latest(self, max_age_s: float) -> GazeSample:
        self.check()
        return self._slot.latest(max_age_s)


class QueuedGazeSource:
    """The :class:`~app.devices.base.GazeSource` reads of an adapter whose SDK thread or
    callback pushes samples into ``self._q`` (a :class:`GazeQueue`), written once."""

    _q: GazeQueue

    @property
    def is_connected(self) -> bool:
        return self._q.open and self._q.error is None

    def read_new(self) -> list[GazeSample]:
        return self._q.drain()

    def read_fresh(self, timeout_s: float) -> list[GazeSample]:
        return self._q.wait_drain(timeout_s)

    def read_latest(self, max_age_s: float) -> GazeSample:
        return self._q.latest(max_age_s)
