"""The core's half of recording: :class:`BatchingSink` (the core's ``RecordSink``) only
appends rows to lists and, every ``flush_interval_s`` of core time, hands one batch per
stream to ``send`` (a non-blocking put into a bounded queue: :func:`queue_sender`).
When the writer (:mod:`app.runtime.recorder`) falls behind, the batch is dropped and
counted, never waited for. Every row carries its stream's sequence number, so the writer
can tell what is missing (:mod:`app.runtime.recording_loss`)."""

from __future__ import annotations

import json
import queue
import time
from collections import deque
from collections.abc import Callable
from typing import Any

from app.runtime.trace_files import STREAMS


class BatchingSink:
    """The core's RecordSink: list appends on the real-time path, a batch per stream
    handed to ``send(message) -> bool`` every ``flush_interval_s`` (False = not taken).

    Row batches are dropped (and counted) when the writer is behind; control messages
    (trial start/close, events) are never dropped: they wait, in order, in a small
    backlog that is retried on every poll, and row batches are not sent past them. At
    most ``max_held_batches`` row batches wait behind a control message (the queue's own
    size: the same lag the queue allows without one); a later one is dropped as a full
    queue drops it. Without that bound a stalled writer made the core hold every row
    behind one waiting event: 65 MB in 90 s of a stopped recorder, kept by the allocator
    afterwards.

    Every row handed on gets a sequence number per stream (``("rows", stream, rows,
    first_seq)``; a dropped batch's numbers are used up too), and trial start and close
    carry the counters (``seqs``): the writer finds any missing row from the numbers
    alone (:mod:`app.runtime.recording_loss`), whatever this side counted.
    """

    def __init__(
        self,
        send: Callable[[tuple], bool],
        *,
        flush_interval_s: float = 0.05,
        max_held_batches: int = 256,
    ):
        if max_held_batches < 1:
            raise ValueError(f"max_held_batches must be >= 1, got {max_held_batches}")
        self._send = send
        self._interval = flush_interval_s
        self._max_held = max_held_batches
        self._held = 0  # row batches in the backlog
        self._buf: dict[str, list] = {k: [] for k in STREAMS}
        self._seq: dict[str, int] = dict.fromkeys(STREAMS, 0)  # rows handed on (or dropped)
        self._last_flush_s: float | None = None
        self._backlog: deque = deque()
        self.dropped_batches = 0
        self.dropped_rows = 0
        self.dropped_rows_by_stream: dict[str, int] = {k: 0 for k in self._buf}
        self.sent_batches = 0

    def haptic(self, row: tuple) -> None:
        self._buf["haptic"].append(row)

    def gaze(self, row: tuple) -> None:
        self._buf["gaze"].append(row)

    def robot(self, row: tuple) -> None:
        self._buf["robot"].append(row)

    def scene(self, row: tuple) -> None:
        self._buf["scene"].append(row)

    def event(self, t_s: float, kind: str, who: str, detail: str) -> None:
        self._buf["events"].append((t_s, kind, who, detail))
        self._control(("event", t_s, kind, who, detail))

    def trial_started(self, t_s: float, trial_number: int, info: dict) -> None:
        self.flush()  # rows before the start belong to no trial
        info_json = json.dumps(info, default=str)
        self._control(("trial_start", t_s, trial_number, info_json, dict(self._seq)))

    def trial_closed(
        self,
        t_s: float,
        trial_number: int,
        outcome: str,
        *,
        reason: str | None = None,
        elapsed_s: float | None = None,
    ) -> None:
        self.flush()
        self._control(
            ("trial_close", t_s, trial_number, outcome, dict(self._seq), reason, elapsed_s)
        )

    def trial_relabeled(
        self, t_s: float, trial_number: int, outcome: str, *, reason: str | None = None
    ) -> None:
        self._control(("trial_relabel", t_s, trial_number, outcome, reason))

    def poll(self, now_s: float) -> None:
        if self._last_flush_s is None:
            self._last_flush_s = now_s
        elif now_s - self._last_flush_s >= self._interval:
            self.flush()
            self._last_flush_s = now_s

    def flush(self) -> None:
        self._drain_backlog()
        for name, rows in self._buf.items():
            if rows:
                self._buf[name] = []
                msg = ("rows", name, rows, self._seq[name])
                self._seq[name] += len(rows)
                if self._backlog:
                    # a control message is waiting: keep order, keep the rows with it
                    if self._held >= self._max_held:
                        self._count_dropped(msg)
                    else:
                        self._backlog.append(msg)
                        self._held += 1
                elif self._send(msg):
                    self.sent_batches += 1
                else:
                    self._count_dropped(msg)

    def _count_dropped(self, msg: tuple) -> None:
        self.dropped_batches += 1
        self.dropped_rows += len(msg[2])
        self.dropped_rows_by_stream[msg[1]] += len(msg[2])

    def drain(self, timeout_s: float = 2.0) -> bool:
        """Flush and wait (up to ``timeout_s``) until the backlog is taken; for shutdown,
        never on the real-time path. True when nothing is left."""
        self.flush()
        end = time.monotonic() + timeout_s
        while self._backlog and time.monotonic() < end:
            time.sleep(0.005)
            self._drain_backlog()
        return not self._backlog

    @property
    def backlog(self) -> int:
        return len(self._backlog)

    def _control(self, msg: tuple) -> None:
        self._backlog.append(msg)
        self._drain_backlog()

    def _drain_backlog(self) -> None:
        b = self._backlog
        while b:
            if not self._send(b[0]):
                return
            if b.popleft()[0] == "rows":
                self._held -= 1
            self.sent_batches += 1


def queue_sender(q: Any) -> Callable[[tuple], bool]:
    """A non-blocking ``send`` for a ``queue.Queue`` or ``multiprocessing.Queue``."""

    def send(msg: tuple) -> bool:
        try:
            q.put_nowait(msg)
            return True
        except queue.Full:
            return False

    return send


def blocking_sender(q: Any, timeout_s: float = 30.0) -> Callable[[tuple], bool]:
    """A ``send`` that waits up to ``timeout_s`` for room (headless, simulated time)."""

    def send(msg: tuple) -> bool:
        try:
            q.put(msg, timeout=timeout_s)
            return True
        except queue.Full:
            return False

    return send
