"""Device watchdog: how long after the core stops commanding the haptic device outputs
zero force, measured on the fake Touch (its servo thread at 1 kHz) in the device process.

Each repeat starts a stand-in core (this script with ``--as-core``: 1 N at ~1 kHz, a
robot command at 20 Hz) which starts the device process; once force flows, the core is
frozen (SIGSTOP) or killed (SIGKILL), and the zero force / arm stop are read from the
fake SDKs' event logs (``time.monotonic()``, shared by the processes). The force timeout
is the default 5 ms, the robot timeout 0.15 s; the numbers include the fake servo
thread's tick and the scheduling of 2-3 processes on this machine.

Usage: ``python bench/device_watchdog.py [--json] [--repeats N]``.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from app.devices.base import RobotCommand  # noqa: E402
from app.devices.haptic.config import TouchHapticConfig  # noqa: E402
from app.devices.robot.config import KortexRobotConfig  # noqa: E402
from app.devices.sdk_fakes.eventlog import read_events  # noqa: E402
from app.devices.sdk_fakes.factories import FakeSdkOptions  # noqa: E402
from app.devices.watchdog.process import DeviceProcessSpec  # noqa: E402
from app.devices.watchdog.proxies import start_device_process  # noqa: E402

GUARD_S = 30.0


def as_core(log_path: str) -> None:
    spec = DeviceProcessSpec(
        haptic_factory="app.devices.sdk_fakes.factories:touch_on_fake_sdk",
        haptic_config=TouchHapticConfig(),
        robot_factory="app.devices.sdk_fakes.factories:kortex_on_fake_sdk",
        robot_config=KortexRobotConfig(),
        context=FakeSdkOptions(log_path=log_path),
    )
    dp = start_device_process(spec)
    dp.haptic.connect()
    dp.robot.connect()
    print(f"device_pid {dp.pid}", flush=True)
    end, next_robot = time.monotonic() + 120.0, 0.0
    while time.monotonic() < end:
        dp.haptic.write_force((1.0, 0.0, 0.0))
        if time.monotonic() >= next_robot:
            dp.robot.command(RobotCommand(tool_pos_world_m=(0.5, 0.0, 0.3), gripper_closed=False))
            next_robot = time.monotonic() + 0.05
        time.sleep(0.0005)


def _first_after(log: Path, t: float, name: str, *, zero: bool | None = None) -> float | None:
    for ts, n, vals in read_events(log):
        if ts <= t or n != name:
            continue
        if zero is None or (sum(abs(float(v)) for v in vals) == 0.0) == zero:
            return ts
    return None


def one(sig: int, tmp: Path, i: int) -> tuple[float | None, float | None, float]:
    log = tmp / f"run{i}.log"
    core = subprocess.Popen(
        [sys.executable, __file__, "--as-core", str(log)], stdout=subprocess.PIPE, text=True
    )
    try:
        dev_pid = int(core.stdout.readline().split()[1])
        end = time.monotonic() + GUARD_S
        while time.monotonic() < end and _first_after(log, 0.0, "twist") is None:
            time.sleep(0.01)
        time.sleep(0.2)
        t = time.monotonic()
        core.send_signal(sig)
        end = time.monotonic() + 2.0
        while time.monotonic() < end and _first_after(log, t, "stop") is None:
            time.sleep(0.01)
        return _first_after(log, t, "force", zero=True), _first_after(log, t, "stop"), t
    finally:
        core.send_signal(signal.SIGCONT)
        core.kill()
        core.wait(GUARD_S)
        end = time.monotonic() + GUARD_S
        while time.monotonic() < end and Path(f"/proc/{dev_pid}").exists():
            state = Path(f"/proc/{dev_pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
            if state == "Z":
                break
            time.sleep(0.01)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--as-core", metavar="LOG", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.as_core:
        as_core(args.as_core)
        return
    out: dict = {"repeats": args.repeats, "load_avg_1min": os.getloadavg()[0]}
    with tempfile.TemporaryDirectory() as d:
        for name, sig in (("sigstop", signal.SIGSTOP), ("sigkill", signal.SIGKILL)):
            force_ms, stop_ms, missing = [], [], 0
            for i in range(args.repeats):
                f, s, t = one(sig, Path(d), i)
                if f is None or s is None:
                    missing += 1
                    continue
                force_ms.append((f - t) * 1e3)
                stop_ms.append((s - t) * 1e3)
            if force_ms:
                out[f"{name}_zero_force_ms_median"] = round(statistics.median(force_ms), 2)
                out[f"{name}_zero_force_ms_max"] = round(max(force_ms), 2)
                out[f"{name}_arm_stop_ms_median"] = round(statistics.median(stop_ms), 1)
                out[f"{name}_arm_stop_ms_max"] = round(max(stop_ms), 1)
            out[f"{name}_runs_without_both"] = missing
    if args.json:
        print(json.dumps(out))
    else:
        for k, v in out.items():
            print(f"{k}: {v}")


if __name__ == "__main__":
    main()
