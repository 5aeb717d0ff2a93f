"""Benchmark of the real-time runtime: the haptic loop's period while everything else runs.

Runs the simulated system (SIMULATION: MuJoCo world, simulated eye and operator) in the
real-time core process with recording on (a trial is started, so every tick is written),
the console in this process publishing to plain WebSocket clients of ``/api/stream``
(separate process) and one headless Chromium on the viser console (separate process, if
``/usr/bin/chromium`` and playwright are there). Prints the haptic period p50/p99/max
(wall clock, measured in the core process), the fraction of ticks later than 2 ms and
whether SCHED_FIFO was granted. Targets: p99 <= 1.1 ms, late <= 0.1 %.

The runtime is built from the system config as ``gazeguide demo`` builds it (``--fake``:
the real controller over the fake devices, ``devices: "fake"`` in the JSON).

    .venv/bin/python bench/loop.py --json --seconds 20
    .venv/bin/python bench/loop.py --json --seconds 20 --publish-hz 30 --no-publish-on-gaze

The second line is the publishing of before the console-latency work (30 Hz timer only),
for a comparison under the same load. The JSON also reports the publishing cost in the
core process (Snapshot build and shared-memory write, us) and its measured rate.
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
sys.path.insert(0, str(Path(__file__).resolve().parent / "browser_lib"))  # chromium.py

import chromium  # noqa: E402 - bench/browser_lib/chromium.py

from app.runtime.api import StartTrial, StopTrial  # noqa: E402


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _ws_clients(url: str, n: int, stop, out, ready) -> None:
    """n plain WebSocket clients in one process; report messages and bytes per client."""
    import asyncio

    import websockets

    async def one(i: int, stats: list) -> None:
        msgs = nbytes = 0
        try:
            async with websockets.connect(url, max_size=None) as ws:
                ready.put(f"ws{i}")
                t0 = time.monotonic()
                while not stop.is_set():
                    try:
                        m = await asyncio.wait_for(ws.recv(), timeout=0.5)
                    except TimeoutError:
                        continue
                    msgs += 1
                    nbytes += len(m)
        except Exception as exc:  # noqa: BLE001 - reported, not fatal
            stats.append({"client": i, "error": repr(exc)[:200]})
            return
        dt = time.monotonic() - t0
        stats.append({"client": i, "messages": msgs, "bytes": nbytes, "msg_hz": msgs / dt})

    async def main() -> list:
        stats: list = []
        await asyncio.gather(*(one(i, stats) for i in range(n)))
        return stats

    out.put(asyncio.run(main()))


def _browser(url: str, stop, out, ready) -> None:
    """One headless Chromium (software WebGL) on the console page."""
    try:
        from playwright.sync_api import sync_playwright

        with sync_playwright() as p:
            b = chromium.launch(p, webgl=True)
            page = b.new_page(viewport={"width": 1024, "height": 700})
            page.goto(url, wait_until="load", timeout=60_000)
            ready.put("browser")
            while not stop.is_set():
                time.sleep(0.2)
            b.close()
        out.put({"browser": "ok"})
    except Exception as exc:  # noqa: BLE001
        ready.put("browser-failed")
        out.put({"browser": "failed", "error": repr(exc)[:200]})


def _shm_reader(name: str, stop, out, ready) -> None:
    from app.runtime.shm import SnapshotReader

    r = SnapshotReader(name)
    ready.put("reader")
    n = 0
    while not stop.is_set():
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
    ap.add_argument(
        "--no-realtime", action="store_true", help="do not ask for SCHED_FIFO (for comparison)"
    )
    ap.add_argument(
        "--publish-hz",
        type=float,
        default=None,
        help="snapshot timer rate (default: configs' publish_rate_hz, 100)",
    )
    ap.add_argument(
        "--no-publish-on-gaze",
        action="store_true",
        help="publish on the timer only, not on each new gaze sample (the old behaviour)",
    )
    args = ap.parse_args(argv)
    if args.seconds <= 0:
        ap.error("--seconds must be > 0")

    from app.system.config import load_system_config
    from app.system.runtime import start_runtime

    overrides = [
        f"runtime.task={args.task}",
        f"sim.seed={args.seed}",
        f"runtime.realtime.priority_enabled={str(not args.no_realtime).lower()}",
        f"runtime.publish_on_gaze={str(not args.no_publish_on_gaze).lower()}",
    ]
    if args.publish_hz is not None:
        overrides.append(f"runtime.publish_rate_hz={args.publish_hz}")
    devices = "fake" if args.fake else "sim"
    if args.fake:  # the real controller over the fakes, a steady fixation
        overrides += [f"devices.{k}.type=fake" for k in ("gaze", "haptic", "depth", "robot")]
        overrides.append("devices.gaze.fixate_px=[400, 300]")
    system_cfg = load_system_config(None, overrides)
    rt_cfg = system_cfg.runtime
    rec_dir = tempfile.mkdtemp(prefix="gazeguide-bench-")
    result: dict = {"simulation": True, "seconds": args.seconds, "task": args.task}
    ctx = mp.get_context("spawn")
    handle = None
    console = None
    procs: list = []
    q = ctx.Queue()
    ready = ctx.Queue()
    stop = ctx.Event()
    try:
        # built as gazeguide demo / serve build it; without the trial monitor, so the one
        # trial the bench starts stays open (and recorded) for the whole window
        handle = start_runtime(system_cfg, record=True, recording_dir=rec_dir, trial_monitor=False)
        result["devices"] = devices
        from app.server.console import ConsoleConfig
        from app.system.runtime import build_console

        cfg = ConsoleConfig(
            estop_port=0, viser_port=_free_port(), api_port=_free_port(), token="bench"
        )
        with contextlib.redirect_stdout(sys.stderr):  # viser's banner: stdout is the JSON's
            console = build_console(system_cfg, handle, cfg, owns_runtime=False).start()
        result["publishing"] = "console /api/stream"
        time.sleep(1.0)  # let the loop and the console settle before the clients join
        if console is not None:
            ws_url = f"ws://127.0.0.1:{console.api_port}/api/stream"
            procs.append(
                ctx.Process(
                    target=_ws_clients,
                    args=(ws_url, args.ws_clients, stop, q, ready),
                    name="ws-clients",
                )
            )
            if not args.no_browser and os.path.exists(chromium.PATH):
                procs.append(ctx.Process(target=_browser, args=(console.viser_url, stop, q, ready)))
            else:
                result["browser"] = "not run"
        else:
            for _ in range(3):
                procs.append(
                    ctx.Process(target=_shm_reader, args=(handle.shm_name, stop, q, ready))
                )
        # cv2 (imported by the console) puts its own folder on sys.path, and a spawned
        # child inherits sys.path: there cv2/typing would shadow the stdlib's typing.
        saved_path = list(sys.path)
        sys.path[:] = [x for x in sys.path if not x.rstrip("/").endswith("cv2")]
        try:
            for p in procs:
                p.start()
        finally:
            sys.path[:] = saved_path
        # measure only once every client is connected (or 90 s passed)
        expected = sum(args.ws_clients if p.name == "ws-clients" else 1 for p in procs)
        joined = []
        end = time.monotonic() + 90.0
        while len(joined) < expected and time.monotonic() < end:
            with contextlib.suppress(Exception):
                joined.append(ready.get(timeout=0.5))
        result["clients_connected"] = joined
        handle.reset_loop_stats()
        handle.submit(StartTrial(who="bench"))  # one trial, recorded for the whole window
        t0 = time.monotonic()
        while time.monotonic() - t0 < args.seconds:
            time.sleep(0.25)
        snap = handle.snapshot()
        stop.set()
        handle.submit(StopTrial(who="bench"))
        time.sleep(0.2)
        clients = []
        end = time.monotonic() + 60.0
        while len(clients) < len(procs) and time.monotonic() < end:
            try:
                clients.append(q.get(timeout=0.5))
            except Exception:  # noqa: BLE001 - queue.Empty; a crashed client never reports
                if not any(p.is_alive() for p in procs) and q.empty():
                    break
        for p in procs:
            p.join(timeout=10)
            if p.is_alive():
                p.terminate()
        result["clients"] = clients
        result["faults_at_end"] = list(snap.faults)
        result["trial_state_at_end"] = snap.trial_state
    finally:
        if console is not None:
            with contextlib.redirect_stdout(sys.stderr):  # viser prints "Server stopped"
                console.close()
        report = handle.close() if handle is not None else None
    report = report or {}
    from app.runtime.recorder import read_trial
    from app.runtime.study_index import StudyIndex, study_dir

    folder = study_dir(rec_dir, system_cfg.runtime.study)
    with StudyIndex(folder) as idx:
        trials = idx.trials()
    rows = sum(len(read_trial(folder / t["trace_dir"])["haptic"]) for t in trials)
    result["trials_recorded"] = len(trials)
    result["trials_complete"] = sum(bool(t["complete"]) for t in trials)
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
            # publishing in the core process: Snapshot build + shared-memory write (us)
            "publish_rate_hz": rt_cfg.publish_rate_hz,
            "publish_on_gaze": rt_cfg.publish_on_gaze,
            "publish_measured_hz": report.get("publish_hz"),
            "snapshot_build_p50_us": report.get("snapshot_build_p50_us"),
            "snapshot_build_p99_us": report.get("snapshot_build_p99_us"),
            "shm_write_p50_us": report.get("shm_write_p50_us"),
            "shm_write_p99_us": report.get("shm_write_p99_us"),
            "shm_write_max_us": report.get("shm_write_max_us"),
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
