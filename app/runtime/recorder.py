"""Recording: per-trial traces as Arrow IPC streams, an SQLite index of studies, trials
and events, and a Parquet conversion once a trial closes.

Two halves:

- :class:`BatchingSink` lives in the core (it is the core's ``RecordSink``). It only
  appends rows to lists and, every ``flush_interval_s`` of core time, hands one batch
  per stream to ``send`` (a non-blocking put into a bounded queue). When the writer
  falls behind the batch is dropped and counted, never waited for.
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
import time
from collections import deque
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.ipc as ipc

from app.runtime.columns import GAZE_COLUMNS, HAPTIC_COLUMNS, ROBOT_COLUMNS
from app.runtime.study_index import StudyIndex, study_dir, trace_dir_name, utc_now_iso

log = logging.getLogger("app.runtime.recorder")

_BOOL = {"hold", "button_close", "valid", "fixating", "gripper_cmd_closed", "gripper_closed"}
_BOOL |= {"holding"}
_STR = {"mode", "kind", "who", "detail"}
_LIST = {"qpos"}
EVENT_COLUMNS = ("t_s", "kind", "who", "detail")
SCENE_COLUMNS = ("t_s", "qpos")  # the simulation's joint state (arm, ball, strip), ~30 Hz
STREAMS: dict[str, tuple[str, ...]] = {
    "haptic": HAPTIC_COLUMNS,
    "gaze": GAZE_COLUMNS,
    "robot": ROBOT_COLUMNS,
    "scene": SCENE_COLUMNS,
    "events": EVENT_COLUMNS,
}


def _schema(columns: tuple[str, ...]) -> pa.Schema:
    def typ(c: str) -> pa.DataType:
        if c in _BOOL:
            return pa.bool_()
        if c in _STR:
            return pa.string()
        if c in _LIST:
            return pa.list_(pa.float64())
        return pa.float64()

    return pa.schema([(c, typ(c)) for c in columns])


SCHEMAS = {k: _schema(v) for k, v in STREAMS.items()}


# ---- core side ------------------------------------------------------------------------


class BatchingSink:
    """The core's RecordSink: list appends on the real-time path, a batch per stream
    handed to ``send(message) -> bool`` every ``flush_interval_s`` (False = not taken).

    Row batches are dropped (and counted) when the writer is behind; control messages
    (trial start/close, events) are never dropped: they wait, in order, in a small
    backlog that is retried on every poll, and row batches are not sent past them.
    """

    def __init__(self, send: Callable[[tuple], bool], *, flush_interval_s: float = 0.05):
        self._send = send
        self._interval = flush_interval_s
        self._buf: dict[str, list] = {k: [] for k in STREAMS}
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
        self._control(("trial_start", t_s, trial_number, json.dumps(info, default=str)))

    def trial_closed(self, t_s: float, trial_number: int, outcome: str) -> None:
        self.flush()
        self._control(("trial_close", t_s, trial_number, outcome))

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
                if self._backlog:
                    # a control message is waiting: keep order, keep the rows with it
                    self._backlog.append(("rows", name, rows))
                elif self._send(("rows", name, rows)):
                    self.sent_batches += 1
                else:
                    self.dropped_batches += 1
                    self.dropped_rows += len(rows)
                    self.dropped_rows_by_stream[name] += len(rows)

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
                if len(b) > 10_000:  # writer gone for good: shed rows, never controls
                    kept = deque(m for m in b if m[0] != "rows")
                    self.dropped_batches += len(b) - len(kept)
                    self._backlog = b = kept
                return
            b.popleft()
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


def _blocking_sender(q: Any, timeout_s: float = 30.0) -> Callable[[tuple], bool]:
    """A ``send`` that waits up to ``timeout_s`` for room (headless, simulated time)."""

    def send(msg: tuple) -> bool:
        try:
            q.put(msg, timeout=timeout_s)
            return True
        except queue.Full:
            return False

    return send


# ---- writer side ----------------------------------------------------------------------


class _Stream:
    def __init__(self, path: Path, schema: pa.Schema) -> None:
        self.path = path
        self.schema = schema
        self.file = pa.OSFile(str(path), "wb")  # unbuffered: each batch reaches the OS
        self.writer = ipc.new_stream(self.file, schema)

    def write(self, rows: list[tuple]) -> None:
        cols = list(zip(*rows, strict=True))
        arrays = [pa.array(c, type=f.type) for c, f in zip(cols, self.schema, strict=True)]
        self.writer.write_batch(pa.record_batch(arrays, schema=self.schema))

    def close(self) -> None:
        self.writer.close()
        self.file.close()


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
    """

    def __init__(
        self,
        root: str | Path,
        *,
        study: str = "default",
        parquet: bool = True,
        index: bool = True,
        planned_trial_id: int | None = None,
    ):
        self.root = Path(root)
        self.planned_trial_id = planned_trial_id
        self.study = study
        self.folder = study_dir(self.root, study)
        self.parquet = parquet
        self.index = StudyIndex(self.folder, study=study) if index else None
        self._trial_id: int | None = None
        self._started_t_s: float | None = None
        self._attempts = 0
        self._streams: dict[str, _Stream] = {}
        self.trial_dir: Path | None = None
        self.rows_written = 0

    def handle(self, msg: tuple) -> None:
        kind = msg[0]
        if kind == "rows":
            _, name, rows = msg
            if self._trial_id is not None and name in self._streams:
                self._streams[name].write(rows)
                self.rows_written += len(rows)
        elif kind == "event":
            _, t_s, ek, who, detail = msg
            if ek == "attempt" and self._trial_id is not None:
                self._attempts += 1
            if self.index is not None:
                self.index.add_event(self._trial_id, t_s, ek, who, detail)
        elif kind == "trial_start":
            _, t_s, number, info = msg
            if self._trial_id is not None:
                self._close_trial(None, None, complete=False)
            self._open_trial(t_s, number, info)
        elif kind == "trial_close":
            _, t_s, number, outcome = msg
            if self._trial_id is not None:
                self._close_trial(t_s, outcome, complete=True)
        else:
            raise ValueError(f"unknown recorder message {kind!r}")

    def _open_trial(self, t_s: float, number: int, info: str) -> None:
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
                **dict.fromkeys(("failure_reason", "finished_at"), None),
                trace_dir=rel,
                trial_number=int(number),
                started_t_s=t_s,
                info=info,
                complete=0,
            )
        self.trial_dir = d
        self._streams = {k: _Stream(d / f"{k}.arrows", SCHEMAS[k]) for k in STREAMS}

    def _close_trial(self, t_s: float | None, state: str | None, *, complete: bool) -> None:
        for s in self._streams.values():
            s.close()
        if self.index is not None:
            cols: dict[str, Any] = {"closed_t_s": t_s, "complete": int(complete)}
            if complete:
                # a trial the runtime ran: its result is the runtime's (the supervisor's
                # marks, the attempts counted); a headless runner writes its own (index off)
                outcome = {"succeeded": "success", "failed": "failure"}.get(state, "aborted")
                cols.update(
                    outcome=outcome,
                    success=int(outcome == "success"),
                    failure_reason=None if outcome == "success" else state,
                    time_s=None if self._started_t_s is None else t_s - self._started_t_s,
                    attempts=self._attempts,
                    finished_at=utc_now_iso(),
                )
            self.index.update_trial(self._trial_id, **cols)
        if complete and self.parquet and self.trial_dir is not None:
            try:
                to_parquet(self.trial_dir)
            except Exception as exc:  # noqa: BLE001 - the Arrow streams stay the record
                log.warning("parquet conversion failed for %s: %r", self.trial_dir, exc)
        self._streams, self._trial_id = {}, None

    def close(self) -> None:
        """Close files; an open trial stays ``complete = 0`` (not closed cleanly)."""
        if self._trial_id is not None:
            self._close_trial(None, None, complete=False)
        if self.index is not None:
            self.index.close()


