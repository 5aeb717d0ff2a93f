"""The recorder process of the real-time runtime, and the parent's watch over it.

::

    core process --BatchingSink--> mp.Queue --> recorder process
                                                  receive thread: empties the queue's
                                                    pipe at once into a local queue
                                                  writer (main thread): Arrow + SQLite
                                                  health -> shared block (RECORDER_SLOTS)
    parent: RecorderWatch reads the block -> Snapshot.extra["recorder"], log warnings,
            "not recorded" rows while the recorder is dead, core death -> ("core_died")

Why the receive thread: ``mp.Queue.put_nowait`` only hands the batch to a feeder
thread in the core process, which writes it into a 64 KB pipe. While the writer is busy
(a Parquet conversion at trial close, an SQLite commit) the pipe fills and batches wait
in the core process's memory, where a ``kill -9`` of the core loses them (703 ms in
one probe). Emptying the pipe at once keeps them in this process; the loss after a core
kill is then the sink's unflushed buffer (<= ``flush_interval_s``) plus what was in
flight.

The process ends with its parent (:func:`app.runtime.parent_watch.watch_parent`, and a
parent-pid check as a second line): it never outlives the console holding files open.
"""

from __future__ import annotations

import contextlib
import logging
import os
import queue
import signal
import threading
import time
from collections.abc import Callable
from typing import Any

from app.config.logs import configure_logging
from app.runtime.core_process import RECORDER_GRACE_S
from app.runtime.parent_watch import watch_parent
from app.runtime.recorder import RecordingWriter, writer_loop
from app.runtime.study_index import StudyIndex, study_dir, utc_now_iso

log = logging.getLogger("app.runtime.recorder")

NOT_RECORDING = {"alive": False, "recording": False, "dropped_rows": 0, "lag_s": 0.0, "pid": None}
RECORDER_DEAD_FAULT = "recorder process died: trials from now on are NOT recorded"

# Slots of the recorder's health block (a RawArray of RECORDER_SLOTS doubles).
PID, BEAT, DROPPED, LAST_T, HAS_T, BACKLOG, LOSSY, STOPPED = range(8)
RECORDER_SLOTS = 8
LOCAL_QUEUE_MAX = 20_000  # batches held in the recorder process (~3 min of batches)


def recorder_rates(cfg: Any, *, scene_hz: float) -> dict[str, float | None]:
    """The streams' nominal rates for the hole search, from the runtime config (the
    gaze: None, judged by its own spacing, when the tracker sets the rate)."""
    return {
        "haptic": cfg.haptic_rate_hz,
        "robot": cfg.robot_rate_hz,
        "gaze": cfg.gaze_rate_hz,
        "scene": scene_hz,
    }


def _exit_on_signal(signum: int, frame: object) -> None:
    raise SystemExit(0)


