"""Recording: per-trial traces as Arrow IPC streams, an SQLite index of studies, trials
and events, and a Parquet conversion once a trial closes.

Two halves: the core's (:mod:`app.runtime.recording_sink`: the ``BatchingSink`` that
hands batches of rows to a bounded queue, dropping and counting when the writer falls
behind) and this module's:

- :class:`RecordingWriter` runs outside the real-time path (a thread for headless runs:
  :class:`ThreadRecorder`; the recorder process for the real-time runtime). It turns
  batches into Arrow record batches and writes each to the trial's stream file at once,
  so after a ``kill -9`` everything up to the last flushed batch (<= 100 ms) reads back
  with ``pyarrow.ipc.open_stream(path).read_pandas()`` (see :func:`read_stream`, which
  also tolerates a torn last batch). A trial's row in SQLite has ``complete = 0`` until
  it is closed cleanly.

Layout under the runs folder ``root`` (:mod:`app.runtime.study_index`): one folder per
study, ``<study>/study.sqlite`` (the study's index: trials, events) and
``<study>/trials/<trial_id>/{haptic,gaze,robot,scene,events}.arrows`` (plus ``.parquet``
after :func:`to_parquet`).
"""

from __future__ import annotations

import json
import logging
import queue
import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any

from app.runtime.recording_loss import StreamLoss, StreamLossTracker, loss_columns, loss_text
from app.runtime.recording_sink import BatchingSink, blocking_sender, queue_sender
from app.runtime.study_index import LOSS_STREAMS, StudyIndex, study_dir, trace_dir_name, utc_now_iso
from app.runtime.trace_files import (
    SCHEMAS,
    STREAMS,
    TraceStream,
    last_trial_number,
    read_stream,
    read_trial,
    to_parquet,
    warm_up,
)

__all__ = [
    "RecordingWriter",
    "ThreadRecorder",
    "last_trial_number",
    "read_stream",
    "read_trial",
    "to_parquet",
    "writer_loop",
]

log = logging.getLogger("app.runtime.recorder")


# ---- writer side ----------------------------------------------------------------------

# the runtime's trial states as the study index's outcomes (SPEC 8): an e-stop, a fault
# or a person's stop is ``aborted``, never the participant's failure
_OUTCOME_OF_STATE = {"succeeded": "success", "failed": "failure"}


def outcome_columns(state: str | None, reason: str | None) -> dict[str, Any]:
    """A trial row's ``outcome``, ``success`` and ``failure_reason`` for the runtime's
    final ``state`` and its ``reason`` (the reason, else the state, for what is not a
    success: ``aborted`` with ``e-stop by sup``, ``stopped`` with ``stopped``)."""
    outcome = _OUTCOME_OF_STATE.get(state or "", "aborted")
    return {
        "outcome": outcome,
        "success": int(outcome == "success"),
        "failure_reason": None if outcome == "success" else (reason or state),
    }


