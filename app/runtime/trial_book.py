"""The core's trial bookkeeping: state, number, start and end time, attempts and the
failure reason of the current (or last) trial; each change is an event and, with a
recorder, a trial row."""

from __future__ import annotations

from collections.abc import Callable

from app.runtime.api import TrialState
from app.runtime.ports import RecordSink

EventFn = Callable[[float, str, str, str], None]


class TrialBook:
    def __init__(self, recorder: RecordSink | None, event: EventFn) -> None:
        self._recorder = recorder
        self._event = event
        self.state: TrialState = "idle"
        self.number = 0
        self.attempts = 0
        self.failure_reason: str | None = None
        self._t0_s = 0.0
        self._t1_s: float | None = None

    @property
    def running(self) -> bool:
        return self.state == "running"

    def elapsed_s(self, now_s: float) -> float:
        """Time in the running trial, or the closed trial's length, or 0."""
        if self.state == "running":
            return now_s - self._t0_s
        if self._t1_s is not None:
            return self._t1_s - self._t0_s
        return 0.0

    def start(self, now_s: float, who: str, info: dict) -> None:
        self.number += 1
        self.state = "running"
        self._t0_s, self._t1_s = now_s, None
        self.attempts, self.failure_reason = 0, None
        if self._recorder is not None:
            self._recorder.trial_started(now_s, self.number, {"who": who, **info})
        self._event(now_s, "trial_start", who, f"trial {self.number}")

    def close(self, now_s: float, state: TrialState, reason: str | None, *, who: str) -> None:
        self.state, self.failure_reason = state, reason
        self._t1_s = now_s
        self._event(now_s, "trial_end", who, f"{state} {reason or ''}".strip())
        if self._recorder is not None:
            self._recorder.trial_closed(now_s, self.number, state)

    def close_if_running(self, now_s: float, state: TrialState, reason: str | None, *, who: str):
        if self.state == "running":
            self.close(now_s, state, reason, who=who)

    def mark_outcome(self, now_s: float, success: bool, reason: str | None, *, who: str) -> None:
        """The supervisor's verdict: closes a running trial, or relabels the last one."""
        state: TrialState = "succeeded" if success else "failed"
        if self.state == "running":
            self.close(now_s, state, reason, who=who)
        elif self.number > 0:
            self.state, self.failure_reason = state, reason
            self._event(now_s, "outcome", who, f"{state} {reason or ''}".strip())

    def count_attempt(self, now_s: float, who: str, detail: str = "attempt") -> None:
        self.attempts += 1
        self._event(now_s, "attempt", who, f"{detail} {self.attempts}")

    def reset(self) -> None:
        """Back to idle (the trial number keeps counting)."""
        self.state, self.failure_reason, self.attempts = "idle", None, 0
        self._t1_s = None
