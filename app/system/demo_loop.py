"""The demo's trial loop: trials one after another, through the runtime's command queue
like any other client."""

from __future__ import annotations

import contextlib
import time

from app.runtime.api import SEED_LIMIT, CoreUnavailable, StartTrial


class TrialLoop:
    """The demo's trials in a loop, through the command queue like any client: start one
    when idle, and the next ``pause_s`` after one succeeded or failed. A trial stopped by
    a person, or an e-stop, is left alone.

    With ``first_seed`` (the simulated scene's seed), each next trial gets the next seed,
    so the world is laid out anew (a new target placed at random, the ball back on its
    stand); without a new seed the finished scene would count as an instant success."""

    def __init__(self, runtime, *, pause_s: float = 3.0, first_seed: int | None = None) -> None:
        self._rt = runtime
        self._pause_s = pause_s
        self._ended_at: float | None = None
        self._started_once = False
        self._next_seed = None if first_seed is None else (first_seed + 1) % SEED_LIMIT

    def _next_trial_seed(self) -> int | None:
        seed = self._next_seed
        if seed is not None:
            self._next_seed = (seed + 1) % SEED_LIMIT  # seeds stay in 0..2**31-1
        return seed

    def poll(self) -> None:
        snap = self._rt.snapshot()
        if snap.estop or snap.trial_state in ("running", "stopped"):
            self._ended_at = None
            return
        if snap.trial_state == "idle" and not self._started_once:
            self._started_once = True
            self._start(StartTrial(who="demo-loop"))
            return
        if snap.trial_state in ("succeeded", "failed"):
            now = time.monotonic()
            if self._ended_at is None:
                self._ended_at = now
            elif now - self._ended_at >= self._pause_s:
                self._ended_at = None
                self._start(StartTrial(who="demo-loop", seed=self._next_trial_seed()))

    def _start(self, command: StartTrial) -> None:
        # died since the snapshot: the next one shows it (e-stopped), nothing to do here
        with contextlib.suppress(CoreUnavailable):
            self._rt.submit(command)
