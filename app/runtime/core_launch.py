"""Starting and stopping the runtime's child processes, for the handle in
:mod:`app.runtime.process`: :class:`CoreProcess` (one core process with its own command
queue, status block and result queue) and :class:`RecorderProcess` (the recorder with
its bounded queue). Each restart gets fresh ones: a process killed while it held a
queue's lock leaves that queue unusable.
"""

from __future__ import annotations

import contextlib
import logging
import os
import queue
import time
from typing import Any

from app.runtime import core_process, recorder_process
from app.runtime.api import TunableParams
from app.runtime.shm import SnapshotReader

log = logging.getLogger("app.runtime.process")


def close_queues(*queues: Any) -> None:
    """Close ``queues`` without waiting for their feeder threads (never blocks)."""
    for q in queues:
        if q is not None:
            with contextlib.suppress(Exception):
                q.cancel_join_thread()
                q.close()


def core_numbered_after(core_factory: Any, last_trial_number: int, devices: Any, **kw: Any):
    """``core_factory(devices, **kw)`` whose next trial is numbered after
    ``last_trial_number`` (a restarted core goes on from the dead one's numbers, also
    when nothing is recorded). Module-level: it crosses the ``spawn`` boundary."""
    core = core_factory(devices, **kw)
    core.continue_trial_numbers_after(last_trial_number)
    return core


class CoreProcess:
    """One core process (``spawn``), started at once. ``launch``: ``device_factory``,
    ``core_factory``, ``cfg``, ``max_nq``, ``keep_periods``; ``start_estopped``: its
    first tick engages the e-stop (a restarted core waits for a re-arm); ``station_line``:
    the e-stop station's line (:mod:`app.runtime.station_line`), the same for every core."""

    def __init__(
        self,
        ctx: Any,
        launch: dict[str, Any],
        params: TunableParams,
        block_name: str,
        rec_q: Any,
        *,
        start_estopped: bool,
        station_line: Any = None,
    ) -> None:
        self.cmd_q = ctx.Queue()  # (command, station stamp) pairs
        self.cmd_count = ctx.RawValue("q", 0)
        # raised before each EStop is queued: the core reads it every tick (EStopLine)
        self.estop_count = ctx.RawValue("q", 0)
        self.stop_flag = ctx.RawValue("b", 0)
        self.status = ctx.RawArray("d", core_process.STATUS_SLOTS)
        self.result_q = ctx.Queue()
        self.proc = ctx.Process(
            target=core_process.core_main,
            args=(
                launch["device_factory"],
                launch["core_factory"],
                launch["cfg"],
                params,
                block_name,
                launch["max_nq"],
                self.cmd_q,
                self.cmd_count,
                self.stop_flag,
                self.status,
                rec_q,
                self.result_q,
                launch["keep_periods"],
                start_estopped,
                self.estop_count,
                station_line,
            ),
            name="gazeguide-core",
        )
        self.proc.daemon = True
        self.proc.start()

    def error(self) -> str | None:
        """The traceback the core process reported before it ended, if any."""
        with contextlib.suppress(Exception):
            while True:
                msg = self.result_q.get_nowait()
                if isinstance(msg, dict) and "error" in msg:
                    return msg["error"]
        return None

    def wait_ready(self, timeout_s: float, reader: SnapshotReader) -> Any:
        """Until the core published its first snapshot (returned); raises (and stops
        the process) if it fails or takes longer than ``timeout_s``."""
        end = time.monotonic() + timeout_s
        while not self.status[core_process.READY]:
            if self.status[core_process.ERROR] or not self.proc.is_alive():
                err = None
                with contextlib.suppress(queue.Empty):
                    err = self.result_q.get(timeout=1.0)
                self.stop(timeout_s=1.0)
                raise RuntimeError(f"core process failed to start: {err and err.get('error')}")
            if time.monotonic() > end:
                self.stop(timeout_s=1.0)
                raise TimeoutError(f"core process not ready within {timeout_s} s")
            time.sleep(0.01)
        snap = None
        while snap is None and time.monotonic() < end + 1.0:
            snap = reader.read()  # None only while a frame is skipped
        return snap

    def stop(self, *, timeout_s: float) -> dict[str, Any] | None:
        """Ask the core process to stop (it zeroes the force, holds the robot, drains
        its recording); terminate, then kill it if it does not go. Returns its loop
        report (None when it was dead already)."""
        self.stop_flag.value = 1
        report = None
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            try:
                report = self.result_q.get(timeout=0.05)
                if "error" in report:
                    log.error("core process error: %s", report["error"])
                    report = None
                    continue
                break
            except (queue.Empty, OSError, ValueError):
                if not self.proc.is_alive():
                    with contextlib.suppress(queue.Empty, OSError, ValueError):
                        report = self.result_q.get(timeout=0.2)
                    break
        self.proc.join(timeout=max(0.1, end - time.monotonic()))
        for end_it in (self.proc.terminate, self.proc.kill):
            if self.proc.is_alive():
                end_it()
                self.proc.join(timeout=1.0)
        return report

    def close_queues(self) -> None:
        close_queues(self.cmd_q, self.result_q)


class RecorderProcess:
    """The recorder process (:func:`app.runtime.recorder_process.recorder_main`), its
    bounded queue (a batch that finds it full is dropped, and found missing by its
    sequence numbers) and its health block (``health``)."""

    def __init__(
        self,
        ctx: Any,
        max_batches: int,
        root: str,
        study: str,
        *,
        rates_hz: dict[str, float | None] | None = None,
        fifo_priority: int | None = None,
    ) -> None:
        self.queue = ctx.Queue(maxsize=max_batches)
        self.health = ctx.RawArray("d", recorder_process.RECORDER_SLOTS)
        self.proc = ctx.Process(
            target=recorder_process.recorder_main,
            args=(self.queue, self.health, root, study, rates_hz or {}, os.getpid()),
            kwargs={"fifo_priority": fifo_priority},
            name="gazeguide-recorder",
        )
        self.proc.daemon = True
        self.proc.start()

    def wait_ready(self, timeout_s: float) -> None:
        """Until the recorder takes batches (its writer built: seconds under load); a
        core started earlier would have its first rows dropped. Raises if it fails."""
        end = time.monotonic() + timeout_s
        while not self.health[recorder_process.PID]:
            if not self.proc.is_alive() or time.monotonic() > end:
                code = self.proc.exitcode
                self.stop(timeout_s=1.0)
                raise RuntimeError(f"recorder process failed to start (exit code {code})")
            time.sleep(0.01)

    def settled(self) -> bool:
        """True once its queue is empty (what the core sent is in the recorder's hands)."""
        try:
            # nothing in the queue, nor waiting in the recorder's own hands
            return self.queue.qsize() == 0 and not self.health[recorder_process.BACKLOG]
        except (NotImplementedError, OSError, ValueError):
            return True

    def stop(self, *, timeout_s: float) -> None:
        """Ask it to close (after what is queued), wait, terminate if it does not go."""
        with contextlib.suppress(Exception):
            self.queue.put(("close",), timeout=1.0)
        self.proc.join(timeout=timeout_s)
        if self.proc.is_alive():
            self.proc.terminate()
            self.proc.join(timeout=1.0)
        close_queues(self.queue)
