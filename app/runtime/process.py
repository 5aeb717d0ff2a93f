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
                                    recorder process (SCHED_FIFO below the core
                                    when granted): Arrow IPC + SQLite; its health
                                    -> extra["recorder"] (RecorderWatch)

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

A core process that dies is noticed at once (a watch thread waits on its sentinel, and
every ``snapshot()`` asks): the snapshot then shows it dead (see
:func:`app.runtime.core_health.with_core_info`), ``submit()`` raises
:class:`~app.runtime.api.CoreUnavailable`, the trial it left open is marked aborted in
the study index, and ``restart()`` starts a fresh core, e-stopped. The children watch
this process in turn and stop when it dies (:func:`app.runtime.parent_watch.watch_parent`).
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import logging
import multiprocessing as mp
import multiprocessing.connection
import threading
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from app.devices.base import DeviceSet
from app.runtime import core_process
from app.runtime.api import (
    Command,
    CoreUnavailable,
    EStop,
    SetParams,
    Snapshot,
    TunableParams,
)
from app.runtime.camera_frames import SnapshotFrames
from app.runtime.config import RuntimeConfig
from app.runtime.core import SCENE_RECORD_PERIOD_S, Core
from app.runtime.core_health import (
    ENDING,
    OPEN_TRIAL_STATES,
    CoreHealth,
    abort_trial_of_dead_core,
    exit_reason,
    process_ending,
    with_core_info,
)
from app.runtime.core_launch import CoreProcess, RecorderProcess, core_numbered_after
from app.runtime.params import ParamSchema, default_schema
from app.runtime.recorder_process import RECORDER_DEAD_FAULT, RecorderWatch, recorder_rates
from app.runtime.shm import SnapshotReader, create_block
from app.runtime.station_line import StationLine

log = logging.getLogger("app.runtime.process")


def default_core_factory(
    devices: DeviceSet, *, runtime_config: RuntimeConfig, params: TunableParams, recorder
) -> Core:
    """The team's real controller and gaze pipeline (see :mod:`app.runtime.adapters`)."""
    return Core(devices, runtime_config=runtime_config, params=params, recorder=recorder)


