"""What glibc's allocator holds in this process, for the console memory probe
(``bench/console_memory.py``): ``mallinfo2`` (bytes in use, free but kept, mmapped) and
``malloc_info`` (one ``<heap>`` per arena, with its size). A helper of that benchmark,
not a benchmark itself; Linux with glibc only (None elsewhere)."""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import re
import tempfile
from pathlib import Path


class _Mallinfo2(ctypes.Structure):
    _fields_ = [
        (name, ctypes.c_size_t)
        for name in (
            "arena", "ordblks", "smblks", "hblks", "hblkhd", "usmblks", "fsmblks",
            "uordblks", "fordblks", "keepcost",
        )
    ]  # fmt: skip


def _libc():
    name = ctypes.util.find_library("c")
    if name is None:
        return None
    libc = ctypes.CDLL(name)
    if not hasattr(libc, "mallinfo2"):
        return None
    libc.mallinfo2.restype = _Mallinfo2
    libc.fopen.restype = ctypes.c_void_p
    libc.fopen.argtypes = [ctypes.c_char_p, ctypes.c_char_p]
    libc.fclose.argtypes = [ctypes.c_void_p]
    libc.malloc_info.argtypes = [ctypes.c_int, ctypes.c_void_p]
    libc.malloc_trim.argtypes = [ctypes.c_size_t]
    return libc


_LIBC = _libc()
MB = 1024.0 * 1024.0


def malloc_stats() -> dict | None:
    """glibc's heap, in MB: ``in_use_mb`` (malloc'ed, not freed), ``free_kept_mb`` (freed
    but not returned to the system), ``mmapped_mb`` (large blocks, returned on free),
    ``arenas`` (the main one and one per thread that allocated under contention) and
    ``arena_sizes_mb`` (each arena's system memory)."""
    if _LIBC is None:
        return None
    mi = _LIBC.mallinfo2()
    out = {
        "in_use_mb": round(mi.uordblks / MB, 1),
        "free_kept_mb": round(mi.fordblks / MB, 1),
        "mmapped_mb": round(mi.hblkhd / MB, 1),
    }
    fd, path = tempfile.mkstemp(prefix="malloc-info-", suffix=".xml")
    os.close(fd)
    try:
        fp = _LIBC.fopen(path.encode(), b"w")
        if fp:
            _LIBC.malloc_info(0, fp)
            _LIBC.fclose(fp)
        xml = Path(path).read_text()
    finally:
        os.unlink(path)
    sizes = []
    for heap in re.findall(r"<heap nr=\"\d+\">(.*?)</heap>", xml, flags=re.S):
        m = re.search(r"<system type=\"current\" size=\"(\d+)\"/>", heap)
        sizes.append(round(int(m.group(1)) / MB, 1) if m else None)
    out["arenas"] = len(sizes)
    out["arena_sizes_mb"] = sizes
    return out


def malloc_trim() -> bool:
    """Give glibc's free memory back to the system (every arena); True if any was."""
    return bool(_LIBC.malloc_trim(0)) if _LIBC is not None else False


_ARENA_HEAP_SPAN = 64 * 1024 * 1024  # glibc's HEAP_MAX_SIZE on 64-bit: a thread arena's heap


def mappings(pid: int | str = "self") -> list[dict]:
    """Every mapping of ``/proc/PID/smaps``: ``start`` (hex), ``size_kb``, ``rss_kb``,
    ``perms``, ``name`` and ``kind``: ``main_arena`` (``[heap]``), ``thread_arena`` (an
    anonymous read-write mapping at a 64 MiB boundary: glibc's heap for the arenas of
    threads), ``thread_stack`` (anonymous, 8 MiB, above a guard page), ``stack`` (the
    main thread's), ``anon`` (other anonymous memory: mmapped blocks, Python's object
    arenas), ``file`` or ``other``."""
    out: list[dict] = []
    cur: dict | None = None
    cur_end = 0
    for line in Path(f"/proc/{pid}/smaps").read_text().splitlines():
        head = line.split(None, 5)
        if head and "-" in head[0] and len(head) >= 5 and not head[0].endswith(":"):
            lo, hi = (int(x, 16) for x in head[0].split("-"))
            guard = cur is not None and cur["perms"].startswith("---") and cur_end == lo
            name = head[5] if len(head) == 6 else ""
            if name == "[heap]":
                kind = "main_arena"
            elif name.startswith("[stack"):
                kind = "stack"
            elif name.startswith("/"):
                kind = "file"
            elif name:
                kind = "other"
            elif head[1].startswith("rw") and lo % _ARENA_HEAP_SPAN == 0:
                kind = "thread_arena"
            elif head[1].startswith("rw") and 8180 <= (hi - lo) // 1024 <= 8192 and guard:
                kind = "thread_stack"  # 8 MiB (the default stack size) above its guard page
            else:
                kind = "anon"
            cur = {"start": head[0].split("-")[0], "size_kb": (hi - lo) // 1024,
                   "rss_kb": 0, "perms": head[1], "name": name, "kind": kind}  # fmt: skip
            cur_end = hi
            out.append(cur)
        elif cur is not None and line.startswith("Rss:"):
            cur["rss_kb"] = int(line.split()[1])
    return out


def mapping_steps(before: list[dict], after: list[dict], min_kb: int = 256) -> list[dict]:
    """The mappings whose RSS changed by at least ``min_kb`` between two ``mappings()``
    reads (by start address; a new or gone mapping counts from or to 0), biggest first."""
    old = {m["start"]: m for m in before}
    new = {m["start"]: m for m in after}
    rows = []
    for start in old.keys() | new.keys():
        a, b = old.get(start), new.get(start)
        delta = (b["rss_kb"] if b else 0) - (a["rss_kb"] if a else 0)
        if abs(delta) >= min_kb:
            m = b or a
            rows.append({"start": start, "kind": m["kind"], "name": m["name"],
                         "size_kb": m["size_kb"], "rss_kb": b["rss_kb"] if b else 0,
                         "delta_kb": delta, "new": a is None, "gone": b is None})  # fmt: skip
    return sorted(rows, key=lambda r: -abs(r["delta_kb"]))


def rss_by_kind(maps: list[dict]) -> dict[str, float]:
    """Resident MB per mapping kind (see :func:`mappings`)."""
    out: dict[str, float] = {}
    for m in maps:
        out[m["kind"]] = out.get(m["kind"], 0.0) + m["rss_kb"] / 1024.0
    return {k: round(v, 1) for k, v in sorted(out.items())}
