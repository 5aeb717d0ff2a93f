"""One wait for the tests: poll a condition until it holds. The limit only catches a
hang (a broken part fails the test, it never hangs the suite); it is no timing claim,
and is generous because the suite runs on 2 shared, often loaded cores."""

from __future__ import annotations

import time

HANG_GUARD_S = 60.0


def wait_for(pred, what: str = "condition", *, timeout_s: float = HANG_GUARD_S, poll_s=0.01):
    """``pred()``'s first truthy value; AssertionError naming ``what`` after ``timeout_s``."""
    end = time.monotonic() + timeout_s
    while True:
        if v := pred():
            return v
        if time.monotonic() > end:
            raise AssertionError(f"{what} not met within {timeout_s:.0f} s")
        time.sleep(poll_s)