class RuntimeProcessHandle:
    """:class:`~app.runtime.api.RuntimeHandle` of a core running in its own process.

    Thread-safe; nothing here waits on the core process except ``close()`` and
    ``restart()``.
    """

    def __init__(self) -> None:  # use start_runtime()
        self._closed = False
        self._health = CoreHealth()
        self._restarting = False
        self._restart_lock = threading.Lock()  # one restart at a time
        self._decorated: tuple[Snapshot, tuple, Snapshot] | None = None
        self._with_health: tuple[Snapshot, tuple, Snapshot] | None = None
        self._lock = threading.Lock()
        self._frames: SnapshotFrames | None = None
        self._watch: threading.Thread | None = None
        self._rec: RecorderProcess | None = None
        self._rec_watch: RecorderWatch | None = None
        self._recording_dir = ""
        self._study = "default"
        self._last: Snapshot | None = None
        self.report: dict[str, Any] | None = None

    # filled by start_runtime
    _ctx: Any
    _core: CoreProcess
    _launch: dict[str, Any]  # what a (re)started core process is given
    _reader: SnapshotReader
    _block: Any
    _params: TunableParams
    _schema: ParamSchema
    _station: StationLine  # the e-stop station's line, the same for every core

    recording_queue_max_batches: int | None = None  # None: not recording

    @property
    def recording(self) -> bool:
        """True when a recorder process writes this runtime's traces."""
        return self._rec is not None

    @property
    def sched_fifo_granted(self) -> bool:
        return bool(self._core.status[core_process.FIFO])

    @property
    def core_pid(self) -> int:
        return int(self._core.status[core_process.PID])

    @property
    def recorder_pid(self) -> int | None:
        return None if self._rec is None else self._rec.proc.pid

    @property
    def core_alive(self) -> bool:
        """Whether the core process is running."""
        return self._core.proc.is_alive()

    def core_info(self) -> dict:
        """``{"alive", "exit_code", "restarts", "reason"}`` (``extra["core"]``)."""
        self._check_core()
        with self._lock:
            return self._health.info()

    @property
    def core_death_noticed_at_s(self) -> float | None:
        """``time.monotonic()`` when this handle noticed the core's death (None: alive)."""
        return self._health.died_at_s

    @property
    def recorder_alive(self) -> bool:
        """Whether the recorder process is running (False when not recording)."""
        return self._rec_watch is not None and self._rec_watch.alive

    def recorder_health(self, core_t_s: float | None = None) -> dict[str, Any]:
        """``Snapshot.extra["recorder"]``: ``alive``, ``recording``, ``dropped_rows``,
        ``lag_s``, ``pid`` (see :class:`~app.runtime.recorder_process.RecorderWatch`)."""
        watch = self._rec_watch
        return RecorderWatch.not_recording() if watch is None else watch.health(core_t_s)

    @property
    def shm_name(self) -> str:
        """Name of the snapshot block: other processes attach a SnapshotReader to it."""
        return self._block.name

    def ticks(self) -> int:
        return int(self._core.status[core_process.TICKS])

    def snapshots_published(self) -> int:
        """Snapshots the core process has written to shared memory so far."""
        return int(self._core.status[core_process.PUBS])

    def reset_loop_stats(self) -> None:
        """Start a fresh measurement window for the report ``close()`` returns (e.g.
        once a benchmark's clients are connected)."""
        self._core.status[core_process.RESET] += 1

    def snapshot(self) -> Snapshot:
        """The latest snapshot with ``extra["core"]``; a dead core's says so (trial
        aborted, zero force, the fault ``core process died: <reason>``). With
        ``extra["recorder"]`` (:meth:`recorder_health`); a dead recorder is a fault.
        The same object while nothing changed: ``snap is last`` tells a poller so."""
        snap = self._core_snapshot()
        health = self.recorder_health(snap.t_s)
        dead = self._rec_watch is not None and not health["alive"] and not self._closed
        memo = self._with_health
        if memo is None or memo[0] is not snap or memo[1] != (health, dead):
            extra = {**(snap.extra or {}), "recorder": health}
            faults = (*snap.faults, RECORDER_DEAD_FAULT) if dead else snap.faults
            new = dataclasses.replace(snap, extra=extra, faults=faults)
            memo = self._with_health = (snap, (health, dead), new)
        return memo[2]

    def _core_snapshot(self) -> Snapshot:
        self._check_core()
        with self._lock:
            snap = self._reader.read() if not self._closed else self._last
            if snap is None:
                snap = self._last
            self._last = snap
            assert snap is not None
            h = self._health
            d = self._decorated
            key = (h.alive, h.restarts, h.reason)
            if d is None or d[0] is not snap or d[1] != key:
                d = (snap, key, with_core_info(snap, h))
                self._decorated = d
            return d[2]

    def params(self) -> TunableParams:
        return self._params

    def param_schema(self) -> ParamSchema:
        """Ranges and presets of the running controller config (the core checks every
        update against the same schema)."""
        return self._schema

    def submit(self, command: Command) -> None:
        """Queue ``command`` for the core. A parameter update out of range raises
        :class:`~app.runtime.api.ParamsOutOfRange` and nothing is queued; a core that
        is not running raises :class:`~app.runtime.api.CoreUnavailable`."""
        if not isinstance(command, Command):  # the union of the command types
            raise TypeError(f"not a runtime command: {type(command).__name__}")
        self._check_core()
        with self._lock:
            if self._closed:
                raise RuntimeError("runtime is closed")
            if self._restarting:
                raise CoreUnavailable("the core is restarting")
            if not self._health.alive:
                raise CoreUnavailable(f"core process died: {self._health.reason}")
            if isinstance(command, SetParams):
                # the core applies the same update with the same schema, in the same order
                self._params = self._schema.apply(self._params, command.update)
            if isinstance(command, EStop):
                # the e-stop line first: the core zeroes the force at its next tick edge,
                # before the queue's feeder thread has even sent the command
                self._core.estop_count.value += 1
            # stamped: a re-arm sent before a station e-stop must not undo it
            self._core.cmd_q.put((command, self._station.requested()))
            self._core.cmd_count.value += 1

    def station_line(self) -> StationLine:
        """The e-stop station's line to every core this handle starts."""
        return self._station

    def camera_frame(self) -> tuple[float, np.ndarray] | None:
        """The camera's colour image for the latest snapshot, rendered in this process."""
        return None if self._frames is None else self._frames.frame(self.snapshot())

    def restart(self, *, timeout_s: float = 60.0) -> None:
        """Start a fresh core process (and recorder, when recording), e-stopped: a
        supervisor re-arms it. A running core is stopped first (zero force, robot
        holds). Raises RuntimeError when the new core does not come up (the snapshot
        says so too)."""
        with self._restart_lock:
            with self._lock:
                if self._closed:
                    raise RuntimeError("runtime is closed")
                self._restarting = True
                if self._health.alive:
                    self._health.died(None, "stopped for a restart")
            try:
                self._core.stop(timeout_s=3.0)
                self._core.close_queues()
                old_rec = self._rec
                if self._rec_watch is not None:
                    # the old recorder closes the dead core's trial, its tail measured
                    if self._last is not None:
                        self._rec_watch.tell_core_died(self._last.t_s)
                    self._rec_watch.stop()
                if old_rec is not None:
                    # The dead core may have left the recorder's queue torn or locked: a
                    # new recorder and queue; the old one closes beside the new start
                    # (the trial it holds open stays aborted, complete = 0).
                    self._rec = self._start_recorder()
                    threading.Thread(
                        target=old_rec.stop,
                        kwargs={"timeout_s": 3.0},
                        name="gazeguide-old-recorder-stop",
                        daemon=True,
                    ).start()
                # the trial numbers go on from the dead core's last one
                last_number = self._last.trial_number if self._last is not None else 0
                self._core = self._start_core(start_estopped=True, after_trial=last_number)
                snap = self._core.wait_ready(timeout_s, self._reader)
                if self._rec_watch is not None:
                    self._rec_watch.start()
            except BaseException as exc:
                with self._lock:
                    self._health.died(None, f"restart failed: {exc}")
                    self._restarting = False
                log.error("core restart failed: %s", exc)
                raise RuntimeError(f"core restart failed: {exc}") from exc
            with self._lock:
                self._last = snap if snap is not None else self._last
                self._health.restarted()
                self._restarting = False
            log.warning("core process restarted (pid %d), e-stopped", self.core_pid)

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
        with self._restart_lock:  # a restart in progress finishes first
            if self._rec_watch is not None:
                self._rec_watch.stop()
            report = self._core.stop(timeout_s=timeout_s)
            if self._rec is not None:
                # it writes what is queued before it goes (bounded by its backlog)
                self._rec.stop(timeout_s=max(timeout_s, RecorderWatch.close_s))
        if self._watch is not None:
            self._watch.join(timeout=1.0)
        self._reader.close()
        with contextlib.suppress(Exception):
            self._block.close()
        with contextlib.suppress(FileNotFoundError):
            self._block.unlink()
        self._core.close_queues()
        self.report = report
        return report

    def __enter__(self) -> RuntimeProcessHandle:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # ---- the core's life ---------------------------------------------------------------

    def _start_core(self, *, start_estopped: bool, after_trial: int = 0) -> CoreProcess:
        rec_q = self._rec.queue if self._rec is not None else None
        launch = self._launch
        if after_trial > 0:
            factory = functools.partial(core_numbered_after, launch["core_factory"], after_trial)
            launch = dict(launch, core_factory=factory)
        return CoreProcess(
            self._ctx,
            launch,
            self._params,
            self._block.name,
            rec_q,
            start_estopped=start_estopped,
            station_line=self._station,
        )

    def _start_recorder(self) -> RecorderProcess:
        """A recorder taking batches (waited for), and its watch (started once the core
        is up: :meth:`RecorderWatch.start`)."""
        assert self.recording_queue_max_batches is not None
        cfg: RuntimeConfig = self._launch["cfg"]
        rec = RecorderProcess(
            self._ctx,
            self.recording_queue_max_batches,
            self._recording_dir,
            self._study,
            rates_hz=recorder_rates(cfg, scene_hz=1.0 / SCENE_RECORD_PERIOD_S),
            fifo_priority=cfg.recording.priority if cfg.realtime.priority_enabled else None,
        )
        rec.wait_ready(timeout_s=60.0)
        self._rec_watch = RecorderWatch(
            rec.proc,
            rec.queue,
            rec.health,
            root=self._recording_dir,
            study=self._study,
            snapshot=self._core_snapshot,
            core_alive=lambda: self.core_alive,
        )
        return rec

    def _check_core(self) -> None:
        """Notice a dead core now (the watch thread does too, within ~50 ms)."""
        core = self._core
        if self._closed or self._restarting or not self._health.alive:
            return
        if not core.proc.is_alive() or process_ending(core.proc.pid):
            self._core_died(core)

    def _core_died(self, core: CoreProcess) -> None:
        """Record the death of ``core`` (once), log it, mark its open trial aborted."""
        error = core.error()
        with self._lock:
            if core is not self._core or not self._health.alive or self._closed:
                return
            if self._restarting:
                return
            code = core.proc.exitcode  # None while the kernel still ends it
            reason = exit_reason(code, error) if code is not None or error else ENDING
            self._health.died(code, reason)
            last = self._reader.read() or self._last
            rec = self._rec
        log.error("core process died: %s (zero force; restart it to go on)", reason)
        if rec is not None and last is not None and last.trial_state in OPEN_TRIAL_STATES:
            threading.Thread(
                target=abort_trial_of_dead_core,
                args=(core.proc, self._recording_dir, self._study, last.trial_number),
                kwargs={"t_s": last.t_s, "settled": rec.settled},
                name="gazeguide-abort-trial",
                daemon=True,
            ).start()

    def _watch_core(self) -> None:
        """Wait on the core process's sentinel: its death is noticed within ~50 ms."""
        while not self._closed:
            core = self._core
            with contextlib.suppress(OSError, ValueError):
                mp.connection.wait([core.proc.sentinel], timeout=0.02)
            self._check_core()  # reaped, or already ending (PF_EXITING)
            h = self._health
            if not h.alive and h.reason == ENDING and not core.proc.is_alive():
                with self._lock:  # reaped now: the real exit code and reason
                    if core is self._core and h.reason == ENDING:
                        h.exited(core.proc.exitcode, exit_reason(core.proc.exitcode))
                log.error("core process ended: %s", h.reason)
            if not h.alive:
                time.sleep(0.02)  # dead (or restarting): nothing to wait on until then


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
    h = RuntimeProcessHandle()
    h._ctx = mp.get_context("spawn")
    h._params = params
    h._schema = schema
    if frame_renderer_factory is not None:
        h._frames = SnapshotFrames(frame_renderer_factory)
    h._launch = {
        "device_factory": device_factory,
        "core_factory": core_factory,
        "cfg": cfg,
        "max_nq": max_nq,
        "keep_periods": keep_periods,
    }
    h._station = StationLine(h._ctx)
    h._block = create_block(max_nq=max_nq)
    h._reader = SnapshotReader(h._block.name, max_nq=max_nq)
    if record:
        h.recording_queue_max_batches = cfg.recording.queue_max_batches
        h._recording_dir = recording_dir or cfg.recording.dir
        h._study = study
        h._rec = h._start_recorder()
    h._core = h._start_core(start_estopped=False)
    try:
        h._last = h._core.wait_ready(start_timeout_s, h._reader)
    except BaseException:
        h.close(timeout_s=1.0)
        raise
    h._watch = threading.Thread(target=h._watch_core, name="gazeguide-core-watch", daemon=True)
    h._watch.start()
    if h._rec_watch is not None:
        h._rec_watch.start()
    return h
