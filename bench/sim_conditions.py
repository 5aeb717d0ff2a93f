"""SIMULATION: every study condition over a range of seeds, headless, with the shipped
defaults; per condition the success rate, task time, close attempts, failure reasons and
target changes (``retargets``). Simulated operators, not people: nothing here is tuned to
the paper's figures.

    .venv/bin/python bench/sim_conditions.py [--json] [--seeds 20] [--processes 2]
        [--task cutting] [--rows FILE.jsonl]

Conditions: each task with no assistance, guidance and boundary, the aids with and
without intent adjustment (SPEC 8). Every condition runs the same seeds (the same scenes
and simulated participants). ``--processes`` is the number of worker processes (the
machine is shared: keep it small). ``--rows`` writes one JSON line per trial.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import sys
import time
from multiprocessing import Pool

os.environ.setdefault("MUJOCO_GL", "egl")

from app.study.config import StudyConfig  # noqa: E402
from app.study.protocol import conditions_for_task  # noqa: E402

# the study protocol's conditions (SPEC 8), the same for both tasks: no assistance, then
# each aid with and without intent adjustment
CONDITIONS = tuple(
    (c.assistance, c.intent_adjusted) for c in conditions_for_task(StudyConfig(), "grasping")
)


def _one(job: tuple[str, str, bool, int]) -> dict:
    from app.system.config import SystemConfig
    from app.system.trial import run_trial

    task, assist, intent, seed = job
    return run_trial(
        SystemConfig(), task=task, assist=assist, intent_adjusted=intent, seed=seed
    ).to_json_dict()


def summarize(rows: list[dict]) -> dict[str, dict]:
    """Per condition (``task/assist/intent|no_intent``): success rate, geometric mean task
    time of successes (s), mean attempts, failure reasons, median and max retargets."""
    out: dict[str, dict] = {}
    for task in sorted({r["task"] for r in rows}):
        for assist, intent in CONDITIONS:
            rs = [
                r
                for r in rows
                if r["task"] == task
                and r["assist"] == assist
                and r["intent_adjusted"] == (intent and assist != "none")
            ]
            if not rs:
                continue
            ok = [r for r in rs if r["success"]]
            times = [r["time_s"] for r in ok if r["time_s"] > 0]
            reasons: dict[str, int] = {}
            for r in rs:
                if not r["success"]:
                    reasons[r["failure_reason"]] = reasons.get(r["failure_reason"], 0) + 1
            key = f"{task}/{assist}" + ("" if assist == "none" else ("/intent" if intent else ""))
            out[key] = {
                "trials": len(rs),
                "success_rate": round(len(ok) / len(rs), 3),
                "time_s_geomean_of_successes": round(
                    math.exp(statistics.mean(math.log(t) for t in times)), 3
                )
                if times
                else None,
                "attempts_mean": round(statistics.mean(r["attempts"] for r in rs), 3),
                "failure_reasons": reasons,
                "retargets_median": statistics.median(r["retargets"] for r in rs),
                "retargets_max": max(r["retargets"] for r in rs),
            }
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--processes", type=int, default=2)
    ap.add_argument("--task", choices=("grasping", "cutting"), default=None)
    ap.add_argument("--rows", default=None, help="write one JSON line per trial here")
    args = ap.parse_args(argv)
    tasks = (args.task,) if args.task else ("cutting", "grasping")
    jobs = [(t, a, i, s) for t in tasks for a, i in CONDITIONS for s in range(args.seeds)]
    t0 = time.perf_counter()
    with Pool(max(1, args.processes)) as pool:
        rows = pool.map(_one, jobs, chunksize=1)
    wall = time.perf_counter() - t0
    if args.rows:
        with open(args.rows, "w") as f:
            for r in rows:
                f.write(json.dumps(r) + "\n")
    sim_s = sum(r["sim_time_s"] for r in rows)
    trial_wall_s = sum(r["wall_time_s"] for r in rows)
    result = {
        "label": "SIMULATION (simulated operators, shipped defaults)",
        "seeds_per_condition": args.seeds,
        "processes": args.processes,
        "cpus": os.cpu_count(),
        "wall_s": round(wall, 1),
        "sim_time_s": round(sim_s, 1),
        "real_time_factor_per_process": round(sim_s / trial_wall_s, 2),
        "conditions": summarize(rows),
    }
    if args.json:
        print(json.dumps(result))
    else:
        print(f"{result['label']}: {args.seeds} seeds per condition")
        for k, v in result["conditions"].items():
            t = v["time_s_geomean_of_successes"]
            print(
                f"  {k:28s} success {v['success_rate']:.2f}  time {t} s  "
                f"attempts {v['attempts_mean']:.2f}  "
                f"retargets median {v['retargets_median']}  failures {v['failure_reasons']}"
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