def recorder_main(
    rec_q: Any,
    health: Any,
    root: str,
    study: str,
    rates_hz: dict[str, float | None],
    parent_pid: int,
    fifo_priority: int | None = None,
) -> None:
    """The recorder process: receive, write, publish health, until ``("close",)``.
    ``fifo_priority``: ask for SCHED_FIFO at this priority (None: normal priority)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # stopped by a "close" message
    # SIGTERM (terminate()): leave through the writer's close, which marks an open
    # trial incomplete; the batches written so far are on disk already
    signal.signal(signal.SIGTERM, _exit_on_signal)
    local: queue.Queue = queue.Queue(maxsize=LOCAL_QUEUE_MAX)

    def parent_died() -> None:
        time.sleep(RECORDER_GRACE_S)  # the core drains its last rows into the queue first
        local.put(("close",), timeout=5.0)

    watch_parent(parent_died, hard_exit_after_s=10.0 + RECORDER_GRACE_S)
    # No nice: the recorder needs a few % of a core, but beside three browsers on two
    # cores a lowered priority left it seconds behind (and a kill of the core would lose
    # what waited in the core's queue); the core runs SCHED_FIFO when granted anyway.
    configure_logging(process="recorder")
    if fifo_priority is not None:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(fifo_priority))
            log.info("recorder: SCHED_FIFO %d granted", fifo_priority)
        except (PermissionError, OSError, AttributeError) as exc:
            log.warning("recorder: SCHED_FIFO %d refused (%s): normal priority", fifo_priority, exc)
    writer = RecordingWriter(root, study=study, rates_hz=rates_hz)
    lost_here = [0]

    def receive() -> None:
        while True:
            try:
                msg = rec_q.get(timeout=0.5)
            except queue.Empty:
                continue
            except (EOFError, OSError):
                msg = ("close",)
            try:
                local.put_nowait(msg)
            except queue.Full:
                if msg[0] == "rows":  # the writer is minutes behind: shed rows, count them
                    lost_here[0] += len(msg[2])
                    continue
                local.put(msg)
            if msg[0] == "close":
                return

    threading.Thread(target=receive, name="recorder-receive", daemon=True).start()
    health[PID] = os.getpid()  # ready: the parent waits for this before it returns

    def publish(w: RecordingWriter) -> None:
        health[BEAT] = time.monotonic()
        health[DROPPED] = w.dropped_rows
        if w.last_t_s is not None:
            health[LAST_T] = w.last_t_s
            health[HAS_T] = 1.0
        health[BACKLOG] = local.qsize()
        health[LOSSY] = w.trials_lossy

    def parent_gone() -> bool:
        health[BEAT] = time.monotonic()
        return os.getppid() != parent_pid

    try:
        writer_loop(local, writer, stop=parent_gone, after=publish)
    finally:
        health[STOPPED] = 1.0


class RecorderWatch:
    """The parent's view of the recorder process (thread-safe).

    ``health(core_t_s)`` is ``Snapshot.extra["recorder"]``: ``alive``, ``recording``,
    ``dropped_rows``, ``lag_s`` (the core's time minus the newest haptic row the
    recorder has handled), ``pid``, plus ``lossy_trials`` and ``backlog_batches``. A
    thread (``start()``) polls every ``period_s``: it logs a warning when rows drop or
    the recorder dies, writes a ``recorded = 0`` row for every trial that starts while
    the recorder is dead, and tells the recorder when the core died (the open trial is
    then closed as incomplete, its lost tail measured up to the core's last snapshot).
    """

    close_s = 15.0  # how long the handle's close() lets the recorder finish its backlog

    @staticmethod
    def not_recording() -> dict[str, Any]:
        """``extra["recorder"]`` of a runtime that does not record."""
        return dict(NOT_RECORDING)

    def __init__(
        self,
        proc: Any,
        rec_q: Any,
        health: Any,
        *,
        root: str,
        study: str,
        snapshot: Callable[[], Any],
        core_alive: Callable[[], bool],
        period_s: float = 0.05,
    ) -> None:
        self.proc = proc
        self._q = rec_q
        self._health = health
        self._root = root
        self._study = study
        self._snapshot = snapshot
        self._core_alive = core_alive
        self._period_s = period_s
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._warned_dropped = 0
        self._last_drop_warning = 0.0
        self._death_reported = False
        self._core_death_sent = False
        self._last_trial_seen: int | None = None
        self._start_t_s: float | None = None  # the core's time when the watch started
        self.not_recorded_trials: list[int] = []

    @property
    def ready(self) -> bool:
        """The recorder process has built its writer and takes batches."""
        return bool(self._health[PID])

    @property
    def alive(self) -> bool:
        return self.proc.is_alive() and not self._health[STOPPED]

    def health(self, core_t_s: float | None) -> dict[str, Any]:
        h = self._health
        lag = 0.0
        # behind by the core's time since the newest row handled (or since the start,
        # before any row came: a recorder that receives nothing must not look current)
        since = float(h[LAST_T]) if h[HAS_T] else self._start_t_s
        if since is not None and core_t_s is not None:
            lag = max(0.0, float(core_t_s) - since)
        alive = self.alive
        return {
            "alive": alive,
            "recording": alive,
            "dropped_rows": int(h[DROPPED]),
            "lag_s": round(lag, 4),
            "pid": int(h[PID]) or None,
            "lossy_trials": int(h[LOSSY]),
            "backlog_batches": int(h[BACKLOG]),
            "not_recorded_trials": len(self.not_recorded_trials),
        }

    def tell_core_died(self, t_s: float) -> None:
        """Tell the recorder the core died at (or after) core time ``t_s``, once: it
        closes the open trial as incomplete with its lost tail (a restart calls this
        before the old recorder is stopped; the watch thread does it on its own)."""
        if self._core_death_sent or not self.alive:
            return
        self._core_death_sent = True
        with contextlib.suppress(Exception):
            self._q.put(("core_died", t_s, "the core process is not running"), timeout=1.0)

    def start(self) -> None:
        self._start_t_s = self._snapshot().t_s
        self._thread = threading.Thread(target=self._run, name="recorder-watch", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)

    def _run(self) -> None:
        while not self._stop.wait(self._period_s):
            try:
                self.poll()
            except Exception:  # noqa: BLE001 - the watch must outlive one bad poll
                log.exception("recorder watch failed")

    def poll(self) -> None:
        """One look (the thread calls this; tests may call it directly)."""
        core_alive = self._core_alive()  # first: a snapshot read after a death is its last
        snap = self._snapshot()
        dropped = int(self._health[DROPPED])
        now = time.monotonic()
        if dropped > self._warned_dropped and now - self._last_drop_warning >= 5.0:
            log.warning(
                "recorder dropped %d rows (%d in total): the trials concerned are marked "
                "incomplete with what they miss",
                dropped - self._warned_dropped,
                dropped,
            )
            self._warned_dropped, self._last_drop_warning = dropped, now
        if not core_alive:
            self.tell_core_died(snap.t_s)
        if self.alive:
            self._last_trial_seen = snap.trial_number
            return
        if not self._death_reported:
            self._death_reported = True
            log.error(
                "recorder process died (exit code %s): trials from now on are NOT "
                "recorded; the open one is marked incomplete",
                self.proc.exitcode,
            )
            self._mark_open_trial_dead()
        if snap.trial_number != self._last_trial_seen and snap.trial_state != "idle":
            self._last_trial_seen = snap.trial_number
            self._mark_not_recorded(snap)

    def _index(self) -> StudyIndex:
        return StudyIndex(study_dir(self._root, self._study), study=self._study)

    def _mark_open_trial_dead(self) -> None:
        with self._index() as index:
            for row in index.trials("complete = 0 AND closed_t_s IS NULL AND recorded = 1"):
                if row["recording_error"] is None:
                    index.update_trial(
                        row["id"], recording_error="recorder process died during the trial"
                    )

    def _mark_not_recorded(self, snap: Any) -> None:
        with self._index() as index:
            if index.trials("trial_number = ? AND recorded = 1", (int(snap.trial_number),)):
                return  # the recorder opened it before it died (the open trial's mark)
            trial_id = index.insert_trial(
                participant="live",
                task=snap.task,
                assistance=snap.mode,
                intent_adjusted=int(bool(snap.intent_adjusted) and snap.mode != "none"),
                trial_index=int(snap.trial_number),
                simulated=int(bool(snap.simulated)),
                started_at=utc_now_iso(),
                trial_number=int(snap.trial_number),
                recorded=0,
                complete=0,
                recording_error="not recorded: the recorder process had died",
            )
        self.not_recorded_trials.append(trial_id)
        log.error("trial %d runs but is NOT recorded (recorder dead)", snap.trial_number)


def recorder_status(health: dict[str, Any] | None) -> tuple[str, bool] | None:
    """One line on the recorder for the console, and whether it is an alarm (dead, or
    rows dropped); None when the runtime does not record."""
    if not health or not health.get("pid"):
        return None
    dropped = int(health.get("dropped_rows") or 0)
    lag_s = float(health.get("lag_s") or 0.0)
    if not health.get("alive"):
        return f"recorder DEAD: trials are NOT recorded ({dropped} rows dropped)", True
    if dropped:
        return f"recorder DROPPING ROWS: {dropped} lost, lag {lag_s:.2f} s", True
    return f"recorder ok (pid {health['pid']}), lag {lag_s:.2f} s, 0 rows dropped", False
