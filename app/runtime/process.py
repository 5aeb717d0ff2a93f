"""The real-time runtime: the core in a process of its own.

::

    console process                 core process (SCHED_FIFO when granted)
    ---------------                 ------------------------------------------
    RuntimeProcessHandle            paced 1 kHz loop: sleep until ~0.3 ms before the
      snapshot()  <---- seqlock ---- tick, spin, Core.tick(now); write the snapshot on
                        shared mem   each new gaze sample and at least every 10 ms
                                     (fixed float layout, qpos included; ~tens of us)
      submit()    ---- mp.Queue ---> drained at the next tick edge
      camera_frame(): renders HERE       |
        from its own MjModel copy        | BatchingSink: a batch per stream per 50 ms,
        with qpos from the snapshot      v put_nowait (dropped + counted when full)
                                    recorder process (nice +5): Arrow IPC + SQLite

Why: a busy Python thread beside a 1 kHz loop in one interpreter gives a p99 period of
6.1 ms here; in its own process the loop holds ~1.0 ms (ARCHITECTURE.md). The core
process never renders (25-30 ms a frame): ``camera_frame()`` renders in the caller's
process with ``frame_renderer_factory()`` (an object with ``render(qpos) -> HxWx3
uint8``), from the qpos of the latest snapshot, so rendering costs the console's time
and never the haptic loop's.

Factories cross the process boundary (``spawn``): ``device_factory`` and
``core_factory`` must be picklable (module-level functions or ``functools.partial``).
This module is the parent's side (the handle and the starters); the loop that runs in
the core process is :mod:`app.runtime.core_process`.
"""

from __future__ import annotations

import contextlib
import dataclasses
import logging
import multiprocessing as mp
import os
import queue
import threading
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from app.devices.base import DeviceSet
from app.runtime import core_process
from app.runtime.api import (
    Command,
    CountAttempt,
    EStop,
    MarkOutcome,
    OperatorInput,
    Rearm,
    ResetTrial,
    SetIntentModel,
    SetOperator,
    SetParams,
    Snapshot,
    StartTrial,
    StopTrial,
    TunableParams,
)
from app.runtime.config import RuntimeConfig
from app.runtime.core import SCENE_RECORD_PERIOD_S, Core
from app.runtime.params import ParamSchema, default_schema
from app.runtime.recorder_process import RECORDER_SLOTS, RecorderWatch, recorder_main
from app.runtime.shm import SnapshotReader, create_block

log = logging.getLogger("app.runtime.process")

NOT_RECORDING = {"alive": False, "recording": False, "dropped_rows": 0, "lag_s": 0.0, "pid": None}

RECORDER_CLOSE_S = 15.0  # how long close() lets the recorder finish its backlog
RECORDER_DEAD_FAULT = "recorder process died: trials from now on are NOT recorded"

COMMAND_TYPES = (
    SetParams,
    StartTrial,
    StopTrial,
    ResetTrial,
    MarkOutcome,
    CountAttempt,
    EStop,
    Rearm,
    OperatorInput,
    SetOperator,
    SetIntentModel,
)


def default_core_factory(
    devices: DeviceSet, *, runtime_config: RuntimeConfig, params: TunableParams, recorder
) -> Core:
    """The team's real controller and gaze pipeline (see :mod:`app.runtime.adapters`)."""
    return Core(devices, runtime_config=runtime_config, params=params, recorder=recorder)


