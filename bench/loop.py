"""Benchmark of the real-time runtime: the haptic loop's period while everything else runs.

Runs the simulated system (SIMULATION: MuJoCo world, simulated eye and operator) in the
real-time core process with recording on (a trial is started, so every tick is written),
the console in this process publishing to plain WebSocket clients of ``/api/stream``
(separate process) and one headless Chromium on the viser console (separate process, if
``/usr/bin/chromium`` and playwright are there). Prints the haptic period p50/p99/max
(wall clock, measured in the core process), the fraction of ticks later than 2 ms and
whether SCHED_FIFO was granted. Targets: p99 <= 1.1 ms, late <= 0.1 %.

Fallbacks, each named in the JSON: no ``app.sim`` -> fake devices (``devices: "fake"``);
no console -> 3 reader processes of the shared-memory snapshot at 30 Hz
(``publishing: "shm-readers"``).

    .venv/bin/python bench/loop.py --json --seconds 20
"""

from __future__ import annotations

import argparse
import contextlib
import json
import multiprocessing as mp
import os
import shutil
import socket
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from app.runtime.api import StartTrial, StopTrial  # noqa: E402


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _ws_clients(url: str, n: int, seconds: float, out) -> None:
    """n plain WebSocket clients in one process; report messages and bytes per client."""
    import asyncio

    import websockets

    async def one(i: int, stats: list) -> None:
        msgs = nbytes = 0
        end = time.monotonic() + seconds
        try:
            async with websockets.connect(url, max_size=None) as ws:
                while time.monotonic() < end:
                    try:
                        m = await asyncio.wait_for(
                            ws.recv(), timeout=max(0.01, end - time.monotonic())
                        )
                    except TimeoutError:
                        break
                    msgs += 1
                    nbytes += len(m)
        except Exception as exc:  # noqa: BLE001 - reported, not fatal
            stats.append({"client": i, "error": repr(exc)[:200]})
            return
        stats.append({"client": i, "messages": msgs, "bytes": nbytes})

    async def main() -> list:
        stats: list = []
        await asyncio.gather(*(one(i, stats) for i in range(n)))
        return stats

    out.put(asyncio.run(main()))


def _browser(url: str, seconds: float, out) -> None:
    """One headless Chromium (software WebGL) on the console page."""
    try:
        from playwright.sync_api import sync_playwright

        with sync_playwright() as p:
            b = p.chromium.launch(
                executable_path="/usr/bin/chromium",
                args=["--no-sandbox", "--use-gl=swiftshader", "--enable-unsafe-swiftshader"],
            )
            page = b.new_page(viewport={"width": 1024, "height": 700})
            page.goto(url, wait_until="domcontentloaded", timeout=30_000)
            time.sleep(seconds)
            b.close()
        out.put({"browser": "ok"})
    except Exception as exc:  # noqa: BLE001
        out.put({"browser": "failed", "error": repr(exc)[:200]})


def _shm_reader(name: str, seconds: float, out) -> None:
    from app.runtime.shm import SnapshotReader

    r = SnapshotReader(name)
    n = 0
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        if r.read() is not None:
            n += 1
        time.sleep(1 / 30)
    out.put({"reads": n, "retries": r.retries})
    r.close()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--task", default="grasping", choices=("grasping", "cutting"))
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--ws-clients", type=int, default=3)
    ap.add_argument("--no-browser", action="store_true")
    ap.add_argument("--fake", action="store_true", help="fake devices instead of the simulation")
    args = ap.parse_args(argv)
    if args.seconds <= 0:
        ap.error("--seconds must be > 0")

    from app.runtime import process as rp

    rec_dir = tempfile.mkdtemp(prefix="gazeguide-bench-")
    result: dict = {"simulation": True, "seconds": args.seconds, "task": args.task}
    ctx = mp.get_context("spawn")
    handle = None
    console = None
    procs: list = []
    q = ctx.Queue()
    try:
        devices = "sim"
        if not args.fake:
            try:
                import app.sim.world  # noqa: F401

                handle = rp.start_demo_runtime(
                    task=args.task, seed=args.seed, recording_dir=rec_dir
                )
            except ImportError as exc:
                result["fallback"] = f"app.sim not available ({exc}): fake devices"
        if handle is None:
            from app.runtime.fakes import fake_core_factory, fake_device_factory

            devices = "fake"
            handle = rp.start_runtime(
                device_factory=fake_device_factory,
                core_factory=fake_core_factory,
                recording_dir=rec_dir,
            )
        result["devices"] = devices
        handle.submit(StartTrial(who="bench"))
        try:
            from app.server.console import Console, ConsoleConfig

            cfg = ConsoleConfig(viser_port=_free_port(), api_port=_free_port(), token="bench")
            console = Console(handle, config=cfg, owns_runtime=False).start()
            publishing = "console /api/stream"
        except ImportError as exc:
            publishing = "shm-readers"
            result["fallback_publishing"] = f"console not available ({exc})"
        result["publishing"] = publishing
        time.sleep(1.0)  # let the loop and the console settle before the clients join
        t_clients = args.seconds
        if console is not None:
            ws_url = f"ws://127.0.0.1:{console.api_port}/api/stream"
            procs.append(
                ctx.Process(target=_ws_clients, args=(ws_url, args.ws_clients, t_clients, q))
            )
            if not args.no_browser and os.path.exists("/usr/bin/chromium"):
                procs.append(ctx.Process(target=_browser, args=(console.viser_url, t_clients, q)))
            else:
                result["browser"] = "not run"
        else:
            for _ in range(3):
                procs.append(ctx.Process(target=_shm_reader, args=(handle.shm_name, t_clients, q)))
        for p in procs:
            p.start()
        t0 = time.monotonic()
        while time.monotonic() - t0 < args.seconds:
            time.sleep(0.25)
        snap = handle.snapshot()
        handle.submit(StopTrial(who="bench"))
        time.sleep(0.2)
        clients = []
        for _ in procs:
            with contextlib.suppress(Exception):
                clients.append(q.get(timeout=40))
        for p in procs:
            p.join(timeout=10)
            if p.is_alive():
                p.terminate()
        result["clients"] = clients
        result["faults_at_end"] = list(snap.faults)
        result["trial_state_at_end"] = snap.trial_state
    finally:
        if console is not None:
            console.close()
        report = handle.close() if handle is not None else None
    report = report or {}
    from app.runtime.recorder import RecordingIndex, read_trial

    rows = None
    with contextlib.suppress(Exception):
        idx = RecordingIndex(Path(rec_dir) / "index.sqlite")
        trials = idx.trials()
        if trials:
            rows = len(read_trial(Path(rec_dir) / trials[-1]["dir"])["haptic"])
            result["trial_complete"] = bool(trials[-1]["complete"])
        idx.close()
    shutil.rmtree(rec_dir, ignore_errors=True)
    result.update(
        {
            "ticks": report.get("ticks"),
            "haptic_period_p50_ms": report.get("period_p50_ms"),
            "haptic_period_p99_ms": report.get("period_p99_ms"),
            "haptic_period_max_ms": report.get("period_max_ms"),
            "late_fraction_over_2ms": report.get("late_fraction"),
            "sched_fifo_granted": report.get("sched_fifo"),
            "realtime_message": report.get("realtime_message"),
            "recorded_haptic_rows": rows,
            "targets": {"haptic_period_p99_ms": 1.1, "late_fraction_over_2ms": 0.001},
            "cpu_count": os.cpu_count(),
            "load_avg_1min": os.getloadavg()[0],
        }
    )
    if args.json:
        print(json.dumps(result))
    else:
        for k, v in result.items():
            print(f"{k}: {v}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
