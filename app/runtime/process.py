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
"""

from __future__ import annotations

import contextlib
import dataclasses
import gc
import logging
import multiprocessing as mp
import os
import queue
import signal
import threading
import time
import traceback
import warnings
from array import array
from collections.abc import Callable
from typing import Any

import numpy as np

from app.devices.base import DeviceSet
from app.runtime.api import (
    Command,
    CountAttempt,
    EStop,
    LoopStats,
    MarkOutcome,
    OperatorInput,
    Rearm,
    ResetTrial,
    SetOperator,
    SetParams,
    Snapshot,
    StartTrial,
    StopTrial,
    TunableParams,
)
from app.runtime.config import RealtimeConfig, RuntimeConfig
from app.runtime.core import Core, device_clock
from app.runtime.recorder import BatchingSink, queue_sender, writer_loop
from app.runtime.shm import SnapshotReader, SnapshotWriter, create_block

log = logging.getLogger("app.runtime.process")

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
)
# status block (RawArray of doubles) written by the core process
_READY, _FIFO, _ERROR, _TICKS, _LATE, _PID, _RESET, _PUBS = range(8)
_MAX_PERIODS = 600_000  # 10 min at 1 kHz kept for the final report


def drain_commands(cmd_q: Any, submit: Callable[[Any], None], *, seen: int, announced: int) -> int:
    """Hand the commands the parent announced (``announced`` counted, ``seen`` taken) to
    ``submit`` without ever blocking the real-time loop: a command announced but not yet
    through the queue's pipe (``get_nowait`` -> Empty) is picked up next tick.
    Returns the new ``seen``."""
    while seen < announced:
        try:
            cmd = cmd_q.get_nowait()
        except queue.Empty:
            break
        submit(cmd)
        seen += 1
    return seen


def default_core_factory(
    devices: DeviceSet, *, runtime_config: RuntimeConfig, params: TunableParams, recorder
) -> Core:
    """The team's real controller and gaze pipeline (see :mod:`app.runtime.adapters`)."""
    return Core(devices, runtime_config=runtime_config, params=params, recorder=recorder)


def try_realtime(rt: RealtimeConfig) -> tuple[bool, str]:
    """Ask for SCHED_FIFO (and CPU affinity). Returns (granted, message); never raises."""
    msgs = []
    granted = False
    if rt.cpu_affinity:
        try:
            os.sched_setaffinity(0, set(rt.cpu_affinity))
            msgs.append(f"affinity {sorted(rt.cpu_affinity)}")
        except (OSError, AttributeError) as exc:
            msgs.append(f"affinity refused ({exc})")
    if rt.priority_enabled:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(rt.priority))
            granted = True
            msgs.append(f"SCHED_FIFO {rt.priority} granted")
        except (PermissionError, OSError, AttributeError) as exc:
            msgs.append(
                f"SCHED_FIFO refused ({exc}): the haptic loop runs at normal priority and may "
                "miss ticks under load (needs root or CAP_SYS_NICE)"
            )
    else:
        msgs.append("real-time priority disabled in the config")
    return granted, "; ".join(msgs)


def _publish_summary(build_s: array, write_s: array, window_s: float) -> dict[str, Any]:
    """Cost of publishing in the core process: building the Snapshot and writing it into
    shared memory (us), and how often it happened."""
    if not build_s:
        return {"publishes": 0}
    b = np.frombuffer(build_s, dtype=np.float64) * 1e6
    w = np.frombuffer(write_s, dtype=np.float64) * 1e6
    return {
        "publishes": int(b.size),
        "publish_hz": float(b.size / window_s) if window_s > 0 else float("nan"),
        "snapshot_build_p50_us": float(np.percentile(b, 50)),
        "snapshot_build_p99_us": float(np.percentile(b, 99)),
        "shm_write_p50_us": float(np.percentile(w, 50)),
        "shm_write_p99_us": float(np.percentile(w, 99)),
        "shm_write_max_us": float(w.max()),
    }


