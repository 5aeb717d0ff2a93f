"""What both camera adapters share: a capture thread filling a :class:`LatestSlot`
of :class:`DepthFrame`, and the DepthCamera reads over it."""

from __future__ import annotations

import math
import threading
from collections.abc import Callable
from typing import Any

import numpy as np

from app.devices.base import DepthFrame, DeviceDisconnected
from app.devices.reads import LatestSlot


class FrameGrabber:
    """Runs ``grab()`` (returns a DepthFrame or None on a timeout) on a thread until
    stopped; an exception ends it and is raised by the next read."""

    def __init__(
        self, what: str, grab: Callable[[], DepthFrame | None], clock: Callable[[], float]
    ) -> None:
        self.what = what
        self.slot: LatestSlot[DepthFrame] = LatestSlot(what, clock)
        self._grab = grab
        self._stop = threading.Event()
        self.error: BaseException | None = None
        self.ended = False  # a recording played to its end
        self._thread = threading.Thread(target=self._run, name=what, daemon=True)

    def start(self) -> None:
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=3.0)

    def _run(self) -> None:
        try:
            while not self._stop.is_set():
                f = self._grab()
                if f is not None:
                    self.slot.put(f, f.t_s)
        except EOFError:
            self.ended = True
        except Exception as exc:
            self.error = exc

    def check(self) -> None:
        if self.error is not None:
            raise DeviceDisconnected(f"{self.what} failed: {self.error}")

    def latest_any(self, timeout_s: float) -> DepthFrame:
        self.check()
        if self.slot.count == 0:
            return self.slot.wait_fresh(timeout_s)
        return self.slot.latest(math.inf)


class GrabbedCamera:
    """The read side of a camera whose frames a :class:`FrameGrabber` thread delivers,
    written once for every such adapter: a subclass opens its SDK in ``connect()``, hands
    the handle and its ``grab`` to :meth:`_start_grabbing`, and releases the handle in
    :meth:`_release`. Needs ``self.config.frame_timeout_s`` and ``self._clock``."""

    what = "camera"  # names the device in errors and the grabber thread
    _handle: Any = None
    _grabber: FrameGrabber | None = None

    def _start_grabbing(self, handle: Any, grab: Callable[[], DepthFrame | None]) -> None:
        self._handle = handle
        self._grabber = FrameGrabber(self.what, grab, self._clock)
        self._grabber.start()

    def _release(self, handle: Any) -> None:
        raise NotImplementedError

    def close(self) -> None:
        handle, self._handle = self._handle, None
        if handle is None:
            return
        grabber, self._grabber = self._grabber, None
        if grabber is not None:
            grabber.stop()
        self._release(handle)

    @property
    def is_connected(self) -> bool:
        g = self._grabber
        return self._handle is not None and g is not None and g.error is None

    @property
    def playback_ended(self) -> bool:
        """A recording (file) played to its end."""
        return self._grabber is not None and self._grabber.ended

    def _frames(self) -> FrameGrabber:
        if self._grabber is None:
            raise DeviceDisconnected(f"{self.what} not connected")
        self._grabber.check()
        return self._grabber

    def read_color(self) -> np.ndarray:
        return self._frames().latest_any(self.config.frame_timeout_s).color

    def read_depth(self) -> np.ndarray:
        return self._frames().latest_any(self.config.frame_timeout_s).depth_m

    def read_fresh(self, timeout_s: float) -> DepthFrame:
        return self._frames().slot.wait_fresh(timeout_s)

    def read_latest(self, max_age_s: float) -> DepthFrame:
        return self._frames().slot.latest(max_age_s)


def patch(depth_m: np.ndarray, u_px: float, v_px: float, radius_px: int) -> np.ndarray:
    """The (2r+1)^2 depths around (u, v); outside the image reads 0 (invalid)."""
    h, w = depth_m.shape
    n = 2 * radius_px + 1
    out = np.zeros((n, n), dtype=np.float32)
    if not (math.isfinite(u_px) and math.isfinite(v_px)):
        return out
    u, v = int(round(u_px)), int(round(v_px))
    r0, r1 = max(0, v - radius_px), min(h, v + radius_px + 1)
    c0, c1 = max(0, u - radius_px), min(w, u + radius_px + 1)
    if r0 < r1 and c0 < c1:
        out[
            r0 - (v - radius_px) : r1 - (v - radius_px), c0 - (u - radius_px) : c1 - (u - radius_px)
        ] = depth_m[r0:r1, c0:c1]
    return out
