"""The telemetry broadcaster: one task serialises the latest runtime snapshot once for
every WebSocket client of ``/api/stream``, with the target projected onto the camera
image for the operator screen's overlay."""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
import time
from collections.abc import Callable

from app.runtime.api import RuntimeHandle
from app.server.telemetry import snapshot_to_json

log = logging.getLogger("app.server.broadcast")

Projector = Callable[[tuple[float, float, float]], "tuple[float, float] | None"]


_projection_warned: set[str] = set()  # exception types already logged


def _warn_projection_once(exc: BaseException) -> None:
    """Log a failing target projection once per exception type (it runs per telemetry
    frame, ~30 Hz); later ones at debug level."""
    key = type(exc).__name__
    if key in _projection_warned:
        log.debug("target projection failed again: %r", exc)
        return
    _projection_warned.add(key)
    log.warning("target projection failed, no target overlay (logged once): %r", exc)


def target_px(snap, project: Projector | None):
    """The target on the camera image (px), for the operator screen's overlay."""
    if snap.target_world_m is None:
        return None
    if project is not None:
        try:
            px = project(snap.target_world_m)
        except Exception as exc:  # noqa: BLE001 - the overlay is optional, the stream goes on
            _warn_projection_once(exc)
            px = None
        return None if px is None else [float(px[0]), float(px[1])]
    px = (snap.extra or {}).get("target_px")
    return None if px is None else [float(px[0]), float(px[1])]


class TelemetryBroadcaster:
    """One task serialises the latest snapshot for every client.

    It looks at the runtime's snapshot whenever it is poked (:meth:`poke`, thread-safe:
    the console's poller pokes on every new snapshot) or every ``poll_s`` otherwise, and
    publishes when the snapshot changed and either the gaze moved (at once, at most
    every ``min_period_s``: the gaze marker is what a person watches) or ``max_period_s``
    passed (the ~30 Hz telemetry rate). With no client waiting it serialises nothing:
    the event loop it shares with the e-stop and the status endpoint stays free.
    """

    def __init__(
        self,
        runtime: RuntimeHandle,
        *,
        min_period_s: float,
        max_period_s: float,
        poll_s: float = 0.004,
        project: Projector | None = None,
    ):
        self._runtime = runtime
        self._project = project
        self._min, self._max = min_period_s, max_period_s
        self._poll_s = poll_s
        self.version = 0
        self.text = "{}"
        self._cond = asyncio.Condition()
        self._waiting = 0  # clients inside wait_newer (on the loop thread only)
        self._wake = asyncio.Event()
        self._loop: asyncio.AbstractEventLoop | None = None
        self._task: asyncio.Task | None = None

    def start(self) -> None:
        self._loop = asyncio.get_running_loop()
        self._task = asyncio.create_task(self._run(), name="telemetry-broadcaster")

    def poke(self) -> None:
        """A new snapshot may be there: look now. Safe from any thread. With no client
        waiting, nothing: a client that starts waiting wakes the task itself."""
        loop = self._loop
        if loop is None or self._waiting == 0:
            return
        with contextlib.suppress(RuntimeError):  # loop closed at shutdown
            loop.call_soon_threadsafe(self._wake.set)

    async def stop(self) -> None:
        if self._task is not None:
            self._task.cancel()
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await self._task

    async def _run(self) -> None:
        last_snap = None
        last_gaze = None
        last_sent = 0.0
        while True:
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(self._wake.wait(), timeout=self._poll_s)
            self._wake.clear()
            if self._waiting == 0:  # no client: not even the snapshot is read
                continue
            try:
                snap = self._runtime.snapshot()
            except Exception:  # a dying runtime must not kill the stream task
                continue
            now = time.monotonic()
            if snap is last_snap:
                continue
            due = now - last_sent >= self._max
            gaze_moved = snap.gaze_px != last_gaze and now - last_sent >= self._min
            if not (due or gaze_moved):
                continue
            msg = snapshot_to_json(snap)
            msg["type"] = "telemetry"
            msg["target_px"] = target_px(snap, self._project)
            msg["sent_unix_s"] = time.time()
            self.text = json.dumps(msg)
            last_snap, last_gaze, last_sent = snap, snap.gaze_px, now
            async with self._cond:
                self.version += 1
                self._cond.notify_all()

    async def wait_newer(self, version: int) -> tuple[int, str]:
        self._waiting += 1
        self._wake.set()  # a first client gets a frame now, not after a poll
        try:
            async with self._cond:
                await self._cond.wait_for(lambda: self.version > version)
                return self.version, self.text
        finally:
            self._waiting -= 1
