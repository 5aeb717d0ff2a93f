"""Console latency: a gaze sample entering the runtime -> a headless browser receiving the
updated gaze marker.

Setup: the real runtime process (``app.runtime.process.start_runtime``) over the
runtime's fake devices, whose gaze source takes the browser operator's gaze (the path a
person at a browser uses); the console (viser + FastAPI) in this process; headless
chromium with the measured operator screen plus ``--extra-clients`` more browsers (viser
console pages by default) connected. Each sample: a new gaze point is submitted to the
runtime (t0, wall clock); the operator page logs when the telemetry carrying that gaze
point arrives (``Date.now()``, the same clock). Reports p50/p95/max in ms over the
samples that arrived; ``missed`` counts samples overwritten by the next one before they
arrived (latency above ``--interval-s``).

Usage: ``python bench/console_latency.py [--json] [--samples N] [--extra-clients K]``.
Timings depend on the machine's load: the JSON carries the 1-minute load average.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import socket
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent / "browser_lib"))  # chromium.py

import chromium  # noqa: E402 - bench/browser_lib/chromium.py

TOKEN = "bench-token"


class GazeFromOperator:
    """Operator input -> the fake tracker: it fixates the given point from now on (at its
    rate), as a mouse held over the camera image would."""

    kind = "person"  # the bench's browser is the operator

    def __init__(self, gaze) -> None:
        self._gaze = gaze

    def set_kind(self, kind: str) -> None:
        self.kind = kind

    def apply(self, cmd) -> None:
        if cmd.gaze_x_px is not None and cmd.gaze_y_px is not None:
            self._gaze.fixate_px = (float(cmd.gaze_x_px), float(cmd.gaze_y_px))


def bench_device_factory():
    """Runs in the core process: fake devices whose gaze the browser operator sets."""
    from app.devices.fake_set import make_fake_devices

    ds = make_fake_devices(time.monotonic)
    ds.gaze.fixate_px = (320.0, 240.0)
    ds.sim.operator_input = GazeFromOperator(ds.gaze)
    return ds


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def percentile(xs: list[float], q: float) -> float:
    import numpy as np

    return float(np.percentile(np.asarray(xs), q)) if xs else float("nan")


def run(
    *,
    samples: int,
    extra_clients: int,
    extra_kind: str,
    interval_s: float,
    publish_hz: float | None = None,
    camera_hz: float = 4.0,
    scene_hz: float = 30.0,
    gaze_scene_hz: float = 60.0,
) -> dict:
    from playwright.sync_api import sync_playwright

    from app.runtime.api import OperatorInput
    from app.runtime.config import RuntimeConfig
    from app.runtime.fakes import fake_core_factory
    from app.runtime.process import start_runtime
    from app.server.console import Console, ConsoleConfig
    from app.system.runtime import scene_model

    rcfg = RuntimeConfig() if publish_hz is None else RuntimeConfig(publish_rate_hz=publish_hz)
    runtime = start_runtime(
        device_factory=bench_device_factory, core_factory=fake_core_factory, runtime_config=rcfg
    )
    with contextlib.redirect_stdout(sys.stderr):  # viser's banner: stdout is the JSON's
        console = Console(
            runtime,
            config=ConsoleConfig(
                estop_port=0,
                viser_port=free_port(),
                api_port=free_port(),
                token=TOKEN,
                camera_hz=camera_hz,
                publish_hz=scene_hz,
                gaze_scene_hz=gaze_scene_hz,
            ),
            owns_runtime=True,
            model_factory=scene_model,  # the grasping scene (seed 0), as the console showed it
        ).start()
    lat_ms: list[float] = []
    missed = 0
    console_cpu = float("nan")
    try:
        with sync_playwright() as p:
            browser = chromium.launch(p, webgl=True)
            others = []
            for _ in range(extra_clients):
                pg = browser.new_context(viewport={"width": 800, "height": 600}).new_page()
                pg.set_default_timeout(60_000)
                url = console.viser_url if extra_kind == "viser" else console.urls()["operator"]
                pg.goto(url)
                others.append(pg)
            page = browser.new_context(viewport={"width": 800, "height": 600}).new_page()
            page.set_default_timeout(60_000)
            page.goto(console.urls()["operator"])
            page.wait_for_function("window.__gg && window.__gg.telemetry !== null")
            time.sleep(2.0)  # let the extra clients finish loading
            sent = []
            cpu0, wall0 = time.process_time(), time.monotonic()
            for i in range(samples):
                x, y = 100.0 + 17.0 * (i % 25), 90.0 + 29.0 * (i % 11)
                t0 = time.time()
                runtime.submit(OperatorInput(gaze_x_px=x, gaze_y_px=y))
                sent.append((t0, x, y))
                time.sleep(interval_s)
            console_cpu = (time.process_time() - cpu0) / (time.monotonic() - wall0)
            time.sleep(1.0)
            log = page.evaluate("window.__gg.gazeLog")
            for t0, x, y in sent:
                hits = [t for t, gx, gy in log if t >= t0 - 0.002 and gx == x and gy == y]
                if hits:
                    lat_ms.append(max(0.0, (min(hits) - t0) * 1000.0))
                else:
                    missed += 1
            browser.close()
    finally:
        with contextlib.redirect_stdout(sys.stderr):  # viser prints "Server stopped"
            console.close()
    return {
        "samples": samples,
        "received": len(lat_ms),
        "missed": missed,
        "latency_p50_ms": percentile(lat_ms, 50),
        "latency_p95_ms": percentile(lat_ms, 95),
        "latency_max_ms": max(lat_ms) if lat_ms else float("nan"),
        "target_p95_ms": 50.0,
        "meets_target": bool(lat_ms) and percentile(lat_ms, 95) <= 50.0,
        "measured_clients": 1,
        "extra_clients": extra_clients,
        "extra_client_kind": extra_kind,
        "runtime": "process (runtime fake devices, gaze from operator input)",
        "runtime_publish_hz": rcfg.publish_rate_hz,
        "console_camera_hz": camera_hz,
        "console_scene_hz": scene_hz,
        "console_gaze_scene_hz": gaze_scene_hz,
        "console_process_cpu_fraction": round(console_cpu, 3),  # of one core
        "load_avg_1min": os.getloadavg()[0],
        "cpu_count": os.cpu_count(),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--samples", type=int, default=60)
    ap.add_argument("--interval-s", type=float, default=0.2)
    ap.add_argument("--extra-clients", type=int, default=2)
    ap.add_argument("--extra-kind", choices=("viser", "operator"), default="viser")
    ap.add_argument("--publish-hz", type=float, default=None, help="runtime snapshot rate")
    ap.add_argument("--camera-hz", type=float, default=4.0, help="console camera image rate")
    ap.add_argument("--scene-hz", type=float, default=30.0, help="viser full-frame rate")
    ap.add_argument(
        "--gaze-scene-hz", type=float, default=60.0, help="gaze-only viser batches (0: none)"
    )
    args = ap.parse_args(argv)
    if not Path(chromium.PATH).exists():
        print(f"{chromium.PATH} not found", file=sys.stderr)
        return 2
    res = run(
        samples=args.samples,
        extra_clients=args.extra_clients,
        extra_kind=args.extra_kind,
        interval_s=args.interval_s,
        publish_hz=args.publish_hz,
        camera_hz=args.camera_hz,
        scene_hz=args.scene_hz,
        gaze_scene_hz=args.gaze_scene_hz,
    )
    if args.json:
        print(json.dumps(res))
    else:
        for k, v in res.items():
            print(f"{k}: {v}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