class RecordingWriter:
    """Applies BatchingSink messages to trace files and the study's index. Not
    thread-safe: one owner.

    ``root`` is the runs folder; the study's folder is ``root/<study>`` with its
    ``study.sqlite`` (:mod:`app.runtime.study_index`). A trial whose start info carries
    ``trial_id`` (or any trial, given ``planned_trial_id``) is a row the study runner
    planned: the recorder fills it in (with ``index=False`` it writes only the traces
    and leaves the row to the runner). Any
    other trial (the demo, a live session) gets a new row from its start info:
    ``participant`` (default ``"live"``), the task, assistance and intent adjustment of
    its parameters, ``seed``, ``simulated``.

    Loss: each trial's rows are checked against the sink's sequence numbers and the
    streams' nominal rates (``rates_hz``, per stream; a stream without one is judged by
    its own median spacing). A trial missing anything is not ``complete``; its row gets
    ``<stream>_rows_missing`` / ``<stream>_seconds_missing`` and ``recording_error``.
    ``dropped_rows`` counts every row the numbers show missing, in trials or not;
    ``last_t_s`` is the newest haptic row's time (the recorder's lag is the core's time
    minus this).
    """

    def __init__(
        self,
        root: str | Path,
        *,
        study: str = "default",
        parquet: bool = True,
        index: bool = True,
        planned_trial_id: int | None = None,
        rates_hz: dict[str, float | None] | None = None,
    ):
        self.root = Path(root)
        self.planned_trial_id = planned_trial_id
        self.study = study
        self.folder = study_dir(self.root, study)
        inside = self.folder.resolve()
        if inside == self.root.resolve() or not inside.is_relative_to(self.root.resolve()):
            raise ValueError(f"study {study!r}: its folder {inside} is not inside {self.root}")
        self.parquet = parquet
        self.rates_hz = dict(rates_hz or {})
        self.index = StudyIndex(self.folder, study=study) if index else None
        warm_up()
        self._trial_id: int | None = None
        self._trial_number: int | None = None
        self._last_closed: tuple[int, int | None] | None = None  # (id, number) closed cleanly
        self._started_t_s: float | None = None
        self._attempts = 0
        self._streams: dict[str, TraceStream] = {}
        self._loss: dict[str, StreamLossTracker] = {}
        self._next_seq: dict[str, int] = {}
        self.trial_dir: Path | None = None
        self.rows_written = 0
        self.dropped_rows = 0
        self.last_t_s: float | None = None
        self.last_trial_loss: dict[str, StreamLoss] | None = None
        self.last_trial_error: str | None = None  # the last closed trial's recording_error
        self.trials_lossy = 0

    @property
    def trial_open(self) -> bool:
        return self._trial_id is not None

    def handle(self, msg: tuple) -> None:
        kind = msg[0]
        if kind == "rows":
            _, name, rows, first_seq = msg
            self._count_sequence(name, first_seq, len(rows))
            if name == "haptic":
                self.last_t_s = rows[-1][0]
            if self._trial_id is not None and name in self._streams:
                self._streams[name].write(rows)
                self.rows_written += len(rows)
                tracker = self._loss.get(name)
                if tracker is not None:
                    tracker.add(first_seq, [r[0] for r in rows])
        elif kind == "event":
            _, t_s, ek, who, detail = msg
            if ek == "attempt" and self._trial_id is not None:
                self._attempts += 1
            trial_id = self._trial_id
            if trial_id is None and ek == "outcome" and self._last_closed is not None:
                trial_id = self._last_closed[0]  # a verdict on the trial just closed
            if self.index is not None:
                self.index.add_event(trial_id, t_s, ek, who, detail)
        elif kind == "trial_start":
            _, t_s, number, info, seqs = msg
            if self._trial_id is not None:
                self._close_trial(None, None, clean=False, error="a new trial started first")
            self._open_trial(t_s, number, info, seqs)
        elif kind == "trial_close":
            _, t_s, number, outcome, seqs, reason, elapsed_s = msg
            if self._trial_id is not None:
                self._close_trial(
                    t_s,
                    outcome,
                    clean=True,
                    end_seqs=seqs,
                    end_t=t_s,
                    reason=reason,
                    elapsed_s=elapsed_s,
                )
        elif kind == "trial_relabel":
            _, t_s, number, outcome, reason = msg
            self._relabel(number, outcome, reason)
        elif kind == "core_died":
            # from the parent: the core process is gone; what it ran after its last
            # recorded row (up to its last snapshot, ``t_s``) is lost
            _, t_s, reason = msg
            if self._trial_id is not None:
                self._close_trial(
                    None, None, clean=False, end_t=t_s, error=f"core process died: {reason}"
                )
            self._next_seq.clear()  # a restarted core numbers its rows from 0 again
        else:
            raise ValueError(f"unknown recorder message {kind!r}")

    def _count_sequence(self, name: str, first_seq: int, n: int) -> None:
        expected = self._next_seq.get(name)
        if expected is not None and first_seq > expected:
            self.dropped_rows += first_seq - expected
        self._next_seq[name] = first_seq + n

    def _open_trial(self, t_s: float, number: int, info: str, seqs: dict[str, int]) -> None:
        data = json.loads(info)
        trial_id = data.get("trial_id", self.planned_trial_id)
        if trial_id is None:
            if self.index is None:
                raise ValueError("a trial without a planned trial_id needs the index")
            params = data.get("params") or {}
            assistance = params.get("mode", "none")
            seed = data.get("seed")
            trial_id = self.index.insert_trial(
                participant=str(data.get("participant") or "live"),
                task=params.get("task", "grasping"),
                assistance=assistance,
                intent_adjusted=int(bool(params.get("intent_adjusted")) and assistance != "none"),
                trial_index=int(number),
                seed=int(seed) if seed is not None and 0 <= int(seed) < 2**31 else None,
                bottom_radius_m=params.get("bottom_radius_m"),
                height_m=params.get("height_m"),
                wall_angle_deg=params.get("wall_angle_deg"),
                simulated=int(bool(data.get("simulated"))),
                started_at=utc_now_iso(),
                trial_number=int(number),
            )
        self._trial_id = int(trial_id)
        self._trial_number = int(number)
        self._started_t_s = t_s
        self._attempts = 0
        rel = trace_dir_name(self._trial_id)
        d = self.folder / rel
        d.mkdir(parents=True, exist_ok=True)
        if self.index is not None:
            self.index.update_trial(
                self._trial_id,
                simulated=int(bool(data.get("simulated"))),
                started_at=utc_now_iso(),
                # a planned trial run again: its earlier result goes with the new start
                **dict.fromkeys(("outcome", "success", "time_s", "attempts"), None),
                **dict.fromkeys(("failure_reason", "finished_at", "recording_error"), None),
                **{f"{s}_rows_missing": None for s in LOSS_STREAMS},
                **{f"{s}_seconds_missing": None for s in LOSS_STREAMS},
                trace_dir=rel,
                trial_number=int(number),
                started_t_s=t_s,
                info=info,
                recorded=1,
                complete=0,
            )
        self.trial_dir = d
        self._streams = {k: TraceStream(d / f"{k}.arrows", SCHEMAS[k]) for k in STREAMS}
        self._loss = {
            s: StreamLossTracker(seqs.get(s), self._period_s(s), start_t=t_s) for s in LOSS_STREAMS
        }

    def _period_s(self, stream: str) -> float | None:
        rate = self.rates_hz.get(stream)
        return 1.0 / rate if rate else None

    def _close_trial(
        self,
        t_s: float | None,
        state: str | None,
        *,
        clean: bool,
        end_seqs: dict[str, int] | None = None,
        end_t: float | None = None,
        error: str | None = None,
        reason: str | None = None,
        elapsed_s: float | None = None,
    ) -> None:
        # the trial is closed from here on, whatever fails below (a signal included)
        streams, trackers, trial_id, trial_dir = (
            self._streams,
            self._loss,
            self._trial_id,
            self.trial_dir,
        )
        self._streams, self._loss, self._trial_id = {}, {}, None
        self._last_closed = (trial_id, self._trial_number) if clean else None
        for st in streams.values():
            st.close()
        loss = {
            # a stream that never sent a row (no simulation: no scene) lost no tail
            k: t.finish((end_seqs or {}).get(k), end_t if k in self._next_seq else None)
            for k, t in trackers.items()
        }
        self.last_trial_loss = loss
        lost = loss_text(loss)
        if lost:
            self.trials_lossy += 1
        error = "; ".join(e for e in (error, lost) if e) or None
        self.last_trial_error = error
        if error:
            log.warning("trial %s: %s", trial_id, error)
        complete = clean and not lost
        if self.index is not None:
            cols: dict[str, Any] = {"closed_t_s": t_s, "complete": int(complete)}
            cols["recording_error"] = error
            cols.update(loss_columns(loss))
            if clean:
                # a trial the runtime ran: its result is the runtime's (the supervisor's
                # marks, the attempts counted); a headless runner writes its own (index off)
                if elapsed_s is None and self._started_t_s is not None and t_s is not None:
                    elapsed_s = t_s - self._started_t_s
                cols.update(
                    **outcome_columns(state, reason),
                    time_s=elapsed_s,
                    attempts=self._attempts,
                    finished_at=utc_now_iso(),
                )
            self.index.update_trial(trial_id, **cols)
        if clean and self.parquet and trial_dir is not None:
            try:
                to_parquet(trial_dir)
            except Exception as exc:  # noqa: BLE001 - the Arrow streams stay the record
                log.warning("parquet conversion failed for %s: %r", trial_dir, exc)

    def _relabel(self, number: int, state: str, reason: str | None) -> None:
        """The supervisor's verdict on the trial closed last (``number``): its row's
        outcome follows, whatever else it says stays."""
        if self._last_closed is None or self._last_closed[1] != number:
            log.warning("verdict on trial %s: not the trial closed last, not recorded", number)
            return
        if self.index is not None:
            self.index.update_trial(self._last_closed[0], **outcome_columns(state, reason))

    def close(self) -> None:
        """Close files; an open trial stays ``complete = 0`` (not closed cleanly)."""
        if self._trial_id is not None:
            self._close_trial(None, None, clean=False, error="recorder stopped mid-trial")
        if self.index is not None:
            self.index.close()


