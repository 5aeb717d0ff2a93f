"""The core process's side of :mod:`app.runtime.process`: build the devices and the
core, ask for real-time priority, run the paced 1 kHz loop (sleep until ~0.3 ms before
the tick, then spin), drain commands at tick edges, publish snapshots into shared
memory, and report the loop's periods when stopped. (The recorder process's main is
:mod:`app.runtime.recorder_process`.)

Everything here runs in a child process started with ``spawn``; the parent's handle
talks to it only through the queues, the status block and the snapshot block. Each
child watches its parent (:mod:`app.runtime.parent_watch`): when the console process
dies, the core stops (zero force, robot holds, recording drained) and the recorder closes after
it, so no orphan keeps the shared memory.
"""

from __future__ import annotations

import contextlib
import dataclasses
import gc
import logging
import os
import queue
import signal
import time
import traceback
import warnings
from collections.abc import Callable
from typing import Any

import numpy as np

from app.config.logs import configure_logging
from app.runtime.api import EStop, LoopStats, Rearm, TunableParams
from app.runtime.clock import FirstSamples, RollingPeriods
from app.runtime.config import RealtimeConfig, RuntimeConfig
from app.runtime.parent_watch import watch_parent
from app.runtime.recording_sink import BatchingSink, queue_sender
from app.runtime.shm import SnapshotWriter
from app.runtime.sim_link import device_clock
from app.runtime.station_line import StationLine, StationLineReader

log = logging.getLogger("app.runtime.process")

# Slots of the status block (a RawArray of STATUS_SLOTS doubles) the core process writes.
READY, FIFO, ERROR, TICKS, LATE, PID, RESET, PUBS = range(8)
STATUS_SLOTS = 8
MAX_PERIODS = 600_000  # 10 min at 1 kHz kept for the final report
MAX_PUBLISH_FAILURES = 100  # in a row (~1 s of a stale console): then the core stops
WALL_WINDOW = 2000  # periods behind the live haptic_wall rate and p99 (~2 s at 1 kHz)
CORE_GRACE_S = 5.0  # a core whose parent died and that did not stop by then is ended
RECORDER_GRACE_S = 3.0  # the recorder waits this for the core's last rows, then closes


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


class EStopLine:
    """The core's side of the e-stop line: a shared counter (``RawValue("q")``) that the
    console's handle raises, under its submit lock, right before it queues an
    :class:`EStop` (:meth:`app.runtime.process.RuntimeProcessHandle.submit`). The loop
    reads it at every tick edge, so an e-stop zeroes the force at the next tick
    whatever is queued before it and however long the console's queue feeder thread
    waits for its interpreter -- no other command can queue in front of it (issue #12).

    Order stays what the console sent: a :class:`Rearm` that comes through the queue
    while an e-stop signalled on the line has not come through yet was sent *before*
    that e-stop (one lock orders both), so it is superseded and dropped
    (:meth:`admit`); without that, a re-arm sent just before an e-stop could undo it
    for the few ticks until the e-stop's own command arrives."""

    def __init__(self, counter: Any) -> None:
        self._counter = counter
        self.signalled = 0  # e-stops seen on the line
        self.queued = 0  # EStop commands that came through the queue
        self.dropped_rearms = 0

    def poll(self) -> bool:
        """True when an e-stop was signalled since the last poll."""
        if self._counter is None:
            return False
        value = int(self._counter.value)
        if value == self.signalled:
            return False
        self.signalled = value
        return True

    def admit(self, cmd: Any) -> bool:
        """Whether ``cmd`` from the queue goes on to the core (False: a superseded re-arm)."""
        if isinstance(cmd, EStop):
            self.queued += 1
        elif isinstance(cmd, Rearm) and self.queued < self.signalled:
            self.dropped_rearms += 1
            log.warning("a re-arm sent before a later e-stop was dropped: the e-stop stands")
            return False
        return True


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
                f"SCHED_FIFO {rt.priority} refused ({exc}): the haptic loop runs at normal "
                "priority and may miss ticks under load (needs root or CAP_SYS_NICE)"
            )
    else:
        msgs.append("real-time priority disabled in the config")
    return granted, "; ".join(msgs)


