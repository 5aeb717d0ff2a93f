"""The load generators of ``bench/soak.py`` and ``bench/console_memory.py``, each run in
its own (spawned) process until ``stop`` is set, each putting one result dict on ``out``.
Helpers of those benchmarks, not benchmarks themselves. Loopback only; every loop ends
with ``stop``.

Each runs at nice 0 (:func:`as_a_user`): the benchmark's process is the console's, which
raises itself to nice -10 before these start, and a spawned child inherits that. A
user's browser or script never has the console's priority (it runs on another machine,
or as a user's process at nice 0); with it, the fuzzer, the flood and the browsers'
drivers ran at -10 in every soak before this. Chromium itself, run as root as here,
still raises its GPU process to nice -8 on its own (its display priority), whatever
nice it started at."""

from __future__ import annotations

import contextlib
import os
import random
import time
from collections import Counter

import chromium  # bench/browser_lib/chromium.py, on sys.path as the bench puts it

TOKEN = "soak-token"
USER_NICE = 0


def collect_reports(out, n: int, timeout_s: float = 60.0) -> list[dict]:
    """The result dicts of ``n`` load processes (after ``stop``), as many as came within
    ``timeout_s``."""
    reports: list[dict] = []
    t_end = time.monotonic() + timeout_s
    while len(reports) < n and time.monotonic() < t_end:
        with contextlib.suppress(Exception):
            reports.append(out.get(timeout=0.5))
    return reports


def stop_processes(procs, stop, join_s: float = 15.0) -> None:
    """Set ``stop``, wait for each load process, terminate one that does not end."""
    stop.set()
    for p in procs:
        p.join(timeout=join_s)
        if p.is_alive():
            p.terminate()


def as_a_user() -> None:
    """This process (and what it starts) at a user's priority, nice 0."""
    with contextlib.suppress(OSError):
        os.setpriority(os.PRIO_PROCESS, 0, USER_NICE)


def browser(url: str, stop, out, ready, reload_s: float = 60.0) -> None:
    """One headless Chromium (software WebGL) on the console page, reloading it every
    ``reload_s`` (a reconnect is part of a long session; 0: never)."""
    as_a_user()
    try:
        from playwright.sync_api import sync_playwright

        with sync_playwright() as p:
            b = chromium.launch(p, webgl=True)
            page = b.new_page(viewport={"width": 1024, "height": 700})
            page.goto(url, wait_until="load", timeout=90_000)
            ready.put("browser")
            reloads = 0
            next_reload = time.monotonic() + (reload_s or float("inf"))
            while not stop.is_set():
                time.sleep(0.5)
                if time.monotonic() > next_reload:
                    page.reload(wait_until="load", timeout=90_000)
                    reloads += 1
                    next_reload = time.monotonic() + reload_s
            b.close()
        out.put({"browser": "ok", "reloads": reloads})
    except Exception as exc:  # noqa: BLE001 - reported, never raised into the bench
        ready.put("browser-failed")
        out.put({"browser": "failed", "error": repr(exc)[:300]})


def viser_cycler(viser_port: int, stop, out, ready, hold_s: float, read: bool = True) -> None:
    """A stand-in for a browser that reloads: connects to viser as its page does
    (subprotocol, Origin, a first camera message, so the console builds its panel),
    reads what the server sends for ``hold_s`` (``read`` False: reads nothing, a stalled
    client), closes, and connects again, until ``stop``. Stays within the console's
    new-connection rate (1 a second per address)."""
    as_a_user()
    import msgspec
    import viser
    from viser import _messages
    from websockets.sync.client import connect

    cam = _messages.ViewerCameraMessage(
        wxyz=(1.0, 0.0, 0.0, 0.0), position=(1.0, 1.0, 1.0), fov=1.0, near=0.01,
        far=100.0, image_height=480, image_width=640, look_at=(0.0, 0.0, 0.0),
        up_direction=(0.0, 0.0, 1.0),
    )  # fmt: skip
    cycles = errors = received_bytes = 0
    told = False
    while not stop.is_set():
        t0 = time.monotonic()
        try:
            with connect(
                f"ws://127.0.0.1:{viser_port}",
                subprotocols=[f"viser-v{viser.__version__}"],
                origin=f"http://127.0.0.1:{viser_port}",
                max_size=None,
                open_timeout=20,
                close_timeout=2,
            ) as ws:
                ws.send(msgspec.msgpack.encode(cam.as_serializable_dict()))
                if not told:
                    ready.put("viser-cycler")
                    told = True
                t_end = time.monotonic() + hold_s
                while time.monotonic() < t_end and not stop.is_set():
                    if not read:
                        time.sleep(0.1)
                        continue
                    try:
                        raw = ws.recv(timeout=0.2)
                    except TimeoutError:
                        continue
                    received_bytes += len(raw)
            cycles += 1
        except Exception:  # noqa: BLE001 - counted; the next cycle tries again
            errors += 1
        time.sleep(max(0.0, 1.5 - (time.monotonic() - t0)))  # <= 1 new connection/s
    if not told:
        ready.put("viser-cycler-failed")
    out.put(
        {
            "viser_cycler": {
                "cycles": cycles,
                "errors": errors,
                "received_mb": round(received_bytes / 1e6, 1),
            }
        }
    )


