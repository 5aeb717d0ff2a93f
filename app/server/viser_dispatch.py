"""Every viser scene and GUI change runs on viser's own event-loop thread.

Why: viser's message buffer (``AsyncMessageBuffer.push``) calls ``asyncio.Event.set()``
directly from whichever thread pushes a message (besides waking the loop with
``call_soon_threadsafe``). ``asyncio.Event`` is not thread-safe: ``set()`` iterates the
event's waiter deque while the loop thread appends and removes waiters (every client's
send loop awaits that event), and the pushing thread then dies with ``RuntimeError:
deque mutated during iteration`` -- the error seen with the publish loop, the camera loop
and viser's callback thread pool all pushing at once, worse while clients connect. Run
on the loop thread, ``set()`` cannot interleave with a waiter's append or remove.

So the console's threads never touch a viser handle. They compute what to show and
``post`` a job; :class:`ViserDispatcher` runs the jobs in order on viser's loop. Jobs
posted with the same ``key`` coalesce (the latest replaces a pending one), so a slow
loop gets the newest frame instead of a backlog.
"""

from __future__ import annotations

import asyncio
import itertools
import logging
import threading
from collections.abc import Callable
from typing import Any

log = logging.getLogger(__name__)

Job = Callable[[], Any]


class ViserDispatcher:
    """Runs posted jobs on one asyncio loop's thread, in posting order.

    ``post(fn, key=...)``: thread-safe, never blocks; a pending job with the same key is
    replaced (and the new one goes to the end of the queue). ``key=None``: every job
    runs. ``call(fn)``: post and wait for the result (not from the loop thread).
    """

    def __init__(self, loop: asyncio.AbstractEventLoop) -> None:
        self._loop = loop
        self._lock = threading.Lock()
        self._pending: dict[Any, Job] = {}
        self._scheduled = False
        self._seq = itertools.count()
        self._closed = False
        self._running = threading.Lock()  # held while a job runs (see close)
        self.jobs_run = 0

    @property
    def loop(self) -> asyncio.AbstractEventLoop:
        return self._loop

    def in_loop_thread(self) -> bool:
        try:
            return asyncio.get_running_loop() is self._loop
        except RuntimeError:
            return False

    def post(self, fn: Job, *, key: Any = None) -> None:
        with self._lock:
            if self._closed:
                return
            if key is None:
                key = ("once", next(self._seq))
            self._pending.pop(key, None)  # re-inserted last: order = latest posting
            self._pending[key] = fn
            if self._scheduled:
                return
            self._scheduled = True
        try:
            self._loop.call_soon_threadsafe(self._drain)
        except RuntimeError:  # the loop is closed (shutdown): nothing will run
            with self._lock:
                self._pending.clear()
                self._scheduled = False
                self._closed = True

    def call(self, fn: Callable[[], Any], *, timeout_s: float = 10.0) -> Any:
        """Run ``fn`` on the loop thread and return its result (or raise its error)."""
        if self.in_loop_thread():
            return fn()
        done = threading.Event()
        box: dict[str, Any] = {}

        def job() -> None:
            try:
                box["value"] = fn()
            except BaseException as exc:  # handed to the caller
                box["error"] = exc
            finally:
                done.set()

        self.post(job)
        if not done.wait(timeout_s):
            raise TimeoutError(f"viser loop did not run the job within {timeout_s} s")
        if "error" in box:
            raise box["error"]
        return box.get("value")

    def close(self, timeout_s: float = 2.0) -> None:
        """No job runs after this returns (bounded by ``timeout_s`` for a job in
        progress): the console stops viser next, and a job still pushing to it then
        would queue scene or GUI messages on closed connections."""
        with self._lock:
            self._closed = True
            self._pending.clear()
        if not self.in_loop_thread() and self._running.acquire(timeout=timeout_s):
            self._running.release()

    def _drain(self) -> None:
        with self._lock:
            jobs = list(self._pending.values())
            self._pending.clear()
            self._scheduled = False
        for fn in jobs:
            with self._running:
                if self._closed:  # closed while this batch ran: the rest is dropped
                    return
                try:
                    fn()
                except Exception:  # one bad job must not stop the others
                    log.exception("viser job failed")
                self.jobs_run += 1