def _publish_summary(
    build_s: FirstSamples, write_s: FirstSamples, window_s: float
) -> dict[str, Any]:
    """Cost of publishing in the core process: building the Snapshot and writing it into
    shared memory (us), and how often it happened."""
    if not build_s:
        return {"publishes": 0}
    b = np.frombuffer(build_s.values(), dtype=np.float64) * 1e6
    w = np.frombuffer(write_s.values(), dtype=np.float64) * 1e6
    return {
        "publishes": int(b.size),
        "publish_hz": float(b.size / window_s) if window_s > 0 else float("nan"),
        "snapshot_build_p50_us": float(np.percentile(b, 50)),
        "snapshot_build_p99_us": float(np.percentile(b, 99)),
        "shm_write_p50_us": float(np.percentile(w, 50)),
        "shm_write_p99_us": float(np.percentile(w, 99)),
        "shm_write_max_us": float(w.max()),
    }


def _period_summary(periods: FirstSamples, period_s: float) -> dict[str, Any]:
    if not periods:
        return {"ticks": 0}
    a = np.frombuffer(periods.values(), dtype=np.float64)
    return {
        "ticks": int(a.size + 1),
        "period_p50_ms": float(np.percentile(a, 50) * 1e3),
        "period_p99_ms": float(np.percentile(a, 99) * 1e3),
        "period_max_ms": float(a.max() * 1e3),
        "late_fraction": float(np.mean(a > 2.0 * period_s)),  # later than 2 ms at 1 kHz
    }