def writer_loop(
    q: Any,
    root: str,
    study: str,
    stop: Callable[[], bool] | None = None,
    *,
    index: bool = True,
    parquet: bool = True,
    planned_trial_id: int | None = None,
) -> None:
    """Drain ``q`` into a RecordingWriter until a ``("close",)`` message."""
    w = RecordingWriter(
        root, study=study, index=index, parquet=parquet, planned_trial_id=planned_trial_id
    )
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
                w.handle(msg)
            except Exception:  # noqa: BLE001 - keep recording the rest
                log.exception("recorder failed on %r", msg[:2])
    finally:
        w.close()


class ThreadRecorder:
    """A BatchingSink plus a writer thread: for headless runs (trial runner, tests).

    Use ``recorder.sink`` as the Core's ``recorder=``; ``close()`` flushes and joins.
    ``lossless``: the sink waits for the writer instead of dropping a batch (for a
    simulated clock, where waiting costs no real time); ``index``/``parquet``: see
    :class:`RecordingWriter`."""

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
    ) -> None:
        self.root = Path(root)
        self._q: queue.Queue = queue.Queue(maxsize=max_batches)
        send = _blocking_sender(self._q) if lossless else queue_sender(self._q)
        self.sink = BatchingSink(send, flush_interval_s=flush_interval_s)
        self._thread = threading.Thread(
            target=writer_loop,
            args=(self._q, str(root), study),
            kwargs={"index": index, "parquet": parquet, "planned_trial_id": planned_trial_id},
            name="recorder",
            daemon=True,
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


# ---- reading --------------------------------------------------------------------------


def read_stream(path: str | Path) -> pa.Table:
    """Every complete batch of an Arrow IPC stream file, also one cut off by a crash."""
    batches = []
    schema = None
    with pa.memory_map(str(path), "r") as src:
        try:
            reader = ipc.open_stream(src)
        except pa.ArrowInvalid:
            return pa.table({})
        schema = reader.schema
        while True:
            try:
                batches.append(reader.read_next_batch())
            except StopIteration:
                break
            except (pa.ArrowInvalid, OSError):  # torn tail after kill -9
                break
    return pa.Table.from_batches(batches, schema=schema)


def read_trial(trial_dir: str | Path) -> dict[str, Any]:
    """pandas DataFrames of a trial's streams (from Parquet if converted)."""
    d = Path(trial_dir)
    out = {}
    for k in STREAMS:
        pq_path, st_path = d / f"{k}.parquet", d / f"{k}.arrows"
        if pq_path.exists():
            import pyarrow.parquet as pq

            out[k] = pq.read_table(pq_path).to_pandas()
        elif st_path.exists():
            out[k] = read_stream(st_path).to_pandas()
    return out


def to_parquet(trial_dir: str | Path) -> list[Path]:
    """Convert a closed trial's Arrow streams to Parquet next to them."""
    import pyarrow.parquet as pq

    d = Path(trial_dir)
    out = []
    for k in STREAMS:
        src = d / f"{k}.arrows"
        if src.exists():
            dst = d / f"{k}.parquet"
            pq.write_table(read_stream(src), dst)
            out.append(dst)
    return out
