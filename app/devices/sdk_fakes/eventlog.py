"""Append-only event lines ``<time.monotonic()> <event> <values...>`` for the fakes."""

from __future__ import annotations

import threading
import time
from pathlib import Path


class EventLog:
    def __init__(self, path: str | Path | None) -> None:
        self._f = open(path, "a", buffering=1) if path is not None else None  # noqa: SIM115
        self._lock = threading.Lock()
        self.events: list[tuple[float, str, tuple]] = []

    def add(self, event: str, *values) -> None:
        t = time.monotonic()
        with self._lock:
            self.events.append((t, event, values))
            if len(self.events) > 20_000:
                del self.events[:10_000]
            if self._f is not None:
                self._f.write(f"{t:.6f} {event} {' '.join(str(v) for v in values)}\n")

    def close(self) -> None:
        f, self._f = self._f, None
        if f is not None:
            f.close()


def read_events(path: str | Path) -> list[tuple[float, str, list[str]]]:
    """The lines of a log written by :class:`EventLog` (a torn last line is skipped)."""
    out = []
    for line in Path(path).read_text().splitlines():
        parts = line.split()
        if len(parts) < 2:
            continue
        try:
            out.append((float(parts[0]), parts[1], parts[2:]))
        except ValueError:
            continue
    return out
