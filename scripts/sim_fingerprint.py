"""Fingerprint of headless simulated trials (SIMULATION), for checking that a speed-up
left the simulated behaviour unchanged: runs a fixed set of tasks x conditions x seeds
(and a few study-style jobs: a population member, a replaced boundary) and writes, per
trial, every field of its result and the final state of its world (joint positions and
velocities, the hand's stylus position and velocity, the tool, the clock), floats in
full (``repr``), so two runs compare with ``diff`` or ``cmp``.

    .venv/bin/python scripts/sim_fingerprint.py OUT.json [--seeds 3] [--max-sim-s 30]
    cmp before.json after.json

Not a test: no figures are pinned; equal files before and after a change are the check.
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import json
import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
os.environ.setdefault("MUJOCO_GL", "egl")

from app.study.config import StudyConfig  # noqa: E402
from app.study.protocol import conditions_for_task  # noqa: E402

# the study protocol's conditions (SPEC 8), the same for both tasks: no assistance, then
# each aid with and without intent adjustment
CONDITIONS = tuple(
    (c.assistance, c.intent_adjusted) for c in conditions_for_task(StudyConfig(), "grasping")
)


def _floats(values) -> list[str]:
    return [repr(float(v)) for v in values]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out", help="where to write the fingerprint (JSON)")
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--max-sim-s", type=float, default=30.0)
    args = ap.parse_args(argv)

    import app.system.trial as system_trial
    from app.study.config import SystemRef
    from app.study.execute import TrialJob, execute_trial
    from app.system.config import SystemConfig

    worlds: list = []
    build_devices = system_trial.build_devices

    def capturing_build_devices(*a, **kw):
        devices = build_devices(*a, **kw)
        worlds.append(devices.sim.world)
        return devices

    # the world each trial ran in, to fingerprint its final state (this script only)
    system_trial.build_devices = capturing_build_devices

    def world_state(world) -> dict:
        d = world.data
        state = {
            "t_s": repr(float(world.t_s)),
            "qpos": _floats(d.qpos),
            "qvel": _floats(d.qvel),
            "tool_world_m": _floats(world.tool_world_m()),
            "stylus_device_m": _floats(world.operator.x),
            "stylus_vel_device_m_s": _floats(world.operator.v),
            "ctrl": _floats(d.ctrl),
        }
        return state

    trials = []
    cpu0, wall0 = time.process_time(), time.perf_counter()
    sim_total = 0.0
    for task in ("grasping", "cutting"):
        for assist, intent in CONDITIONS:
            for seed in range(args.seeds):
                r = system_trial.run_trial(
                    SystemConfig(),
                    task=task,
                    assist=assist,
                    intent_adjusted=intent,
                    seed=seed,
                    max_sim_s=args.max_sim_s,
                )
                fields = dataclasses.asdict(r)
                fields.pop("wall_time_s")
                sim_total += r.sim_time_s
                trials.append(
                    {
                        "result": json.loads(json.dumps(fields, default=repr)),
                        **world_state(worlds[-1]),
                    }
                )
                print(
                    f"{task:8s} {assist:8s} intent={int(intent)} seed={seed}: "
                    f"success={r.success} time_s={r.time_s} attempts={r.attempts} "
                    f"retargets={r.retargets}",
                    file=sys.stderr,
                )
    # the study runner's path: a population member and a replaced boundary (a sweep's)
    jobs = [
        TrialJob(
            trial_id=i,
            task=task,
            assistance="boundary",
            intent_adjusted=bool(i % 2),
            seed=1000 + i,
            population_member=7 + i,
            system=SystemRef(),
            boundary_m_deg=boundary,
            max_sim_s=args.max_sim_s,
        )
        for i, (task, boundary) in enumerate(
            [
                ("grasping", (0.02, 0.05, 30.0)),
                ("grasping", None),
                ("cutting", (0.03, 0.08, 45.0)),
                ("cutting", None),
            ]
        )
    ]
    for job in jobs:
        o = execute_trial(job)
        fields = dataclasses.asdict(o)
        fields.pop("wall_s")
        sim_total += o.sim_time_s or 0.0
        trials.append(
            {"job": dataclasses.asdict(job), "outcome": fields, **world_state(worlds[-1])}
        )
        print(f"job {job.trial_id}: {o.outcome} time_s={o.time_s}", file=sys.stderr)
    cpu, wall = time.process_time() - cpu0, time.perf_counter() - wall0
    text = json.dumps({"simulated": True, "trials": trials}, indent=1, default=repr)
    Path(args.out).write_text(text)
    print(
        json.dumps(
            {
                "trials": len(trials),
                "sha256": hashlib.sha256(text.encode()).hexdigest(),
                "sim_s_total": round(sim_total, 3),
                "cpu_s": round(cpu, 2),
                "wall_s": round(wall, 2),
                "cpu_real_time_factor": round(sim_total / cpu, 2),
                "load_average_1min_at_end": round(os.getloadavg()[0], 2),
            }
        )
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
