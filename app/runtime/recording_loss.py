"""Counting what a trial's recording is missing, per stream, from what reached the writer.

Two independent witnesses, so that a loss is found whatever caused it:

- **sequence numbers**: the core's :class:`~app.runtime.recording_sink.BatchingSink` numbers
  every row it hands on (per stream, counting rows it had to drop), and tells the writer
  its counters at trial start and close. Rows the writer never saw between those two
  counters are missing: batches dropped on a full queue, and a tail lost when the trial
  was not closed cleanly (then the counter at close is unknown and the tail is measured
  in time, against the core's last known time).
- **timestamps against the nominal rate**: a gap between two consecutive recorded rows
  longer than ``HOLE_PERIODS`` nominal periods (and ``HOLE_MIN_S``) is a hole even where
  the numbers are contiguous (a source that stopped, a clock that jumped).

Pure bookkeeping (no I/O); the writer feeds it, the study index stores what it reports.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

HOLE_PERIODS = 3.0  # a gap longer than this many nominal periods is a hole
HOLE_MIN_S = 0.02  # and longer than this (one late tick of a busy loop is not a hole)


@dataclass(frozen=True)
class StreamLoss:
    """What one stream of one trial is missing: rows and seconds, and how it was found."""

    rows_missing: int
    seconds_missing: float
    rows_recorded: int
    seq_rows_missing: int  # by sequence numbers (dropped batches, lost tail)
    gap_rows_missing: int  # by timestamps (holes between contiguous numbers)


class StreamLossTracker:
    """Loss of one stream within one trial. ``period_s``: the nominal period (None: the
    median spacing of the rows seen, once there are some)."""

    def __init__(
        self, start_seq: int | None, period_s: float | None, start_t: float | None = None
    ) -> None:
        self.next_seq = start_seq
        self.start_t = start_t
        self.period_s = period_s
        self.rows = 0
        self.seq_rows = 0
        self.seq_seconds = 0.0
        self.gap_rows = 0
        self.gap_seconds = 0.0
        self.first_t: float | None = None
        self.last_t: float | None = None
        self._spacings: list[float] = []  # a sample, for a stream without a nominal rate

    def _period(self) -> float | None:
        if self.period_s is not None:
            return self.period_s
        if len(self._spacings) >= 5:
            s = sorted(self._spacings)
            return s[len(s) // 2] or None
        return None

    def add(self, first_seq: int | None, times: list[float]) -> None:
        """One batch: its first row's sequence number and its rows' times (s)."""
        if not times:
            return
        if first_seq is not None and self.next_seq is not None and first_seq > self.next_seq:
            missed = first_seq - self.next_seq
            self.seq_rows += missed
            if self.last_t is not None:
                span = times[0] - self.last_t
                self.seq_seconds += max(0.0, span - (self._period() or 0.0))
            else:
                self.seq_seconds += missed * (self._period() or 0.0)
        else:
            self._time_gap(self.last_t, times[0])
        if len(times) > 1:
            t = np.asarray(times, dtype=np.float64)
            d = np.diff(t)
            if len(self._spacings) < 200:
                self._spacings.extend(float(x) for x in d[d > 0][:50])
            period = self._period()
            if period is not None:
                # only the few spacings past the hole threshold are looked at one by one
                for i in np.flatnonzero(d > max(HOLE_PERIODS * period, HOLE_MIN_S)):
                    self._time_gap(float(t[i]), float(t[i + 1]))
        if first_seq is not None:
            self.next_seq = first_seq + len(times)
        self.rows += len(times)
        if self.first_t is None:
            self.first_t = times[0]
        self.last_t = times[-1]

    def _time_gap(self, a: float | None, b: float) -> None:
        period = self._period()
        if a is None or period is None or not math.isfinite(a) or not math.isfinite(b):
            return
        gap = b - a
        if gap > max(HOLE_PERIODS * period, HOLE_MIN_S):
            self.gap_seconds += gap - period
            self.gap_rows += max(0, round(gap / period) - 1)

    def finish(self, end_seq: int | None, end_t: float | None) -> StreamLoss:
        """The loss once the trial ended: ``end_seq`` the sink's counter at close (None
        when it never closed cleanly), ``end_t`` the last time the core is known to have
        run (the close, or the core's last snapshot when it died)."""
        period = self._period()
        if end_seq is not None and self.next_seq is not None:
            tail = max(0, end_seq - self.next_seq)
            self.seq_rows += tail
            if tail:
                if self.last_t is not None and end_t is not None:
                    self.seq_seconds += max(0.0, end_t - self.last_t)
                else:
                    self.seq_seconds += tail * (period or 0.0)
        elif end_t is not None:
            # never closed: whatever the core ran after the last recorded row is lost
            from_t = self.last_t if self.last_t is not None else self.start_t
            if from_t is not None and period is not None and end_t > from_t:
                lost_s = end_t - from_t
                due = int(lost_s / period)  # rows the core would have made since
                if due > 0:
                    self.seq_seconds += lost_s
                    self.seq_rows += due
        return StreamLoss(
            rows_missing=self.seq_rows + self.gap_rows,
            seconds_missing=round(self.seq_seconds + self.gap_seconds, 6),
            rows_recorded=self.rows,
            seq_rows_missing=self.seq_rows,
            gap_rows_missing=self.gap_rows,
        )


def loss_columns(loss: dict[str, StreamLoss]) -> dict[str, int | float]:
    """A trial's study-index columns for ``loss``: ``<stream>_rows_missing`` and
    ``<stream>_seconds_missing`` per stream (the one shape every writer of a row uses)."""
    cols: dict[str, int | float] = {}
    for name, v in loss.items():
        cols[f"{name}_rows_missing"] = v.rows_missing
        cols[f"{name}_seconds_missing"] = v.seconds_missing
    return cols


def loss_text(loss: dict[str, StreamLoss]) -> str | None:
    """What ``loss`` is missing in words (``recording lost gaze 3 rows (0.050 s)``), or
    None when nothing is."""
    lost = {k: v for k, v in loss.items() if v.rows_missing or v.seconds_missing}
    if not lost:
        return None
    what = ", ".join(
        f"{k} {v.rows_missing} rows ({v.seconds_missing:.3f} s)" for k, v in lost.items()
    )
    return f"recording lost {what}"
