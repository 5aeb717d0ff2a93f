"""The e-stop station's line to the core: three shared integers, no lock, no queue.

The e-stop station (:mod:`app.server.estop_station`) is a small process of its own,
real-time when granted, that takes a supervisor's e-stop over HTTP without waiting for
the console's CPU time, interpreter lock or thread pool (issue #12: beside three
browsers, the fuzzer and a PUT flood on two cores, the console's own e-stop took up to
0.7 s). It raises this line; the loop that ticks the core reads it at every tick edge::

    station process                      core loop (process or thread)
    ---------------                      -----------------------------
    signal(trial) -> n   -- requested -> StationLineReader.poll() -> "pause"/"abort":
                                            estop_now + an EStop command, this tick
    wait until acked >= n <-- acked ---- StationLineReader.ack() after that tick,
                                            once the core holds (zero force)

One writer per integer (the station writes ``requested`` and ``trial``, the core loop
``acked``), each a machine word, so no lock is needed: the core may see a new count
with the trial of the signal after it, never a torn value. An ``abort`` is never
weakened to ``pause`` by a later signal before the core saw it (:meth:`signal`).

A re-arm must not undo a station e-stop it was not sent after: the console's handle
stamps every command it queues with :meth:`StationLine.requested` at that moment, and
the core drops a :class:`~app.runtime.api.Rearm` stamped below the count it has seen
(:meth:`StationLineReader.admits_rearm`)."""

from __future__ import annotations

import multiprocessing as mp
from typing import Any

from app.runtime.api import EStop

TRIAL_ACTIONS = ("pause", "abort")  # what a station e-stop does to a running trial
STATION_WHO = "e-stop station"


class StationLine:
    """The shared integers. Build it in the parent before the processes that share it
    (``spawn``: they get it as an argument when they are created)."""

    def __init__(self, ctx: Any = None) -> None:
        ctx = ctx if ctx is not None else mp.get_context("spawn")
        self._requested = ctx.RawValue("q", 0)
        self._acked = ctx.RawValue("q", 0)
        self._trial = ctx.RawValue("b", 0)  # index into TRIAL_ACTIONS

    # ---- the station's side ---------------------------------------------------------

    def signal(self, trial: str = "pause") -> int:
        """Ask for an e-stop; returns its number (acknowledged once :meth:`acked`
        reaches it). The station is the only writer: call it from one thread."""
        action = TRIAL_ACTIONS.index(trial)  # ValueError on anything else
        if self._acked.value < self._requested.value:  # one not yet seen: abort stands
            action = max(action, self._trial.value)
        self._trial.value = action
        n = self._requested.value + 1
        self._requested.value = n
        return n

    def requested(self) -> int:
        """E-stops asked for so far (the handle stamps commands with it)."""
        return int(self._requested.value)

    def acked(self) -> int:
        """The latest e-stop the core has zeroed its force for."""
        return int(self._acked.value)

    # ---- the core's side (through StationLineReader) -----------------------------

    def trial_action(self) -> str:
        return TRIAL_ACTIONS[int(self._trial.value)]

    def acknowledge(self, n: int) -> None:
        self._acked.value = n


class StationLineReader:
    """The core loop's side. A new reader (a fresh or restarted core) takes every e-stop
    asked before it as seen and acknowledged: a restarted core starts e-stopped."""

    def __init__(self, line: StationLine | None) -> None:
        self._line = line
        self.seen = line.requested() if line is not None else 0
        self.pending = False  # polled, not yet acknowledged
        if line is not None:
            self.ack()
        self.dropped_rearms = 0

    def poll(self) -> str | None:
        """At a tick edge: the trial action of a new e-stop, or None."""
        if self._line is None:
            return None
        n = self._line.requested()
        if n == self.seen:
            return None
        self.seen = n
        self.pending = True
        return self._line.trial_action()

    def engage(self, core: Any) -> bool:
        """At a tick edge, before the queued commands: a new station e-stop zeroes the
        force at once (``core.estop_now``) and its :class:`EStop` (the trial paused or
        aborted, the event) is applied this tick. True when there was one."""
        trial = self.poll()
        if trial is None:
            return False
        core.estop_now(STATION_WHO)
        core.submit(EStop(who=STATION_WHO, trial=trial))
        return True

    def ack_if_holding(self, core: Any) -> None:
        """After a tick: acknowledge a pending e-stop once the core holds (zero force)."""
        if self.pending and core.holding:
            self.ack()

    def ack(self) -> None:
        """After the tick that zeroed the force: the station may answer."""
        if self._line is not None:
            self._line.acknowledge(self.seen)
        self.pending = False

    def admits_rearm(self, stamp: int) -> bool:
        """Whether a re-arm stamped ``stamp`` (:meth:`StationLine.requested` when it was
        queued) may apply: not when a station e-stop came after it was sent."""
        if stamp < self.seen:
            self.dropped_rearms += 1
            return False
        return True