def _period_summary(periods: array, period_s: float) -> dict[str, Any]:
    if not periods:
        return {"ticks": 0}
    a = np.frombuffer(periods, dtype=np.float64)
    return {
        "ticks": int(a.size + 1),
        "period_p50_ms": float(np.percentile(a, 50) * 1e3),
        "period_p99_ms": float(np.percentile(a, 99) * 1e3),
        "period_max_ms": float(a.max() * 1e3),
        "late_fraction": float(np.mean(a > 2.0 * period_s)),  # later than 2 ms at 1 kHz
    }


def _core_main(
    device_factory,
    core_factory,
    cfg: RuntimeConfig,
    params: TunableParams,
    shm_name: str,
    max_nq: int,
    cmd_q,
    cmd_count,
    stop_flag,
    status,
    rec_q,
    result_q,
    keep_periods: bool,
) -> None:
    # Ctrl-C goes to the whole process group: the parent decides when the core stops.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    logging.basicConfig(level=logging.INFO, format="[core %(levelname)s] %(message)s")
    status[_PID] = os.getpid()
    parent_pid = os.getppid()
    granted, msg = try_realtime(cfg.realtime)
    status[_FIFO] = 1.0 if granted else 0.0
    if granted:
        log.info(msg)
    else:
        warnings.warn(msg, RuntimeWarning, stacklevel=1)
        log.warning(msg)
    core = None
    writer = None
    periods = array("d")
    pub_build_s, pub_write_s = array("d"), array("d")  # publishing cost, this window
    window_t0 = time.monotonic()
    try:
        devices = device_factory()
        for d in devices.all():
            if not d.is_connected:
                d.connect()
        sink = None
        if rec_q is not None:
            sink = BatchingSink(
                queue_sender(rec_q), flush_interval_s=cfg.recording.flush_interval_s
            )
        core = core_factory(devices, runtime_config=cfg, params=params, recorder=sink)
        clock = device_clock(devices)
        writer = SnapshotWriter(name=shm_name, max_nq=max_nq)
        writer.write(core.snapshot())
        # Everything built so far (MuJoCo model, modules) is long-lived: move it out of
        # the collector's sight so a full collection never walks it mid-loop.
        gc.collect()
        gc.freeze()
        status[_READY] = 1.0

        period = 1.0 / cfg.haptic_rate_hz
        spin = cfg.realtime.spin_s
        pub_period = 1.0 / cfg.publish_rate_hz
        on_gaze = cfg.publish_on_gaze
        gaze_seen = core.gaze_samples_processed
        mono = time.monotonic
        seen = 0
        reset_seen = status[_RESET]
        late = 0
        ticks = 0
        pubs = 0  # snapshots written (a counter the tests compare with gaze samples)
        next_t = mono() + period
        next_pub = next_t
        last = None
        wall_stats = LoopStats("haptic_wall", cfg.haptic_rate_hz, 0.0, 0.0, 0)
        next_stats = next_t + 0.5
        while not stop_flag.value:
            delay = next_t - mono() - spin
            if delay > 0:
                time.sleep(delay)
            while mono() < next_t:
                pass
            t = mono()
            if last is not None:
                p = t - last
                if len(periods) < _MAX_PERIODS:
                    periods.append(p)
                if p > 2.0 * period:
                    late += 1
            last = t
            if status[_RESET] != reset_seen:  # the parent asked for a fresh window
                reset_seen = status[_RESET]
                del periods[:]
                del pub_build_s[:]
                del pub_write_s[:]
                window_t0 = t
                late = 0
                last = None
            seen = drain_commands(cmd_q, core.submit, seen=seen, announced=cmd_count.value)
            core.tick(clock())
            ticks += 1
            if ticks % 200 == 0 and os.getppid() != parent_pid:
                log.error("console process gone: stopping the core (zero force, robot holds)")
                break
            # Publish on a new gaze sample (the console's gaze marker is what lags most)
            # and at least every pub_period; at most once per tick.
            gaze_new = on_gaze and core.gaze_samples_processed != gaze_seen
            if gaze_new or t >= next_pub:
                gaze_seen = core.gaze_samples_processed
                if t >= next_stats and len(periods) > 10:
                    recent = sorted(periods[-2000:])
                    mean = sum(recent) / len(recent)
                    wall_stats = LoopStats(
                        "haptic_wall",
                        cfg.haptic_rate_hz,
                        1.0 / mean,
                        recent[int(0.99 * (len(recent) - 1))] * 1e3,
                        late,
                    )
                    next_stats = t + 0.5
                t0 = mono()
                snap = core.snapshot()
                snap = dataclasses.replace(snap, loops=(*snap.loops, wall_stats))
                t1 = mono()
                writer.write(snap)
                pubs += 1
                if len(pub_build_s) < _MAX_PERIODS:
                    pub_build_s.append(t1 - t0)
                    pub_write_s.append(mono() - t1)
                status[_TICKS], status[_LATE], status[_PUBS] = ticks, late, pubs
                if t >= next_pub:
                    next_pub += pub_period
                    if t - next_pub > pub_period:
                        next_pub = t + pub_period
            next_t += period
            if mono() - next_t > period:
                # Missed whole ticks (CPU taken away): skip them rather than burst through
                # them; the periods above already counted the late tick.
                next_t = mono() + period
        status[_TICKS], status[_LATE] = ticks, late
    except BaseException:  # noqa: BLE001 - report to the parent, then safe stop
        status[_ERROR] = 1.0
        tb = traceback.format_exc()
        log.error("core process failed:\n%s", tb)
        with contextlib.suppress(Exception):
            result_q.put_nowait({"error": tb})
    finally:
        if core is not None:
            core.safe_stop()
            if core._recorder is not None:  # noqa: SLF001
                with contextlib.suppress(Exception):
                    core._recorder.drain(2.0)  # noqa: SLF001
            if writer is not None:
                with contextlib.suppress(Exception):
                    writer.write(core.snapshot())
            with contextlib.suppress(Exception):
                for d in core.devices.all():
                    d.close()
        if writer is not None:
            writer.close()
        summary = _period_summary(periods, 1.0 / cfg.haptic_rate_hz)
        summary.update(_publish_summary(pub_build_s, pub_write_s, time.monotonic() - window_t0))
        summary["sched_fifo"] = bool(granted)
        summary["realtime_message"] = msg
        if keep_periods:
            summary["periods_s"] = periods.tobytes()
        with contextlib.suppress(Exception):
            result_q.put(summary, timeout=2.0)


