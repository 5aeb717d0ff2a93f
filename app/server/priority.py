"""More CPU weight for the console process, which serves the supervisor's e-stop
(nice :data:`CONSOLE_NICE` by default; ``--console-nice N`` asks for another value,
``--console-nice 0`` leaves a console started at nice 0 as it is).

On a loaded machine (the console, its browsers, a study run and a flood of requests on
two cores) the e-stop's latency is mostly the time the console's threads wait for a
CPU, not the work the e-stop does (issue #12: the e-stop line reaches the core in about
a millisecond once the request is read). So the console asks for a lower nice value,
as the core asks for SCHED_FIFO: a bigger share of the CPU whenever it is runnable, and
still below the core and recorder (real-time when granted). Not SCHED_FIFO for the
console: its work (scene mirror, camera rendering, answering a flood) is unbounded in
what it is asked, and a real-time thread that spins starves the rest of the machine.

The whole process is raised, every thread of it, not only the API's: they share one
interpreter lock, and a raised thread that waits for the lock held by a thread the
scheduler left behind waits just as long (priority inversion). Threads started later
inherit the value of the thread that starts them.

Measured here (``bench/estop.py``, 40 e-stops per load, nice -10 and nice 0 run back
to back at a load of 5.6-7.2): p99 idle 34 / 38 ms, uploads 101 / 194, PUT flood 105 /
199, GUI flood 57 / 65, the panel's E-STOP 31 / 124 ms. At loads of 12-24 (two other
demos' SCHED_FIFO cores beside it) neither holds 100 ms reliably.

Never raises: without the permission (root, ``CAP_SYS_NICE`` or an ``RLIMIT_NICE``
that allows it) the console runs as it is, warns in the log, and its status says so
(``console_priority`` in ``GET /api/status``)."""

from __future__ import annotations

import logging
import os
from dataclasses import asdict, dataclass

log = logging.getLogger("app.server.priority")

CONSOLE_NICE = -10  # about 9x the CPU share of a process at nice 0 while both run
NICE_RANGE = range(-20, 20)


@dataclass(frozen=True)
class PriorityResult:
    """What the console asked for and got (``nice`` is the value it runs at)."""

    requested_nice: int
    nice: int
    granted: bool
    message: str
    previous_nice: int | None = None  # what it was before (None: unchanged)

    def to_json(self) -> dict:
        out = asdict(self)
        del out["previous_nice"]
        return out


def _thread_ids() -> list[int]:
    try:
        return [int(t) for t in os.listdir("/proc/self/task")]
    except OSError:  # no /proc (not Linux): this thread only
        return [0]


def raise_priority(nice: int) -> PriorityResult:
    """Set every thread of this process to ``nice`` (only ever lower than it is: a
    value at or above the current one is left alone). Returns what happened."""
    if nice not in NICE_RANGE:
        raise ValueError(f"nice = {nice}: must be in -20..19")
    try:
        current = os.getpriority(os.PRIO_PROCESS, 0)
    except (OSError, AttributeError) as exc:
        return PriorityResult(nice, 0, False, f"priority not available here ({exc})")
    if nice >= current:
        return PriorityResult(nice, current, nice == current, f"nice {current} kept")
    try:
        for tid in _thread_ids():
            try:
                os.setpriority(os.PRIO_PROCESS, tid, nice)
            except ProcessLookupError:
                continue  # a thread that ended meanwhile
    except PermissionError as exc:
        msg = (
            f"nice {nice} refused ({exc}): the console runs at nice {current}, and the "
            "e-stop may wait for a CPU on a loaded machine (needs root, CAP_SYS_NICE or "
            f"an RLIMIT_NICE of at least {20 - nice})"
        )
        log.warning(msg)
        return PriorityResult(nice, current, False, msg)
    log.info("console at nice %d (was %d)", nice, current)
    return PriorityResult(nice, nice, True, f"nice {nice} granted (was {current})", current)


def restore_priority(result: PriorityResult | None) -> None:
    """Put every thread back to the value before :func:`raise_priority` (a higher nice
    value is always permitted); nothing when it changed nothing."""
    if result is None or result.previous_nice is None:
        return
    for tid in _thread_ids():
        try:
            os.setpriority(os.PRIO_PROCESS, tid, result.previous_nice)
        except (ProcessLookupError, PermissionError):
            continue