PATHS = [
    "/api/status",
    "/api/params",
    "/api/params/schema",
    "/api/trial/start",
    "/api/trial/stop",
    "/api/trial/reset",
    "/api/trial/outcome",
    "/api/trial/attempt",
    "/api/operator",
    "/api/operator_input",
    "/api/intent/model",
    "/api/intent/collection/start",
    "/api/camera.jpg",
]
BODIES = [
    b"",
    b"{",
    b"null",
    b'{"seed": 1e400}',
    b'{"seed": NaN}',
    b'{"seed": -1}',
    b'{"seed": 9007199254740993}',
    b'{"height_m": Infinity}',
    b'{"mode": "\\ud800"}',
    b'{"participant": "' + b"x" * 5000 + b'"}',
    b"[1, 2, 3]",
    b'{"guidance_gain": "high"}',
]


def fuzz(port: int, stop, out, rps: float) -> None:
    """Garbage at the API, at most ``rps`` requests a second, until ``stop``."""
    import httpx

    as_a_user()
    rng = random.Random(12)
    codes: Counter = Counter()
    errors = 0
    base = f"http://127.0.0.1:{port}"
    with httpx.Client(base_url=base, timeout=10.0) as c:
        while not stop.is_set():
            t0 = time.monotonic()
            path = rng.choice(PATHS) if rng.random() < 0.8 else "/api/" + "x" * rng.randint(1, 300)
            method = rng.choice(["GET", "POST", "PUT", "DELETE", "PATCH"])
            body = rng.choice(BODIES) if rng.random() < 0.8 else rng.randbytes(rng.randint(1, 4096))
            headers = {"content-type": rng.choice(["application/json", "text/plain", "x/y"])}
            r = rng.random()
            if r < 0.5:
                headers["authorization"] = f"Bearer {TOKEN}"
            elif r < 0.7:
                headers["authorization"] = "Bearer wrong"
            try:
                resp = c.request(method, path, content=body, headers=headers)
                codes[resp.status_code] += 1
            except httpx.HTTPError:
                errors += 1
            time.sleep(max(0.0, 1.0 / rps - (time.monotonic() - t0)))
    out.put(
        {"fuzz": {"by_status": {str(k): v for k, v in sorted(codes.items())}, "errors": errors}}
    )


def put_flood(port: int, stop, out) -> None:
    """Valid authenticated parameter updates, back to back, until ``stop``."""
    import httpx

    as_a_user()
    codes: Counter = Counter()
    errors = 0
    gains = [0.2, 0.3, 0.4]  # within the cap's range
    i = 0
    with httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=10.0) as c:
        while not stop.is_set():
            i += 1
            try:
                resp = c.put(
                    "/api/params",
                    json={"guidance_force_cap_n": gains[i % 3]},
                    headers={"authorization": f"Bearer {TOKEN}"},
                )
                codes[resp.status_code] += 1
            except httpx.HTTPError:
                errors += 1
    by_status = {str(k): v for k, v in sorted(codes.items())}
    out.put({"put_flood": {"by_status": by_status, "errors": errors}})