def _recorder_main(rec_q, root: str, study: str) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # stopped by a "close" message
    with contextlib.suppress(OSError):
        os.nice(5)  # below the core and the console
    logging.basicConfig(level=logging.INFO, format="[recorder %(levelname)s] %(message)s")
    writer_loop(rec_q, root, study)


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
    _result_q: Any
    _params: TunableParams
    _frame_renderer_factory: Callable[[], Any] | None
    _last: Snapshot | None = None
    _dead_snap: tuple[Snapshot, Snapshot] | None = None

    @property
    def sched_fifo_granted(self) -> bool:
        return bool(self._status[_FIFO])

    @property
    def core_pid(self) -> int:
        return int(self._status[_PID])

    @property
    def shm_name(self) -> str:
        """Name of the snapshot block: other processes attach a SnapshotReader to it."""
        return self._block.name

    def ticks(self) -> int:
        return int(self._status[_TICKS])

    def snapshots_published(self) -> int:
        """Snapshots the core process has written to shared memory so far."""
        return int(self._status[_PUBS])

    def reset_loop_stats(self) -> None:
        """Start a fresh measurement window for the report ``close()`` returns (e.g.
        once a benchmark's clients are connected)."""
        self._status[_RESET] += 1

    def snapshot(self) -> Snapshot:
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

    def submit(self, command: Command) -> None:
        if not isinstance(command, COMMAND_TYPES):
            raise TypeError(f"not a runtime command: {type(command).__name__}")
        with self._lock:
            if self._closed:
                raise RuntimeError("runtime is closed")
            if isinstance(command, SetParams):
                # the core applies the same validated update in the same order
                self._params = command.update.apply_to(self._params)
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
            seed = (snap.extra or {}).get("scene_seed")
            r = self._renderer
            if seed is not None and hasattr(r, "set_seed") and getattr(r, "seed", seed) != seed:
                r.set_seed(seed)  # StartTrial(seed) rebuilt the world with a new layout
            img = r.render(snap.qpos)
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
            self._rec_proc.join(timeout=timeout_s)
            if self._rec_proc.is_alive():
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
    recorder=)`` run in the core process. ``record`` defaults to
    ``runtime_config.recording.enabled``; traces go to ``recording_dir`` (default
    ``runtime_config.recording.dir``).
    """
    cfg = runtime_config if runtime_config is not None else RuntimeConfig()
    params = params if params is not None else TunableParams()
    record = cfg.recording.enabled if record is None else record
    ctx = mp.get_context("spawn")
    h = RuntimeProcessHandle()
    h._params = params
    h._frame_renderer_factory = frame_renderer_factory
    h._block = create_block(max_nq=max_nq)
    h._cmd_q = ctx.Queue()
    h._cmd_count = ctx.RawValue("q", 0)
    h._stop = ctx.RawValue("b", 0)
    h._status = ctx.RawArray("d", 8)
    h._result_q = ctx.Queue()
    h._rec_q = ctx.Queue(maxsize=cfg.recording.queue_max_batches) if record else None
    h._rec_proc = None
    if record:
        root = recording_dir or cfg.recording.dir
        h._rec_proc = ctx.Process(
            target=_recorder_main, args=(h._rec_q, root, study), name="gazeguide-recorder"
        )
        h._rec_proc.daemon = True
        h._rec_proc.start()
    h._proc = ctx.Process(
        target=_core_main,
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
    while not h._status[_READY]:
        if h._status[_ERROR] or not h._proc.is_alive():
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
    return h


def start_demo_runtime(
    *,
    task: str = "grasping",
    seed: int = 0,
    runtime_config: RuntimeConfig | None = None,
    record: bool | None = None,
    recording_dir: str | None = None,
    **kw: Any,
) -> RuntimeProcessHandle:
    """The whole simulated system (SIMULATION) in the real-time process: MuJoCo world of
    ``task`` with seed ``seed``, simulated eye and operator, the task's preset boundary,
    the camera image rendered console-side. Used by ``gazeguide demo``."""
    import functools

    from app.runtime.sim_setup import (
        SimFrameRenderer,
        sim_core_factory,
        sim_device_factory,
        task_params,
    )

    return start_runtime(
        device_factory=functools.partial(sim_device_factory, task, seed),
        core_factory=sim_core_factory,
        runtime_config=runtime_config,
        params=task_params(task),
        record=record,
        recording_dir=recording_dir,
        frame_renderer_factory=functools.partial(SimFrameRenderer, task, seed),
        **kw,
    )


def start_runtime_from_config(
    path: str | None = None, *, overrides: list[str] | tuple[str, ...] = ()
) -> RuntimeProcessHandle:
    """Start the runtime a config file describes (``configs/runtime.yaml`` shape:
    rates, watchdogs, recording, ``devices: {type: sim|fake, ...}``). A bad value raises
    :class:`~app.config.base.ConfigError` naming the key. Used by ``gazeguide serve``."""
    from app.runtime.config import load_runtime_config

    cfg = load_runtime_config(path, overrides or ())
    dev = cfg.devices
    if dev.type == "sim":
        return start_demo_runtime(task=dev.task, seed=dev.seed, runtime_config=cfg, study=cfg.study)
    from app.runtime.fakes import fake_core_factory, fake_device_factory

    return start_runtime(
        device_factory=fake_device_factory,
        core_factory=fake_core_factory,
        runtime_config=cfg,
        study=cfg.study,
    )
