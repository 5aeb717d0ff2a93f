"""The soak's e-stop probe: e-stop-to-zero-force latency while the soak's load runs
(three browsers, the fuzzer, the PUT flood, trials started and stopped). A helper of
``bench/soak.py``, run in a process of its own so that its own interpreter lock is not
part of the figure (the soak's process is the console's).

Every ``every_s``: wait (up to 5 s) for a non-zero force in ``GET /api/status``, send
``POST /api/estop`` with the supervisor's token, poll status back to back until the
force reads zero (a sample) or ``timeout_s`` passes (a timeout), then ``POST
/api/rearm``. A wait without force (a trial between its stop and the next start, or the
fuzzer's stop) is counted as ``skipped``, not as a sample. The same measure as
``bench/estop.py``, with its status read (:func:`estop_status.wait_force`): from the
request's sending to the first status that shows zero force. With the e-stop station's
port, every other sample goes to the station instead (:func:`estop_probe`).
"""

from __future__ import annotations

import contextlib
import os
import time

import numpy as np
from estop_status import wait_force  # bench/estop_lib/, on sys.path as bench/soak.py puts it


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
    port: int,
    token: str,
    stop,
    out,
    every_s: float,
    nice: int = 0,
    timeout_s: float = 10.0,
    station_port: int | None = None,
    fifo_priority: int | None = None,
    probing=None,
) -> None:
    """Sample the e-stop every ``every_s`` until ``stop``; put ``{"estop": summary,
    "estop_station": summary}``. With ``station_port``, every other sample goes to the
    e-stop station (``POST /estop`` on its port) instead of the console's ``POST
    /api/estop``; the station's ``answer_ms`` is until its answer, sent once the core
    acknowledged zero force (answers without ``force_zero`` are ``unconfirmed``).
    ``nice``: the probe's own nice value; ``fifo_priority``: SCHED_FIFO for the probe
    instead (a supervisor's client on a machine of its own, or a real-time e-stop
    button's daemon, does not wait for this machine's CPU; what it got is in the
    summary). ``probing`` (an Event) is set from each e-stop to its re-arm, so that the
    soak does not re-arm a new trial meanwhile. The station's own ``core_ack_ms`` (from
    its reading the request to the core's acknowledgement) is kept per sample."""
    import httpx

    with contextlib.suppress(OSError):  # without the permission: as it is, and says so
        os.setpriority(os.PRIO_PROCESS, 0, nice)
    fifo = False
    if fifo_priority is not None:
        with contextlib.suppress(OSError):
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(fifo_priority))
            fifo = True
    auth = {"authorization": f"Bearer {token}"}
    paths = {"api": ([], [0]), "station": ([], [0])}  # samples, [timeouts]
    unconfirmed = 0
    core_ack_ms: list[float] = []
    t_probe = time.perf_counter()
    skipped = cycle = 0
    station_url = None if station_port is None else f"http://127.0.0.1:{station_port}/estop"
    with httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=timeout_s) as c:
        while not stop.wait(every_s):
            if wait_force(c, nonzero=True, timeout_s=5.0) is None:
                skipped += 1
                continue
            cycle += 1
            path = "station" if station_url and cycle % 2 == 0 else "api"
            if probing is not None:
                probing.set()
            t0 = time.perf_counter()
            # the status poll below says whether the force went to zero
            try:
                if path == "api":
                    c.post("/api/estop", headers=auth)
                else:
                    r = c.post(station_url, headers=auth)
                    body = r.json()
                    if r.status_code == 200 and body.get("force_zero") is True:
                        core_ack_ms.append(float(body["core_ack_ms"]))
                    else:
                        unconfirmed += 1
            except (httpx.HTTPError, ValueError):
                unconfirmed += path == "station"
            t_answer = time.perf_counter()
            t_zero = wait_force(c, nonzero=False, timeout_s=timeout_s)
            lat, timeouts = paths[path]
            if t_zero is None:
                timeouts[0] += 1
            else:
                lat.append((t0 - t_probe, (t_zero - t0) * 1e3, (t_answer - t0) * 1e3))
            with contextlib.suppress(httpx.HTTPError):  # the soak re-arms at its next trial
                c.post("/api/rearm", headers=auth)
            if probing is not None:
                probing.clear()
    report = {}
    for path, key in (("api", "estop"), ("station", "estop_station")):
        lat, timeouts = paths[path]
        report[key] = latency_summary(lat, timeouts[0], skipped)
        report[key]["probe_nice"] = os.getpriority(os.PRIO_PROCESS, 0)
        report[key]["probe_sched_fifo"] = fifo
    report["estop_station"]["unconfirmed"] = unconfirmed
    if core_ack_ms:
        a = np.asarray(core_ack_ms)
        report["estop_station"]["core_ack_p50_ms"] = round(float(np.percentile(a, 50)), 2)
        report["estop_station"]["core_ack_p99_ms"] = round(float(np.percentile(a, 99)), 2)
        report["estop_station"]["core_ack_max_ms"] = round(float(a.max()), 2)
    out.put(report)
