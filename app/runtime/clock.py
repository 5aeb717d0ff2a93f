"""One loop's own clock inside the core's tick: when it is due, its measured periods,
section time and overruns (the figures in :class:`~app.runtime.api.LoopStats`)."""

from __future__ import annotations

import math
from array import array
from dataclasses import dataclass, field

from app.runtime.api import LoopStats


@dataclass
class TaskClock:
    """One loop's own clock, section timing and overrun counter."""

    name: str
    rate_hz: float
    window: int
    next_due_s: float = -math.inf
    last_start_s: float | None = None
    runs: int = 0
    overruns: int = 0
    last_section_us: float = 0.0
    max_section_us: float = 0.0
    _periods_s: array = field(default_factory=lambda: array("d"))
    _i: int = 0

    @property
    def period_s(self) -> float:
        return 1.0 / self.rate_hz

    def due(self, now_s: float) -> bool:
        # 1 us slack: a clock built by summing 1 ms steps lands a hair before the edge.
        return now_s >= self.next_due_s - 1e-6

    def begin(self, now_s: float) -> None:
        if self.last_start_s is not None:
            p = now_s - self.last_start_s
            if len(self._periods_s) < self.window:
                self._periods_s.append(p)
            else:
                self._periods_s[self._i] = p
                self._i = (self._i + 1) % self.window
        self.last_start_s = now_s
        if self.next_due_s == -math.inf:
            self.next_due_s = now_s
        period = 1.0 / self.rate_hz
        # Fell a whole period behind: count it and resync instead of bursting to catch up.
        if now_s - self.next_due_s >= period:
            self.overruns += 1
            self.next_due_s = now_s
        self.next_due_s += period

    def end(self, section_s: float) -> None:
        self.runs += 1
        us = section_s * 1e6
        self.last_section_us = us
        if us > self.max_section_us:
            self.max_section_us = us
        if section_s > self.period_s:
            self.overruns += 1

    def stats(self) -> LoopStats:
        ps = sorted(self._periods_s)
        if ps:
            p99 = ps[min(len(ps) - 1, int(0.99 * len(ps)))]
            mean = sum(ps) / len(ps)
            hz = 1.0 / mean if mean > 0 else 0.0
        else:
            p99, hz = 0.0, 0.0
        return LoopStats(
            name=self.name,
            rate_hz=self.rate_hz,
            measured_hz=hz,
            period_p99_ms=p99 * 1e3,
            overruns=self.overruns,
        )


def section_times(clocks) -> dict[str, dict[str, float]]:
    """The last and the largest section time (us) per loop, for the snapshot."""
    return {
        "section_us": {c.name: c.last_section_us for c in clocks},
        "section_max_us": {c.name: c.max_section_us for c in clocks},
    }


class RollingPeriods:
    """The last ``capacity`` periods (s) in a ring: the live rate and p99 always
    describe the latest window, however long the loop has run."""

    def __init__(self, capacity: int = 2000) -> None:
        if capacity < 1:
            raise ValueError(f"capacity = {capacity}: at least 1")
        self.capacity = capacity
        self._ring = array("d")
        self._i = 0

    def __len__(self) -> int:
        return len(self._ring)

    def add(self, period_s: float) -> None:
        if len(self._ring) < self.capacity:
            self._ring.append(period_s)
        else:
            self._ring[self._i] = period_s
            self._i = (self._i + 1) % self.capacity

    def rate_and_p99(self) -> tuple[float, float]:
        """(mean rate in Hz, p99 period in ms) of the window; (0, 0) when empty."""
        if not self._ring:
            return 0.0, 0.0
        ps = sorted(self._ring)
        mean = sum(ps) / len(ps)
        return (1.0 / mean if mean > 0 else 0.0), ps[int(0.99 * (len(ps) - 1))] * 1e3


class FirstSamples:
    """The first ``capacity`` samples (float) of a window, in a buffer allocated and
    touched up front: the process's memory does not grow as they come in (a loop that
    ran for an hour grew by 8 bytes a sample, and took a page fault every 512 of them
    inside its 1 kHz tick), and samples beyond ``capacity`` are left out."""

    def __init__(self, capacity: int) -> None:
        if capacity < 1:
            raise ValueError(f"capacity = {capacity}: at least 1")
        self.capacity = capacity
        self._buf = array("d", bytes(8 * capacity))  # copied in: every page is resident
        self._n = 0

    def __len__(self) -> int:
        return self._n

    def append(self, value: float) -> None:
        if self._n < self.capacity:
            self._buf[self._n] = value
            self._n += 1

    def clear(self) -> None:
        self._n = 0

    def values(self) -> memoryview:
        """The samples so far (a view: float64, no copy)."""
        return memoryview(self._buf)[: self._n]

    def tobytes(self) -> bytes:
        return self.values().tobytes()