def core_main(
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
    start_estopped: bool = False,
    estop_count: Any = None,
    station_line: StationLine | None = None,
) -> None:
    # Ctrl-C goes to the whole process group: the parent decides when the core stops.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    configure_logging(process="core")
    status[PID] = os.getpid()
    parent_pid = os.getppid()

    def parent_died() -> None:
        stop_flag.value = 1  # the loop ends at the next tick: zero force, robot holds

    watch_parent(parent_died, hard_exit_after_s=CORE_GRACE_S)
    granted, msg = try_realtime(cfg.realtime)
    status[FIFO] = 1.0 if granted else 0.0
    if granted:
        log.info(msg)
    else:
        warnings.warn(msg, RuntimeWarning, stacklevel=1)
        log.warning(msg)
    core = None
    writer = None
    # allocated whole now: the core's memory stays flat however long it runs
    periods = FirstSamples(MAX_PERIODS)
    pub_build_s, pub_write_s = FirstSamples(MAX_PERIODS), FirstSamples(MAX_PERIODS)
    window_t0 = time.monotonic()
    try:
        devices = device_factory()
        for d in devices.all():
            if not d.is_connected:
                d.connect()
        sink = None
        if rec_q is not None:
            sink = BatchingSink(
                queue_sender(rec_q),
                flush_interval_s=cfg.recording.flush_interval_s,
                max_held_batches=cfg.recording.queue_max_batches,
            )
        core = core_factory(devices, runtime_config=cfg, params=params, recorder=sink)
        clock = device_clock(devices)
        if start_estopped:
            # a restarted core: its first tick engages the e-stop, before any force
            core.submit(EStop(who="core restart"))
            core.tick(clock())
        writer = SnapshotWriter(name=shm_name, max_nq=max_nq)
        writer.write(core.snapshot())
        # Everything built so far (MuJoCo model, modules) is long-lived: move it out of
        # the collector's sight so a full collection never walks it mid-loop.
        gc.collect()
        gc.freeze()
        status[READY] = 1.0

        period = 1.0 / cfg.haptic_rate_hz
        spin = cfg.realtime.spin_s
        pub_period = 1.0 / cfg.publish_rate_hz
        on_gaze = cfg.publish_on_gaze
        gaze_seen = core.gaze_samples_processed
        mono = time.monotonic
        seen = 0
        estop_line = EStopLine(estop_count)
        station = StationLineReader(station_line)

        def take(item: tuple[Any, int]) -> None:
            cmd, station_stamp = item  # the handle's stamp: station e-stops before it
            if isinstance(cmd, Rearm) and not station.admits_rearm(station_stamp):
                log.warning("a re-arm sent before a station e-stop was dropped")
                return
            if estop_line.admit(cmd):
                core.submit(cmd)

        reset_seen = status[RESET]
        late = 0
        ticks = 0
        pubs = 0  # snapshots written (a counter the tests compare with gaze samples)
        next_t = mono() + period
        next_pub = next_t
        last = None
        wall_stats = LoopStats("haptic_wall", cfg.haptic_rate_hz, 0.0, 0.0, 0)
        wall = RollingPeriods(WALL_WINDOW)  # the live figures: always the latest window
        publish_failures = 0  # in a row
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
                wall.add(p)
                periods.append(p)
                if p > 2.0 * period:
                    late += 1
            last = t
            if status[RESET] != reset_seen:  # the parent asked for a fresh window
                reset_seen = status[RESET]
                periods.clear()
                pub_build_s.clear()
                pub_write_s.clear()
                window_t0 = t
                late = 0
                last = None
            estop_signalled = estop_line.poll()
            if estop_signalled:
                core.estop_now("the e-stop line")  # before anything queued is applied
            estop_signalled |= station.engage(core)
            seen = drain_commands(cmd_q, take, seen=seen, announced=cmd_count.value)
            core.tick(clock())
            station.ack_if_holding(core)
            ticks += 1
            if ticks % 200 == 0 and os.getppid() != parent_pid:
                log.error("console process gone: stopping the core (zero force, robot holds)")
                break
            # Publish on a new gaze sample (the console's gaze marker is what lags most)
            # and at least every pub_period; at most once per tick.
            gaze_new = on_gaze and core.gaze_samples_processed != gaze_seen
            if gaze_new or t >= next_pub or estop_signalled:  # zero force shown at once
                gaze_seen = core.gaze_samples_processed
                if t >= next_stats and len(wall) > 10:
                    hz, p99_ms = wall.rate_and_p99()
                    wall_stats = LoopStats("haptic_wall", cfg.haptic_rate_hz, hz, p99_ms, late)
                    next_stats = t + 0.5
                t0 = mono()
                try:
                    snap = core.snapshot()
                    snap = dataclasses.replace(snap, loops=(*snap.loops, wall_stats))
                    t1 = mono()
                    writer.write(snap)
                    publish_failures = 0
                except Exception as exc:  # noqa: BLE001 - the e-stop must keep working
                    publish_failures += 1
                    if publish_failures == 1:
                        log.error("snapshot publish failed: %r", exc)
                    if publish_failures >= MAX_PUBLISH_FAILURES:
                        raise  # the console shows a dead core with this reason
                    t1 = mono()
                pubs += 1
                pub_build_s.append(t1 - t0)  # publishing cost, this window
                pub_write_s.append(mono() - t1)
                status[TICKS], status[LATE], status[PUBS] = ticks, late, pubs
                if t >= next_pub:
                    next_pub += pub_period
                    if t - next_pub > pub_period:
                        next_pub = t + pub_period
            next_t += period
            if mono() - next_t > period:
                # Missed whole ticks (CPU taken away): skip them rather than burst through
                # them; the periods above already counted the late tick.
                next_t = mono() + period
        status[TICKS], status[LATE] = ticks, late
    except BaseException:  # noqa: BLE001 - report to the parent, then safe stop
        status[ERROR] = 1.0
        tb = traceback.format_exc()
        log.error("core process failed:\n%s", tb)
        with contextlib.suppress(Exception):
            result_q.put_nowait({"error": tb})
    finally:
        if core is not None:
            core.safe_stop()
            if core.recorder is not None:
                with contextlib.suppress(Exception):
                    core.recorder.drain(2.0)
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
        # what this loop ran with (the system config's runtime section, as received)
        summary["loop_settings"] = {
            "haptic_rate_hz": cfg.haptic_rate_hz,
            "spin_s": cfg.realtime.spin_s,
            "publish_rate_hz": cfg.publish_rate_hz,
            "publish_on_gaze": cfg.publish_on_gaze,
            "recording_flush_interval_s": cfg.recording.flush_interval_s if rec_q else None,
        }
        if keep_periods:
            summary["periods_s"] = periods.tobytes()
        with contextlib.suppress(Exception):
            result_q.put(summary, timeout=2.0)
