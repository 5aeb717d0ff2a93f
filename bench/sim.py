"""Benchmark of the headless simulated trial (SIMULATION): real-time factor (simulated
seconds per wall second) per task and assistance mode, and the physics step cost.

    .venv/bin/python bench/sim.py --json [--seeds 2] [--max-sim-s 20]

Prints one JSON object: wall-clock real-time factors (simulated s per wall s) and the
same per CPU second of this process (``cpu_real_time_factor_*``, less dependent on what
else shares the cores), with the 1-minute load average at the start. Timings depend on
the machine's load; say what else was running.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
os.environ.setdefault("MUJOCO_GL", "egl")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--seeds", type=int, default=2)
    ap.add_argument("--max-sim-s", type=float, default=20.0)
    args = ap.parse_args(argv)

    import mujoco

    from app.system.config import SystemConfig
    from app.system.trial import run_trial as run_system_trial

    def run_trial(**kw):
        return run_system_trial(SystemConfig(), **kw)

    from app.system.build import build_sim_devices

    out: dict = {"simulated": True, "seeds": args.seeds, "max_sim_s": args.max_sim_s}
    # physics step alone and the world's whole tick (hand, eye, arm controller, physics)
    devices = build_sim_devices("grasping", 0)
    world = devices.sim.world
    m, d = world.model, world.data
    t0 = time.perf_counter()
    for _ in range(2000):
        mujoco.mj_step(m, d)
    out["physics_timestep_ms"] = m.opt.timestep * 1e3
    out["mj_step_mean_us"] = (time.perf_counter() - t0) / 2000 * 1e6
    t0 = time.perf_counter()
    for _ in range(3000):
        world.step(0.001)
    out["world_tick_mean_us"] = (time.perf_counter() - t0) / 3000 * 1e6

    run_trial(task="grasping", assist="none", seed=0, max_sim_s=1.0)  # warm-up (imports)
    out["load_average_1min_at_start"] = round(os.getloadavg()[0], 2)
    rtf, rtf_cpu = {}, {}
    for task in ("grasping", "cutting"):
        for assist in ("none", "guidance", "boundary"):
            factors, cpu_factors = [], []
            for seed in range(args.seeds):
                cpu0 = time.process_time()
                r = run_trial(task=task, assist=assist, seed=seed, max_sim_s=args.max_sim_s)
                cpu = time.process_time() - cpu0
                factors.append(r.sim_time_s / max(r.wall_time_s, 1e-9))
                cpu_factors.append(r.sim_time_s / max(cpu, 1e-9))
            rtf[f"{task}_{assist}"] = round(statistics.median(factors), 2)
            rtf_cpu[f"{task}_{assist}"] = round(statistics.median(cpu_factors), 2)
    out["real_time_factor_median"] = rtf
    out["real_time_factor_min"] = min(rtf.values())
    # simulated s per CPU s of this process: what the trial costs when other processes
    # share the cores (the wall-clock factor then says more about the machine's load)
    out["cpu_real_time_factor_median"] = rtf_cpu
    out["cpu_real_time_factor_min"] = min(rtf_cpu.values())
    if args.json:
        print(json.dumps(out))
    else:
        for k, v in out.items():
            print(f"{k}: {v}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
