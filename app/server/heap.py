"""What a departed browser leaves behind is freed when it leaves (issue #12).

Measured (``bench/console_memory.py``, viser clients that connect, get their panel and
leave, as a reloading browser does): each departed client leaves its
:class:`~app.server.console_gui.ClientPanel` and viser's ``ClientHandle`` behind as
reference cycles (callbacks that close over the panel, viser's handles that point back
at their GUI), about 2 MB each, most of it the last camera images its panel showed.
Reference counting never frees a cycle; only a full (generation 2) collection does, and
in the console that came rarely: CPython runs one when the objects that survived since
the last full one exceed a quarter of all long-lived ones, and the console's start-up
heap (viser, FastAPI, MuJoCo, the scene: ~140 k objects) made that a long wait and each
collection slow (0.66-0.82 s at load 17, every thread stopped). Between collections
the garbage piled up (traced memory +18 MB in two minutes of two clients reconnecting
every 1.5 s), and glibc kept the pages the collection then freed, so RSS ratcheted up
to the highest pile seen: the console's growth with browsers, levelling off slowly.

So:

- :func:`freeze_startup_heap` (end of ``Console.start``): the heap alive after start-up
  is collected once and then moved to the permanent generation (``gc.freeze``), which
  no later collection looks at. A full collection then walks only what was made since
  (0.0 ms against 0.66-0.82 s measured), and CPython's quarter rule counts only those
  objects, so full collections come about as often as the live browsers' objects turn
  over. What was alive at start-up is still freed by reference counting when dropped;
  only a cycle among those objects would stay (at most once, e.g. the first scene
  mirror);
- :func:`collect_departed` (after a departed client's panel is dropped): a full
  collection at once, so that client's panel and viser's handle are gone before the
  next browser connects, whatever CPython's counters say. Cheap once frozen. viser's
  thread pool may still hold the client for a moment (it runs the disconnect callback
  there), so it collects again a second later until the client is gone, at most
  ``tries`` times; a client still referenced then is a leak, and the log says so.

:func:`release_startup_heap` (``Console.close``) undoes the freeze, so a process that
goes on after the console (tests) collects as before.

Once a departed client is gone, :func:`give_back_freed_memory` asks glibc to return the
memory it keeps for reuse (``malloc_trim``). The 31-minute soak after the fix above
(three browsers reloading every minute): the heap in use stayed at 106-111 MB, but RSS
rose in two 3.8 MB steps, each a rise of the freed memory glibc keeps (73 -> 81 MB).
That is memory the console holds and does not use. Trimming after a departure gives it
back when the garbage of a departed browser has just been freed. Not glibc (musl,
macOS): nothing to call, nothing done.
"""

from __future__ import annotations

import ctypes
import functools
import gc
import logging
import time
import weakref
from collections.abc import Callable

log = logging.getLogger(__name__)


def freeze_startup_heap() -> int:
    """Collect, then freeze every object alive now; the number frozen in all."""
    gc.collect()
    gc.freeze()
    return gc.get_freeze_count()


def release_startup_heap() -> None:
    gc.unfreeze()


@functools.cache
def _malloc_trim() -> Callable[[int], int] | None:
    try:
        return getattr(ctypes.CDLL(None), "malloc_trim", None)
    except OSError:
        return None


def give_back_freed_memory() -> bool:
    """Return the free memory glibc keeps to the system; False where there is no
    ``malloc_trim`` (not glibc). ctypes lets go of the interpreter lock meanwhile."""
    trim = _malloc_trim()
    if trim is None:
        return False
    trim(0)
    return True


def collect_departed(
    gone: weakref.ref,
    call_later: Callable[[float, Callable[[], None]], object],
    *,
    tries: int = 5,
    every_s: float = 1.0,
    give_back: Callable[[], object] = give_back_freed_memory,
) -> None:
    """Full collections until ``gone`` (a weak reference to a departed client) is dead:
    one now, then one every ``every_s`` through ``call_later(delay_s, fn)`` (the loop
    of the thread that called this), ``tries`` in all; then ``give_back()``."""
    t0 = time.perf_counter()
    gc.collect()
    ms = 1e3 * (time.perf_counter() - t0)
    if gone() is None:
        t1 = time.perf_counter()
        give_back()
        log.debug(
            "collection after a client left: %.1f ms, memory given back: %.1f ms",
            ms,
            1e3 * (time.perf_counter() - t1),
        )
        return
    if tries <= 1:
        log.warning("a departed viser client is still referenced: its memory is kept")
        return
    call_later(
        every_s,
        lambda: collect_departed(
            gone, call_later, tries=tries - 1, every_s=every_s, give_back=give_back
        ),
    )
