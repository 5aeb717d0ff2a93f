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
