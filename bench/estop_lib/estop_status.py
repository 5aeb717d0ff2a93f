"""The force as the console's status shows it, for ``bench/estop.py`` and the soak's
e-stop probe (``bench/soak_lib/soak_estop.py``): both time an e-stop from its sending to
the first ``GET /api/status`` that shows zero force."""

from __future__ import annotations

import time


def wait_force(client, *, nonzero: bool, timeout_s: float) -> float | None:
    """Poll ``GET /api/status`` on ``client`` (an httpx client on the console's API) back
    to back until ``force_device_n`` is non-zero with the e-stop clear (``nonzero``) or
    zero (not ``nonzero``); the ``time.perf_counter()`` of that read, None at the timeout.
    A refused, slow or unreadable poll is one more poll."""
    t_end = time.perf_counter() + timeout_s
    while time.perf_counter() < t_end:
        try:
            s = client.get("/api/status").json()
            zero = all(v == 0.0 for v in s["force_device_n"])
        except Exception:  # noqa: BLE001 - a refused or slow poll is one more poll
            continue
        if zero != nonzero and (not nonzero or not s["estop"]):
            return time.perf_counter()
    return None
