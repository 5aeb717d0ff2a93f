"""Core death and restart: time from ``kill -9`` of the core process to the handle's
snapshot showing it dead, and the time a restart takes (until the new core, e-stopped,
has published), over several runs. SIMULATION (the MuJoCo scene, as ``gazeguide demo``
builds it) unless ``--fake``.

Two detection figures per kill: ``watch`` (the handle's watch thread, on the process's
sentinel; what the log and the index marking follow) and ``snapshot`` (a caller polling
``snapshot()`` every ``--poll-ms``, as the status endpoint and the console do). A
trial is running (and recorded unless ``--no-record``) at each kill.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import tempfile
import time

import numpy as np


def _pct(a: list[float]) -> dict[str, float]:
    x = np.asarray(a, dtype=float) * 1e3
    return {
        "p50_ms": float(np.percentile(x, 50)),
        "max_ms": float(x.max()),
        "min_ms": float(x.min()),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--poll-ms", type=float, default=1.0)
    ap.add_argument("--fake", action="store_true", help="fake devices instead of the simulation")
    ap.add_argument("--no-record", action="store_true")
    args = ap.parse_args()
    if not 1 <= args.runs <= 50:
        ap.error("--runs must be in 1..50")

    os.environ.setdefault("MUJOCO_GL", "egl")
    from app.runtime.api import Rearm, StartTrial
    from app.system.config import load_system_config
    from app.system.runtime import start_runtime

    overrides = ["runtime.realtime.priority_enabled=false"]
    if args.fake:
        overrides += [f"devices.{k}.type=fake" for k in ("gaze", "haptic", "depth", "robot")]
        overrides.append("devices.gaze.fixate_px=[400, 300]")
    cfg = load_system_config(None, overrides)
    rec_dir = tempfile.mkdtemp(prefix="gazeguide-bench-restart-")
    t0 = time.monotonic()
    h = start_runtime(cfg, record=not args.no_record, recording_dir=rec_dir, trial_monitor=False)
    start_s = time.monotonic() - t0
    watch_s: list[float] = []
    snap_s: list[float] = []
    restart_s: list[float] = []
    estopped_after_restart = []
    poll = args.poll_ms / 1e3
    try:
        for _ in range(args.runs):
            h.submit(StartTrial(who="bench"))
            end = time.monotonic() + 30.0
            while h.snapshot().trial_state != "running" and time.monotonic() < end:
                time.sleep(0.01)
            time.sleep(0.5)  # a trial with some data in it
            k = time.monotonic()
            os.kill(h.core_pid, signal.SIGKILL)
            end = k + 10.0
            while h.snapshot().extra["core"]["alive"] and time.monotonic() < end:
                time.sleep(poll)
            snap_s.append(time.monotonic() - k)
            while h.core_info()["alive"] and time.monotonic() < end:
                time.sleep(poll)
            died = h.core_death_noticed_at_s
            watch_s.append((died if died is not None else time.monotonic()) - k)
            r0 = time.monotonic()
            h.restart()
            restart_s.append(time.monotonic() - r0)
            estopped_after_restart.append(bool(h.snapshot().estop))
            h.submit(Rearm(who="bench"))
            time.sleep(0.3)
    finally:
        h.close()
    out = {
        "simulation": True,
        "devices": "fake" if args.fake else "sim",
        "recording": not args.no_record,
        "runs": args.runs,
        "poll_interval_ms": args.poll_ms,
        "first_start_s": start_s,
        "kill_to_dead_in_snapshot": _pct(snap_s),
        "kill_to_dead_in_watch": _pct(watch_s),
        "restart": {k.replace("_ms", "_s"): v / 1e3 for k, v in _pct(restart_s).items()},
        "estopped_after_every_restart": all(estopped_after_restart),
        "load_avg_1min": os.getloadavg()[0],
    }
    if args.json:
        print(json.dumps(out))
    else:
        json.dump(out, sys.stdout, indent=2)
        print()


if __name__ == "__main__":
    main()
