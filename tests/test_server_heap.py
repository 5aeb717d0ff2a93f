"""app.server.heap: a departed client's cycles are collected until it is gone, and one
still referenced is reported (a leak), never collected for ever."""

from __future__ import annotations

import gc
import logging
import subprocess
import sys
import weakref
from pathlib import Path

from app.server import heap


class _Client:
    pass


def _run_now(delays: list[float]):
    def call_later(delay_s, fn):
        delays.append(delay_s)
        fn()

    return call_later


def test_a_client_in_a_cycle_is_freed_by_the_first_collection():
    was = gc.isenabled()
    gc.disable()
    try:
        client = _Client()
        client.me = client  # a cycle: reference counting alone never frees it
        gone = weakref.ref(client)
        del client
        assert gone() is not None
        delays: list[float] = []
        given_back = []
        heap.collect_departed(gone, _run_now(delays), give_back=lambda: given_back.append(1))
        assert gone() is None and delays == []
        assert given_back == [1]  # once the client is gone
    finally:
        if was:
            gc.enable()


def test_a_client_still_referenced_is_retried_then_reported(caplog):
    kept = _Client()
    delays: list[float] = []
    given_back = []
    with caplog.at_level(logging.WARNING, logger="app.server.heap"):
        heap.collect_departed(
            weakref.ref(kept),
            _run_now(delays),
            tries=3,
            every_s=0.5,
            give_back=lambda: given_back.append(1),
        )
    assert delays == [0.5, 0.5]  # three collections in all
    assert given_back == []  # nothing was freed
    assert "still referenced" in caplog.text


def test_freeze_moves_the_heap_out_of_collections_and_release_undoes_it():
    try:
        frozen = heap.freeze_startup_heap()
        assert frozen > 0 and gc.get_freeze_count() == frozen
    finally:
        heap.release_startup_heap()
    assert gc.get_freeze_count() == 0


def test_freed_memory_is_given_back_on_glibc():
    # this project's machines run glibc: malloc_trim is there, and is called
    assert heap.give_back_freed_memory() is True


# In a fresh interpreter: free one mmapped 2 MiB block (glibc then raises its mmap
# threshold to 2 MiB and its trim threshold to 4 MiB), then in a new thread (its own
# arena) take four 900 KiB blocks, as camera images are, touch and free them; print how
# much of the process's RSS the freed blocks still hold.
_IMAGE_SIZED_BLOCKS = """
import ctypes, sys, threading
from app.server import heap
if sys.argv[1] == "fixed":
    assert heap.fix_malloc_thresholds()
libc = ctypes.CDLL(None)
libc.malloc.restype, libc.malloc.argtypes = ctypes.c_void_p, [ctypes.c_size_t]
libc.free.argtypes = [ctypes.c_void_p]
libc.memset.argtypes = [ctypes.c_void_p, ctypes.c_int, ctypes.c_size_t]
def rss_kb():
    with open("/proc/self/status") as f:
        return next(int(x.split()[1]) for x in f if x.startswith("VmRSS:"))
big = libc.malloc(2 << 20)
libc.memset(big, 1, 2 << 20)
libc.free(big)
kept = []
def images():
    libc.free(libc.malloc(64))  # the thread's arena is in use from here on
    before = rss_kb()
    blocks = [libc.malloc(900 * 1024) for _ in range(4)]
    for b in blocks:
        libc.memset(b, 1, 900 * 1024)
    for b in blocks:
        libc.free(b)
    heap.give_back_freed_memory()
    kept.append(rss_kb() - before)
t = threading.Thread(target=images)
t.start()
t.join()
print(kept[0])
"""


def _kept_after_images_kb(mode: str) -> int:
    done = subprocess.run(
        [sys.executable, "-c", _IMAGE_SIZED_BLOCKS, mode],
        cwd=Path(__file__).resolve().parents[1],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 0, done.stderr
    return int(done.stdout.split()[-1])


def test_glibc_keeps_freed_image_sized_blocks_in_a_thread_arena_without_the_fix():
    # the mechanism of the console's soak steps; if a later glibc gives these back by
    # itself, this fails and the fix below is no longer needed
    assert _kept_after_images_kb("default") >= 3000


def test_with_the_thresholds_fixed_freed_image_sized_blocks_go_back():
    assert _kept_after_images_kb("fixed") <= 512


def test_a_started_console_has_fixed_the_thresholds(
    monkeypatch, live_runtime, sim_system_config, free_port
):
    from app.server.console import ConsoleConfig
    from app.system.runtime import build_console

    calls = []
    monkeypatch.setattr(heap, "fix_malloc_thresholds", lambda: calls.append(1) or True)
    c = build_console(
        sim_system_config,
        live_runtime,
        ConsoleConfig(estop_port=0, viser_port=free_port(), api_port=free_port(), token="t"),
        owns_runtime=False,
    ).start()
    c.close()
    assert calls == [1]