def writer_loop(
    q: Any,
    writer: RecordingWriter,
    stop: Callable[[], bool] | None = None,
    after: Callable[[RecordingWriter], None] | None = None,
) -> None:
    """Drain ``q`` into ``writer`` until a ``("close",)`` message (or ``stop()``), then
    close it; ``after(writer)`` runs after each message (the recorder process publishes
    its health there)."""
    try:
        while True:
            try:
                msg = q.get(timeout=0.2)
            except queue.Empty:
                if stop is not None and stop():
                    break
                continue
            if msg[0] == "close":
                break
            try:
                writer.handle(msg)
            except Exception:  # noqa: BLE001 - keep recording the rest
                log.exception("recorder failed on %r", msg[:2])
            if after is not None:
                after(writer)
    finally:
        writer.close()


class ThreadRecorder:
    """A BatchingSink plus a writer thread: for headless runs (trial runner, tests).

    Use ``recorder.sink`` as the Core's ``recorder=``; ``close()`` flushes and joins.
    ``lossless``: the sink waits for the writer instead of dropping a batch (for a
    simulated clock, where waiting costs no real time); ``index``/``parquet``/
    ``rates_hz``: see :class:`RecordingWriter` (``recorder.writer``, to read its loss
    counts once closed)."""

    def __init__(
        self,
        root: str | Path,
        *,
        study: str = "default",
        flush_interval_s: float = 0.05,
        max_batches: int = 256,
        lossless: bool = False,
        index: bool = True,
        parquet: bool = True,
        planned_trial_id: int | None = None,
        rates_hz: dict[str, float | None] | None = None,
    ) -> None:
        self.root = Path(root)
        self._q: queue.Queue = queue.Queue(maxsize=max_batches)
        send = blocking_sender(self._q) if lossless else queue_sender(self._q)
        self.sink = BatchingSink(
            send, flush_interval_s=flush_interval_s, max_held_batches=max_batches
        )
        self.writer = RecordingWriter(
            root,
            study=study,
            index=index,
            parquet=parquet,
            planned_trial_id=planned_trial_id,
            rates_hz=rates_hz,
        )
        self._thread = threading.Thread(
            target=writer_loop, args=(self._q, self.writer), name="recorder", daemon=True
        )
        self._thread.start()
        self._closed = False

    def close(self, timeout_s: float = 5.0) -> None:
        if self._closed:
            return
        self._closed = True
        self.sink.drain(timeout_s)
        self._q.put(("close",), timeout=timeout_s)
        self._thread.join(timeout=timeout_s)
