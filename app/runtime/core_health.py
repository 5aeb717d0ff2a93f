"""What the console side knows and shows about the core process's life: alive or dead,
why it died, how often it was restarted (``Snapshot.extra["core"]``), the snapshot a
dead core gets (trial aborted, zero force, the fault ``core process died: <reason>``),
and the trial row it leaves open in the study index, marked aborted.

Used by the process handle (:mod:`app.runtime.process`); nothing here touches the core
process itself.
"""

from __future__ import annotations

import dataclasses
import logging
import signal
import time
from collections.abc import Callable
from pathlib import Path

from app.runtime.api import LoopStats, Snapshot
from app.runtime.study_index import StudyIndex, study_dir, utc_now_iso

log = logging.getLogger("app.runtime.process")

ZERO3 = (0.0, 0.0, 0.0)
OPEN_TRIAL_STATES = ("running", "paused")
DIED = "core process died"
ENDING = "ending (exit code pending)"
PF_EXITING = 0x4  # Linux task flag: the process has begun to exit


def process_ending(pid: int | None) -> bool:
    """True once Linux has begun ending ``pid`` (``kill -9``, or any exit): its task
    flags say PF_EXITING, or it is a zombie. That is tens to hundreds of ms before its
    parent can reap it, while the kernel frees a large process's memory (the MuJoCo
    core's, on a loaded machine). False when unknown (no /proc, no such process)."""
    if pid is None:
        return False
    try:
        stat = Path(f"/proc/{pid}/stat").read_bytes()
        fields = stat.rsplit(b")", 1)[1].split()
        return fields[0] in (b"Z", b"X") or bool(int(fields[6]) & PF_EXITING)
    except (OSError, IndexError, ValueError):
        return False


def exit_reason(exit_code: int | None, error: str | None = None) -> str:
    """Why the core process ended, in words: its last traceback line when it reported
    one, else the signal that killed it or its exit code."""
    if error:
        lines = [ln for ln in error.strip().splitlines() if ln.strip()]
        if lines:
            return lines[-1].strip()[:300]
    if exit_code is None:
        return "not running"
    if exit_code < 0:
        try:
            return f"killed by {signal.Signals(-exit_code).name}"
        except ValueError:
            return f"killed by signal {-exit_code}"
    return f"exited with code {exit_code}"


@dataclasses.dataclass
class CoreHealth:
    """The handle's record of its core: ``alive``, ``exit_code`` and ``reason`` of the
    last death, ``restarts`` so far. ``info()`` is ``Snapshot.extra["core"]``."""

    alive: bool = True
    exit_code: int | None = None
    reason: str | None = None
    restarts: int = 0
    died_at_s: float | None = None  # time.monotonic() when the death was noticed

    def info(self) -> dict:
        return {
            "alive": self.alive,
            "exit_code": self.exit_code,
            "restarts": self.restarts,
            "reason": self.reason,
        }

    def died(self, exit_code: int | None, reason: str) -> None:
        self.alive, self.exit_code, self.reason = False, exit_code, reason
        self.died_at_s = time.monotonic()

    def exited(self, exit_code: int | None, reason: str) -> None:
        """The exit code (and its reason) of a death first noticed while it was ending."""
        self.exit_code, self.reason = exit_code, reason

    def restarted(self) -> None:
        self.alive, self.exit_code, self.reason, self.died_at_s = True, None, None, None
        self.restarts += 1


def with_core_info(snap: Snapshot, health: CoreHealth) -> Snapshot:
    """``snap`` with ``extra["core"]``; a dead core's: nothing runs, nothing pushes."""
    info = health.info()
    if health.alive:
        return dataclasses.replace(snap, extra={**snap.extra, "core": info})
    fault = f"{DIED}: {health.reason}"
    was_open = snap.trial_state in OPEN_TRIAL_STATES
    return dataclasses.replace(
        snap,
        trial_state="aborted",
        failure_reason=fault if was_open else snap.failure_reason,
        force_device_n=ZERO3,
        force_average_n=0.0,
        guidance_force_world_n=ZERO3,
        guidance_gain=0.0,
        estop=True,
        faults=(fault, *(f for f in snap.faults if not f.startswith(DIED))),
        loops=tuple(LoopStats(lp.name, lp.rate_hz, 0.0, 0.0, lp.overruns) for lp in snap.loops),
        extra={**snap.extra, "core": info, "holding": True},
    )


def mark_trial_aborted(
    runs_dir: str | Path,
    study: str,
    trial_number: int,
    reason: str,
    *,
    t_s: float | None = None,
    settled: Callable[[], bool] = lambda: True,
    timeout_s: float = 10.0,
) -> int | None:
    """Mark the open row of trial ``trial_number`` in the study index aborted (the core
    died with it open). Waits (bounded by ``timeout_s``) until ``settled()`` (the
    recorder has written what the core sent) and the row is there; returns its id, or
    None when no open row turned up. ``t_s``: the core's last time (the event's)."""
    end = time.monotonic() + timeout_s
    while not settled() and time.monotonic() < end:
        time.sleep(0.05)
    time.sleep(0.2)  # the recorder's last message may be in its hands, not the queue
    index = StudyIndex(study_dir(runs_dir, study), study=study)
    try:
        while True:
            rows = index.trials(
                "trial_number = ? AND complete = 0 AND outcome IS NULL", (int(trial_number),)
            )
            if rows:
                trial_id = int(rows[-1]["id"])
                index.update_trial(
                    trial_id,
                    outcome="aborted",
                    success=0,
                    failure_reason=reason,
                    finished_at=utc_now_iso(),
                )
                index.add_event(trial_id, t_s, "trial_end", "console", f"aborted {reason}")
                return trial_id
            if time.monotonic() > end:
                return None
            time.sleep(0.1)
    finally:
        index.close()


def abort_trial_of_dead_core(
    proc, recording_dir, study: str, number: int, *, t_s: float, settled: Callable
) -> None:
    """Mark trial ``number``, left open by the dead core process ``proc``, aborted in the
    study index, once the process is reaped (its exit code gives the reason). Runs on a
    thread of its own; a failure is logged (the snapshot already says the core died)."""
    proc.join(timeout=5.0)
    # the handle's watch thread reaps it too: a read in the instant between its reaping
    # and its noting the code finds neither, so read again briefly
    end = time.monotonic() + 1.0
    while (code := proc.exitcode) is None and time.monotonic() < end:
        time.sleep(0.01)
    why = f"core process died: {exit_reason(code) if code is not None else ENDING}"
    try:
        trial_id = mark_trial_aborted(recording_dir, study, number, why, t_s=t_s, settled=settled)
    except Exception as exc:  # noqa: BLE001 - the snapshot says it; the log says this
        log.error("could not mark trial %d aborted in the study index: %r", number, exc)
        return
    if trial_id is None:
        log.error("trial %d: no open row in the study index to mark aborted", number)
