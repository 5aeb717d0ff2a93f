"""A spawned child's watch on its parent (the core, the recorder, the e-stop station):
when the parent process is gone, the child stops, so no orphan keeps shared memory or a
port. Stdlib only, so that a small child (the e-stop station) starts fast."""

from __future__ import annotations

import contextlib
import logging
import os
import threading
import time
from collections.abc import Callable

log = logging.getLogger("app.runtime.process")


def watch_parent(on_death: Callable[[], None], *, hard_exit_after_s: float) -> threading.Thread:
    """In a spawned child: call ``on_death()`` as soon as the parent process is gone (its
    sentinel, a pipe, closes; also on ``kill -9``), then end this process with
    ``os._exit`` if it is still running ``hard_exit_after_s`` later. A thread, not
    PR_SET_PDEATHSIG: that signal follows the parent *thread* that started the child,
    and a restart may start a core from a short-lived request thread."""
    import multiprocessing

    parent = multiprocessing.parent_process()

    def watch() -> None:
        if parent is None:
            return
        parent.join()  # returns once the parent's end of the pipe is closed
        log.error("parent process gone: stopping")
        with contextlib.suppress(Exception):
            on_death()
        time.sleep(hard_exit_after_s)
        os._exit(3)

    t = threading.Thread(target=watch, name="gazeguide-parent-watch", daemon=True)
    t.start()
    return t
