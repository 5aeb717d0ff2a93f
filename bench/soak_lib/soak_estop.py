"""The soak's e-stop probe: e-stop-to-zero-force latency while the soak's load runs
(three browsers, the fuzzer, the PUT flood, trials started and stopped). A helper of
``bench/soak.py``, run in a process of its own so that its own interpreter lock is not
part of the figure (the soak's process is the console's).

Every ``every_s``: wait (up to 5 s) for a non-zero force in ``GET /api/status``, send
``POST /api/estop`` with the supervisor's token, poll status back to back until the
force reads zero (a sample) or ``timeout_s`` passes (a timeout), then ``POST
/api/rearm``. A wait without force (a trial between its stop and the next start, or the
fuzzer's stop) is counted as ``skipped``, not as a sample. The same measure as
``bench/estop.py``: from the request's sending to the first status that shows zero force.
"""

from __future__ import annotations

import contextlib
import os
import time

import numpy as np


def _force_read(client, *, nonzero: bool, timeout_s: float) -> float | None:
    """perf_counter of the first status whose force is (non)zero, None at the timeout."""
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


def latency_summary(samples: list[tuple[float, float, float]], timeouts: int, skipped: int) -> dict:
    """Percentiles (ms) of the samples (``(t_s since the probe started, latency_ms,
    answer_ms)``: to zero force, and to the e-stop request's own answer), with the
    counts and every sample (``samples_t_s_ms_answer_ms``: when the slow ones came, and
    whether the request or the status read was slow); p99 of under 100 samples is in
    effect the worst but one or the worst."""
    out: dict = {"samples": len(samples), "timeouts": timeouts, "skipped": skipped}
    if samples:
        a = np.asarray([ms for _, ms, _ in samples])
        ack = np.asarray([ms for _, _, ms in samples])
        out.update(
            p50_ms=round(float(np.percentile(a, 50)), 1),
            p99_ms=round(float(np.percentile(a, 99)), 1),
            max_ms=round(float(a.max()), 1),
            answer_p50_ms=round(float(np.percentile(ack, 50)), 1),
            answer_p99_ms=round(float(np.percentile(ack, 99)), 1),
            samples_t_s_ms_answer_ms=[
                [round(t, 1), round(ms, 1), round(am, 1)] for t, ms, am in samples
            ],
        )
    return out


def estop_probe(
    port: int, token: str, stop, out, every_s: float, nice: int = 0, timeout_s: float = 10.0
) -> None:
    """Sample the e-stop every ``every_s`` until ``stop``; put ``{"estop": summary}``.
    ``nice``: the probe's own nice value (what it got is in the summary)."""
    import httpx

    with contextlib.suppress(OSError):  # without the permission: as it is, and says so
        os.setpriority(os.PRIO_PROCESS, 0, nice)
    auth = {"authorization": f"Bearer {token}"}
    lat: list[tuple[float, float, float]] = []
    t_probe = time.perf_counter()
    timeouts = skipped = 0
    with httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=timeout_s) as c:
        while not stop.wait(every_s):
            if _force_read(c, nonzero=True, timeout_s=5.0) is None:
                skipped += 1
                continue
            t0 = time.perf_counter()
            # the status poll below says whether the force went to zero
            with contextlib.suppress(httpx.HTTPError):
                c.post("/api/estop", headers=auth)
            t_answer = time.perf_counter()
            t_zero = _force_read(c, nonzero=False, timeout_s=timeout_s)
            if t_zero is None:
                timeouts += 1
            else:
                lat.append((t0 - t_probe, (t_zero - t0) * 1e3, (t_answer - t0) * 1e3))
            with contextlib.suppress(httpx.HTTPError):  # the soak re-arms at its next trial
                c.post("/api/rearm", headers=auth)
    summary = latency_summary(lat, timeouts, skipped)
    summary["probe_nice"] = os.getpriority(os.PRIO_PROCESS, 0)
    out.put({"estop": summary})