class RuntimeProcessHandle:
    """:class:`~app.runtime.api.RuntimeHandle` of a core running in its own process.

    Thread-safe; nothing here waits on the core process except ``close()``.
    """

    def __init__(self) -> None:  # use start_runtime()
        self._closed = False
        self._lock = threading.Lock()
        self._frame_lock = threading.Lock()
        self._renderer = None
        self._frame_cache: tuple[float, np.ndarray] | None = None
        self.report: dict[str, Any] | None = None

    # filled by start_runtime
    _proc: Any
    _rec_proc: Any
    _reader: SnapshotReader
    _block: Any
    _cmd_q: Any
    _cmd_count: Any
    _stop: Any
    _status: Any
    _rec_q: Any
    _rec_watch: RecorderWatch | None = None
    _result_q: Any
    _params: TunableParams
    _schema: ParamSchema
    _frame_renderer_factory: Callable[[], Any] | None
    _last: Snapshot | None = None
    _dead_snap: tuple[Snapshot, Snapshot] | None = None

    recording_queue_max_batches: int | None = None  # None: not recording

    @property
    def recording(self) -> bool:
        """True when a recorder process writes this runtime's traces."""
        return self._rec_proc is not None

    @property
    def sched_fifo_granted(self) -> bool:
        return bool(self._status[core_process.FIFO])

    @property
    def core_pid(self) -> int:
        return int(self._status[core_process.PID])

    @property
    def core_alive(self) -> bool:
        """Whether the core process is running."""
        return self._proc.is_alive()

    @property
    def recorder_alive(self) -> bool:
        """Whether the recorder process is running (False when not recording)."""
        return self._rec_watch is not None and self._rec_watch.alive

    @property
    def recorder_pid(self) -> int | None:
        return None if self._rec_proc is None else self._rec_proc.pid

    def recorder_health(self, core_t_s: float | None = None) -> dict[str, Any]:
        """``Snapshot.extra["recorder"]``: ``alive``, ``recording``, ``dropped_rows``,
        ``lag_s``, ``pid`` (see :class:`~app.runtime.recorder_process.RecorderWatch`)."""
        if self._rec_watch is None:
            return dict(NOT_RECORDING)
        return self._rec_watch.health(core_t_s)

    @property
    def shm_name(self) -> str:
        """Name of the snapshot block: other processes attach a SnapshotReader to it."""
        return self._block.name

    def ticks(self) -> int:
        return int(self._status[core_process.TICKS])

    def snapshots_published(self) -> int:
        """Snapshots the core process has written to shared memory so far."""
        return int(self._status[core_process.PUBS])

    def reset_loop_stats(self) -> None:
        """Start a fresh measurement window for the report ``close()`` returns (e.g.
        once a benchmark's clients are connected)."""
        self._status[core_process.RESET] += 1

    def snapshot(self) -> Snapshot:
        snap = self._core_snapshot()
        extra = dict(snap.extra or {})
        health = extra["recorder"] = self.recorder_health(snap.t_s)
        faults = snap.faults
        if self._rec_watch is not None and not health["alive"] and not self._closed:
            faults = (*faults, RECORDER_DEAD_FAULT)
        return dataclasses.replace(snap, extra=extra, faults=faults)

    def _core_snapshot(self) -> Snapshot:
        with self._lock:
            snap = self._reader.read() if not self._closed else self._last
            if snap is None:
                snap = self._last
            self._last = snap
        assert snap is not None
        if not self._closed and not self._proc.is_alive():
            if self._dead_snap is None or self._dead_snap[0] is not snap:
                dead = dataclasses.replace(
                    snap, faults=(*snap.faults, "core process is not running"), estop=True
                )
                self._dead_snap = (snap, dead)
            return self._dead_snap[1]
        return snap

    def params(self) -> TunableParams:
        return self._params

    def param_schema(self) -> ParamSchema:
        """Ranges and presets of the running controller config (the core checks every
        update against the same schema)."""
        return self._schema

    def submit(self, command: Command) -> None:
        """Queue ``command`` for the core. A parameter update out of range raises
        :class:`~app.runtime.api.ParamsOutOfRange` and nothing is queued."""
        if not isinstance(command, COMMAND_TYPES):
            raise TypeError(f"not a runtime command: {type(command).__name__}")
        with self._lock:
            if self._closed:
                raise RuntimeError("runtime is closed")
            if isinstance(command, SetParams):
                # the core applies the same update with the same schema, in the same order
                self._params = self._schema.apply(self._params, command.update)
            self._cmd_q.put(command)
            self._cmd_count.value += 1

    def camera_frame(self) -> tuple[float, np.ndarray] | None:
        """The camera's colour image for the latest snapshot, rendered in this process."""
        if self._frame_renderer_factory is None:
            return None
        snap = self.snapshot()
        if snap.qpos is None:
            return None
        with self._frame_lock:
            if self._frame_cache is not None and self._frame_cache[0] == snap.t_s:
                return self._frame_cache
            if self._renderer is None:
                self._renderer = self._frame_renderer_factory()
            # StartTrial(seed) rebuilds the world with a new layout: the renderer follows
            img = self._renderer.render(snap.qpos, scene_seed=(snap.extra or {}).get("scene_seed"))
            self._frame_cache = (snap.t_s, img)
            return self._frame_cache

    def close(self, *, timeout_s: float = 3.0) -> dict[str, Any] | None:
        """Stop the core (zero force, robot holds), then the recorder; release shared
        memory. Bounded (about ``timeout_s`` per process) and idempotent. Returns the
        core's loop report (period p50/p99/max, late fraction, SCHED_FIFO)."""
        with self._lock:
            if self._closed:
                return self.report
            with contextlib.suppress(Exception):
                self._last = self._reader.read()
            self._closed = True
        if self._rec_watch is not None:
            self._rec_watch.stop()
        self._stop.value = 1
        report = None
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            try:
                report = self._result_q.get(timeout=0.05)
                if "error" in report:
                    err = report["error"]
                    report = None
                    log.error("core process error: %s", err)
                    continue
                break
            except queue.Empty:
                if not self._proc.is_alive():
                    with contextlib.suppress(queue.Empty):
                        report = self._result_q.get(timeout=0.2)
                    break
        self._proc.join(timeout=max(0.1, end - time.monotonic()))
        if self._proc.is_alive():
            self._proc.terminate()
            self._proc.join(timeout=1.0)
        if self._proc.is_alive():
            self._proc.kill()
            self._proc.join(timeout=1.0)
        if self._rec_proc is not None:
            with contextlib.suppress(Exception):
                self._rec_q.put(("close",), timeout=1.0)
            # the recorder writes what is queued before it goes (bounded: its backlog)
            self._rec_proc.join(timeout=max(timeout_s, RECORDER_CLOSE_S))
            if self._rec_proc.is_alive():
                log.error("recorder still writing after %.0f s: stopped", RECORDER_CLOSE_S)
                self._rec_proc.terminate()
                self._rec_proc.join(timeout=1.0)
        self._reader.close()
        with contextlib.suppress(Exception):
            self._block.close()
        with contextlib.suppress(FileNotFoundError):
            self._block.unlink()
        for q in (self._cmd_q, self._rec_q, self._result_q):
            if q is not None:
                q.cancel_join_thread()
                q.close()
        self.report = report
        return report

    def __enter__(self) -> RuntimeProcessHandle:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def start_runtime(
    *,
    device_factory: Callable[[], DeviceSet],
    core_factory: Callable[..., Core] = default_core_factory,
    runtime_config: RuntimeConfig | None = None,
    params: TunableParams | None = None,
    param_schema: ParamSchema | None = None,
    record: bool | None = None,
    recording_dir: str | None = None,
    study: str = "default",
    frame_renderer_factory: Callable[[], Any] | None = None,
    max_nq: int = 64,
    start_timeout_s: float = 60.0,
    keep_periods: bool = False,
) -> RuntimeProcessHandle:
    """Start the core process (and the recorder process when recording) and return
    its handle once the first snapshot is published.

    ``device_factory()`` and ``core_factory(devices, runtime_config=, params=,
    recorder=)`` run in the core process; ``param_schema`` is what the core's updates are
    checked with (the same as the core's: default the embedded controller defaults'). The
    system builds all of these from one config (:func:`app.system.runtime.start_runtime`).
    ``frame_renderer_factory()`` gives an object with ``render(qpos, scene_seed=)``.
    ``record`` defaults to
    ``runtime_config.recording.enabled``; traces go to ``recording_dir`` (default
    ``runtime_config.recording.dir``).
    """
    cfg = runtime_config if runtime_config is not None else RuntimeConfig()
    schema = param_schema if param_schema is not None else default_schema()
    params = params if params is not None else schema.initial(cfg.task)
    record = cfg.recording.enabled if record is None else record
    ctx = mp.get_context("spawn")
    h = RuntimeProcessHandle()
    h._params = params
    h._schema = schema
    h._frame_renderer_factory = frame_renderer_factory
    h._block = create_block(max_nq=max_nq)
    h._cmd_q = ctx.Queue()
    h._cmd_count = ctx.RawValue("q", 0)
    h._stop = ctx.RawValue("b", 0)
    h._status = ctx.RawArray("d", core_process.STATUS_SLOTS)
    h._result_q = ctx.Queue()
    # the recorder's bounded queue: a batch that finds it full is dropped and counted
    h.recording_queue_max_batches = cfg.recording.queue_max_batches if record else None
    h._rec_q = ctx.Queue(maxsize=h.recording_queue_max_batches) if record else None
    h._rec_proc = None
    if record:
        root = recording_dir or cfg.recording.dir
        health = ctx.RawArray("d", RECORDER_SLOTS)
        rates_hz = {
            "haptic": cfg.haptic_rate_hz,
            "robot": cfg.robot_rate_hz,
            "gaze": cfg.gaze_rate_hz,  # None: judged by its own spacing (the tracker's rate)
            "scene": 1.0 / SCENE_RECORD_PERIOD_S,
        }
        fifo = cfg.recording.priority if cfg.realtime.priority_enabled else None
        h._rec_proc = ctx.Process(
            target=recorder_main,
            args=(h._rec_q, health, root, study, rates_hz, os.getpid(), fifo),
            name="gazeguide-recorder",
        )
        h._rec_proc.daemon = True
        h._rec_proc.start()
        h._rec_watch = RecorderWatch(
            h._rec_proc,
            h._rec_q,
            health,
            root=root,
            study=study,
            snapshot=h._core_snapshot,
            core_alive=lambda: h.core_alive,
        )
        # recording was asked for: the core starts once the recorder takes batches, so
        # no row is dropped while the recorder is still importing (seconds under load)
        end = time.monotonic() + start_timeout_s
        while not h._rec_watch.ready:
            if not h._rec_proc.is_alive() or time.monotonic() > end:
                code = h._rec_proc.exitcode
                if h._rec_proc.is_alive():
                    h._rec_proc.kill()
                h._rec_proc.join(timeout=1.0)
                h._block.close()
                h._block.unlink()
                raise RuntimeError(f"recorder process failed to start (exit code {code})")
            time.sleep(0.01)
    h._proc = ctx.Process(
        target=core_process.core_main,
        args=(
            device_factory,
            core_factory,
            cfg,
            params,
            h._block.name,
            max_nq,
            h._cmd_q,
            h._cmd_count,
            h._stop,
            h._status,
            h._rec_q,
            h._result_q,
            keep_periods,
        ),
        name="gazeguide-core",
    )
    h._proc.daemon = True
    h._proc.start()
    h._reader = SnapshotReader(h._block.name, max_nq=max_nq)
    end = time.monotonic() + start_timeout_s
    while not h._status[core_process.READY]:
        if h._status[core_process.ERROR] or not h._proc.is_alive():
            err = None
            with contextlib.suppress(queue.Empty):
                err = h._result_q.get(timeout=1.0)
            h.close(timeout_s=1.0)
            raise RuntimeError(f"core process failed to start: {err and err.get('error')}")
        if time.monotonic() > end:
            h.close(timeout_s=1.0)
            raise TimeoutError(f"core process not ready within {start_timeout_s} s")
        time.sleep(0.01)
    h._last = h._reader.read()
    if h._rec_watch is not None:
        h._rec_watch.start()
    return h
