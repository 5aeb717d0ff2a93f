"""The console memory probe's view of the process's mappings
(bench/soak_lib/native_memory.py): which mapping holds memory, and which one grew."""

from __future__ import annotations

import ctypes
import mmap
import sys
import threading
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench" / "soak_lib"))

from native_memory import mapping_steps, mappings, rss_by_kind  # noqa: E402

MIB = 1 << 20


def _touched_block(size: int) -> mmap.mmap:
    # a mapping of its own, whatever glibc's mmap threshold is by now
    block = mmap.mmap(-1, size, flags=mmap.MAP_PRIVATE | mmap.MAP_ANONYMOUS)
    block.write(b"\x01" * size)
    return block


def _holding(maps: list[dict], address: int) -> dict:
    def span(m):
        lo = int(m["start"], 16)
        return lo, lo + 1024 * m["size_kb"]

    return next(m for m in maps if span(m)[0] <= address < span(m)[1])


def test_the_main_heap_is_named_and_an_8_mib_block_is_a_step_of_anonymous_memory():
    before = mappings()
    assert any(m["kind"] == "main_arena" for m in before)
    block = _touched_block(8 * MIB)
    after = mappings()
    address = ctypes.addressof(ctypes.c_char.from_buffer(block))
    (step,) = [
        s for s in mapping_steps(before, after) if s["start"] == _holding(after, address)["start"]
    ]
    assert step["kind"] == "anon" and step["delta_kb"] >= 8000
    assert rss_by_kind(after)["anon"] - rss_by_kind(before).get("anon", 0.0) >= 7.5
    block.close()
    gone = mapping_steps(after, mappings())
    assert any(s["start"] == step["start"] and s["delta_kb"] <= -8000 for s in gone)


def test_a_waiting_threads_stack_is_told_from_an_8_mib_block():
    block = _touched_block(8 * MIB)  # the size of a stack, but no guard page
    address = ctypes.addressof(ctypes.c_char.from_buffer(block))
    go = threading.Event()
    t = threading.Thread(target=go.wait)
    t.start()
    try:
        maps = mappings()
        assert any(m["kind"] == "thread_stack" for m in maps)
        assert _holding(maps, address)["kind"] == "anon"
    finally:
        go.set()
        t.join()
