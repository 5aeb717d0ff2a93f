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

The trim did not stop the steps: a 15-minute soak still had one of 3.7 MB. They come
from glibc's dynamic mmap threshold. A block of 128 KiB or more (a camera image is
900 KiB) starts out mmapped and goes back to the system when freed; but each time a
mmapped block bigger than the threshold is freed, glibc raises its mmap threshold to
that block's size and its trim threshold to twice it. From then on blocks under the
new threshold come from the arenas, and an arena keeps what its threads freed:
:func:`give_back_freed_memory` returns a thread arena's free chunks, never its top,
and glibc shrinks that top only once it exceeds the (raised) trim threshold. Measured
(``bench/console_memory.py --smaps``: three viser clients reconnecting every 5 s
beside the API fuzzer and PUT flood): in the same 5 s, glibc's one mmapped block of
1.8 MB was freed and a thread arena grew from 44 KiB to 3.7 MiB, all of it resident,
and stayed so to the end of the run. The console has 16 arenas (8 per core), and a
thread started later (an HTTP worker) may be handed any of them, so one arena after
another can take such a step: the soak's 3.7-3.8 MB steps at 11 and 20 minutes (that
last part is inferred from their size, not traced).
:func:`fix_malloc_thresholds` (first thing in ``Console.start``) sets both thresholds,
which turns glibc's raising off: blocks of ``MMAP_THRESHOLD_BYTES`` or more are always
mmapped and returned when freed, and an arena's free top is returned once it is over
``TRIM_THRESHOLD_BYTES``.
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

# glibc's own starting values, kept: fixing them turns its dynamic raise off
MMAP_THRESHOLD_BYTES = 128 * 1024
TRIM_THRESHOLD_BYTES = 128 * 1024
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3  # mallopt's parameter numbers (malloc.h)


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


@functools.cache
def _mallopt() -> Callable[[int, int], int] | None:
    try:
        return getattr(ctypes.CDLL(None), "mallopt", None)
    except OSError:
        return None


def fix_malloc_thresholds(
    mmap_threshold_bytes: int = MMAP_THRESHOLD_BYTES,
    trim_threshold_bytes: int = TRIM_THRESHOLD_BYTES,
) -> bool:
    """Fix glibc's mmap and trim thresholds for this process (see the module's notes);
    False where there is no ``mallopt`` (not glibc) or glibc refused a value."""
    mallopt = _mallopt()
    if mallopt is None:
        return False
    ok = mallopt(_M_MMAP_THRESHOLD, int(mmap_threshold_bytes)) == 1
    return mallopt(_M_TRIM_THRESHOLD, int(trim_threshold_bytes)) == 1 and ok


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
