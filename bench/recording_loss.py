"""Benchmark of recording loss in the real-time runtime (SIMULATION).

1. ``--trials`` (20) trials of ``--trial-s`` seconds each, recorded, with the simulated
   system as ``gazeguide demo`` builds it (MuJoCo world, simulated eye and operator; the
   core in its own process, the recorder in its own). Reports the rows the recorder
   found missing (sequence numbers and nominal rates, per stream), the trials marked
   complete, and the recorder's dropped-row counter and largest lag seen.
2. ``--kills`` (5) runs where the core process is killed with SIGKILL mid-trial. These
   use the fake devices on the wall clock (``time.monotonic``, the same clock in every
   process), so the lost tail is measured on one clock: the later of the kill's time and
   the core's last snapshot, minus the newest haptic row on disk (a lower bound by at
   most the signal's delivery, microseconds). Reports the tail per run (ms), the worst,
   and what the study index states for each; the issue's bound is 100 ms. The core and
   the recorder run as shipped (SCHED_FIFO when granted, the recorder below the core).

    .venv/bin/python bench/recording_loss.py --json
    .venv/bin/python bench/recording_loss.py --json --trials 5 --kills 2 --trial-s 1

No console or browsers run here (bench/soak.py runs the recorder beside them).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import shutil
import signal
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

from app.runtime.api import StartTrial, StopTrial  # noqa: E402
from app.runtime.study_index import LOSS_STREAMS, StudyIndex  # noqa: E402


def _wait(pred, timeout_s: float = 30.0):
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        v = pred()
        if v:
            return v
        time.sleep(0.005)
    raise TimeoutError("condition not met in time")


def simulated_trials(n: int, trial_s: float, root: str) -> dict:
    from app.system.config import load_system_config
    from app.system.runtime import start_runtime

    cfg = load_system_config(None, ["runtime.recording.enabled=true"])
    # no trial monitor: each trial runs its full length and is stopped by the bench
    h = start_runtime(cfg, recording_dir=root, trial_monitor=False)
    max_lag = 0.0
    try:
        _wait(lambda: h.ticks() > 500, 60.0)
        for _ in range(n):
            h.submit(StartTrial(who="bench"))
            _wait(lambda: h.snapshot().trial_state == "running")
            end = time.monotonic() + trial_s
            while time.monotonic() < end:
                max_lag = max(max_lag, h.snapshot().extra["recorder"]["lag_s"])
                time.sleep(0.02)
            number = h.snapshot().trial_number
            h.submit(StopTrial(who="bench"))
            _wait(lambda: h.snapshot().trial_state == "stopped")
            _wait(lambda n=number: _closed(root, cfg.runtime.study, n), 120.0)
        health = h.snapshot().extra["recorder"]
    finally:
        h.close()
    with StudyIndex(Path(root) / cfg.runtime.study) as idx:
        rows = idx.trials()
    per_stream = {
        s: {
            "rows_missing": sum(r[f"{s}_rows_missing"] or 0 for r in rows),
            "seconds_missing_s": round(sum(r[f"{s}_seconds_missing"] or 0.0 for r in rows), 6),
            "trials_with_holes": sum(1 for r in rows if (r[f"{s}_rows_missing"] or 0) > 0),
        }
        for s in LOSS_STREAMS
    }
    return {
        "trials": len(rows),
        "trial_s": trial_s,
        "trials_complete": sum(r["complete"] for r in rows),
        "rows_missing_total": sum(v["rows_missing"] for v in per_stream.values()),
        "holes_per_stream": per_stream,
        "recorder_dropped_rows": health["dropped_rows"],
        "recorder_max_lag_s": round(max_lag, 4),
        "recorder_alive_at_end": health["alive"],
    }


def _closed(root: str, study: str, number: int) -> bool:
    with StudyIndex(Path(root) / study) as idx:
        rows = idx.trials("trial_number = ?", (number,))
    return bool(rows) and rows[-1]["closed_t_s"] is not None


def kill_runs(n: int, root: str) -> dict:
    from app.runtime.config import RuntimeConfig
    from app.runtime.fakes import fake_core_factory, fake_device_factory
    from app.runtime.process import start_runtime
    from app.runtime.recorder import read_trial

    lost_ms = []
    stated_ms = []
    for i in range(n):
        folder = Path(root) / f"kill{i}"
        h = start_runtime(
            device_factory=fake_device_factory,
            core_factory=fake_core_factory,
            runtime_config=RuntimeConfig(),  # as shipped: SCHED_FIFO core and recorder
            record=True,
            recording_dir=str(folder),
        )
        try:
            _wait(lambda h=h: h.ticks() > 300)
            h.submit(StartTrial(who="bench"))
            _wait(lambda h=h: h.snapshot().trial_state == "running")
            time.sleep(1.0 + 0.037 * i)  # kill at a different phase of the flush each run
            t_kill = time.monotonic()
            os.kill(h.core_pid, signal.SIGKILL)
            _wait(lambda h=h: not h.core_alive)
            final_t = h.snapshot().t_s  # the core's last published time (after t_kill, may be)
            with StudyIndex(folder / "default") as idx:
                row = _wait(lambda i=idx: (t := i.trials()) and t[0]["recording_error"] and t[0])
        finally:
            h.close()
        haptic = read_trial(folder / "default" / row["trace_dir"])["haptic"]
        # the core ran at least until t_kill and until its last snapshot: from the later
        # of the two, back to the newest row on disk, is lost for sure
        lost_ms.append(round((max(t_kill, final_t) - float(haptic["t_s"].max())) * 1e3, 2))
        stated_ms.append(round((row["haptic_seconds_missing"] or 0.0) * 1e3, 2))
    return {
        "kills": n,
        "lost_tail_ms_per_run": lost_ms,
        "lost_tail_ms_worst": max(lost_ms) if lost_ms else None,
        # what the trial's row says is missing: the tail up to the last snapshot plus
        # any batch dropped earlier in the trial
        "haptic_missing_stated_in_index_ms_per_run": stated_ms,
        "bound_ms": 100.0,
        "within_bound": all(v <= 100.0 for v in lost_ms),
        "clock": "fake devices on time.monotonic (exact tail)",
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--trials", type=int, default=20)
    ap.add_argument("--trial-s", type=float, default=3.0)
    ap.add_argument("--kills", type=int, default=5)
    args = ap.parse_args()
    root = tempfile.mkdtemp(prefix="gazeguide-recloss-")
    t0 = time.monotonic()
    try:
        out = {"simulation": True, "label": "SIMULATION"}
        if args.trials:
            out["recorded_trials"] = simulated_trials(args.trials, args.trial_s, root)
        out["core_kill"] = kill_runs(args.kills, root)
        out["wall_s"] = round(time.monotonic() - t0, 1)
        out["load_1min"] = round(os.getloadavg()[0], 2)
    finally:
        with contextlib.suppress(OSError):
            shutil.rmtree(root)
    if args.json:
        print(json.dumps(out))
    else:
        print(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
