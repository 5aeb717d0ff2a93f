"""Benchmark of the headless simulated trial (SIMULATION): real-time factor (simulated
seconds per wall second) per task and assistance mode, and the physics step cost.

    .venv/bin/python bench/sim.py --json [--seeds 2] [--max-sim-s 20]

Prints one JSON object. Timings depend on the machine's load; say what else was running.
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
    rtf = {}
    for task in ("grasping", "cutting"):
        for assist in ("none", "guidance", "boundary"):
            factors = []
            for seed in range(args.seeds):
                r = run_trial(task=task, assist=assist, seed=seed, max_sim_s=args.max_sim_s)
                factors.append(r.sim_time_s / max(r.wall_time_s, 1e-9))
            rtf[f"{task}_{assist}"] = round(statistics.median(factors), 2)
    out["real_time_factor_median"] = rtf
    out["real_time_factor_min"] = min(rtf.values())
    if args.json:
        print(json.dumps(out))
    else:
        for k, v in out.items():
            print(f"{k}: {v}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
