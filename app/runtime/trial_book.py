"""The core's trial bookkeeping: state, number, start and end time, attempts and the
failure reason of the current (or last) trial; each change is an event and, with a
recorder, a trial row.

States: ``idle`` -> ``running`` -> one of ``succeeded`` / ``failed`` (the trial monitor's
or the supervisor's verdict on the participant), ``stopped`` (a person stopped it) or
``aborted`` (an e-stop or a fault ended it: never counted as the participant's failure).
An e-stop can also ``pause`` a running trial: its clock stops (``elapsed_s`` leaves the
paused time out) until a re-arm resumes it or restarts the trial.
"""

from __future__ import annotations

from collections.abc import Callable

from app.runtime.api import TrialState
from app.runtime.ports import RecordSink

EventFn = Callable[[float, str, str, str], None]

OPEN_STATES = ("running", "paused")


class TrialBook:
    def __init__(
        self, recorder: RecordSink | None, event: EventFn, *, first_number: int = 1
    ) -> None:
        if first_number < 1:
            raise ValueError(f"first_number = {first_number}: trial numbers start at 1")
        self._recorder = recorder
        self._event = event
        self.state: TrialState = "idle"
        self.number = first_number - 1  # the last trial's number (before the first: 0)
        self.attempts = 0
        self.failure_reason: str | None = None
        self._t0_s = 0.0
        self._t1_s: float | None = None
        self._paused_since_s: float | None = None
        self._paused_total_s = 0.0
        self._started_here = False  # a trial of this run exists (to relabel)

    @property
    def running(self) -> bool:
        return self.state == "running"

    @property
    def open(self) -> bool:
        """Running or paused: not yet closed."""
        return self.state in OPEN_STATES

    def elapsed_s(self, now_s: float) -> float:
        """Time the trial has run (paused time left out): of the open trial, or the
        closed trial's length, or 0."""
        if self.state == "running":
            return now_s - self._t0_s - self._paused_total_s
        if self.state == "paused" and self._paused_since_s is not None:
            return self._paused_since_s - self._t0_s - self._paused_total_s
        if self._t1_s is not None:
            return self._t1_s - self._t0_s - self._paused_total_s
        return 0.0

    def start(self, now_s: float, who: str, info: dict) -> None:
        self.number += 1
        self._started_here = True
        self.state = "running"
        self._t0_s, self._t1_s = now_s, None
        self._paused_since_s, self._paused_total_s = None, 0.0
        self.attempts, self.failure_reason = 0, None
        if self._recorder is not None:
            self._recorder.trial_started(now_s, self.number, {"who": who, **info})
        self._event(now_s, "trial_start", who, f"trial {self.number}")

    def close(self, now_s: float, state: TrialState, reason: str | None, *, who: str) -> None:
        if self.state == "paused" and self._paused_since_s is not None:
            # closed while paused: the trial ended when it was paused
            now_s = self._paused_since_s
        self.state, self.failure_reason = state, reason
        self._t1_s = now_s
        self._paused_since_s = None
        self._event(now_s, "trial_end", who, f"{state} {reason or ''}".strip())
        if self._recorder is not None:
            self._recorder.trial_closed(
                now_s, self.number, state, reason=reason, elapsed_s=self.elapsed_s(now_s)
            )

    def close_if_open(self, now_s: float, state: TrialState, reason: str | None, *, who: str):
        if self.open:
            self.close(now_s, state, reason, who=who)

    def pause(self, now_s: float, reason: str, *, who: str) -> None:
        """Stop the running trial's clock (an e-stop); nothing else changes."""
        if self.state != "running":
            return
        self.state = "paused"
        self._paused_since_s = now_s
        self._event(now_s, "trial_pause", who, reason)

    def resume(self, now_s: float, *, who: str) -> float:
        """Run a paused trial again; returns how long it was paused (s), 0 if it was not."""
        if self.state != "paused" or self._paused_since_s is None:
            return 0.0
        paused_s = max(0.0, now_s - self._paused_since_s)
        self._paused_total_s += paused_s
        self._paused_since_s = None
        self.state = "running"
        self._event(now_s, "trial_resume", who, f"after {paused_s:.1f} s paused")
        return paused_s

    def abort(self, now_s: float, reason: str, *, who: str) -> None:
        """End the open trial as ``aborted`` (an e-stop or a fault, not the participant)."""
        self.close_if_open(now_s, "aborted", reason, who=who)

    def mark_outcome(self, now_s: float, success: bool, reason: str | None, *, who: str) -> None:
        """The supervisor's verdict: closes an open trial, or relabels the last one."""
        state: TrialState = "succeeded" if success else "failed"
        if self.open:
            self.close(now_s, state, reason, who=who)
        elif self._started_here:
            self.state, self.failure_reason = state, reason
            if self._recorder is not None:  # the closed trial's row takes the verdict too
                self._recorder.trial_relabeled(now_s, self.number, state, reason=reason)
            self._event(now_s, "outcome", who, f"{state} {reason or ''}".strip())

    def count_attempt(self, now_s: float, who: str, detail: str = "attempt") -> None:
        self.attempts += 1
        self._event(now_s, "attempt", who, f"{detail} {self.attempts}")

    def continue_after(self, number: int) -> None:
        """Number the next trial after ``number`` at least (a restarted core goes on from
        the dead core's last trial, recorded or not); an open trial keeps its number."""
        if not self.open and number > self.number:
            self.number = int(number)

    def reset(self) -> None:
        """Back to idle (the trial number keeps counting)."""
        self.state, self.failure_reason, self.attempts = "idle", None, 0
        self._t1_s = None
        self._paused_since_s, self._paused_total_s = None, 0.0
