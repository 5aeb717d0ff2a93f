"""Benchmark of the study runner (SIMULATION): the boundary-parameter sweep of the issue,
8 paper sets x 2 tasks x 20 simulated operators x 3 trials (960 trials), on N local
worker processes, into a fresh temporary runs folder (no traces, as a sweep keeps).

    .venv/bin/python bench/study.py --json [--workers 2] [--operators 20] [--trials 3]
        [--tasks grasping,cutting] [--max-sim-s S]

Prints one JSON object: ``wall_s`` (the whole run), ``trials_per_s``,
``sim_s_total`` (simulated seconds of all trials), ``real_time_factor_per_worker``
(simulated s per wall s per worker, over the whole run: sim_s_total / (wall_s x
workers)), ``trial_real_time_factor`` (inside the trials alone: sim_s_total / the sum of
the trials' own wall times), ``workers_cpu_s`` (CPU time of the worker processes, all
together; with ``--workers 1`` the trials run in this process and it is this process's),
``cpu_real_time_factor_per_worker`` (simulated s per CPU s of a worker: sim_s_total /
workers_cpu_s, what a worker reaches with a core of its own, less dependent on what
else shares the cores), ``load_average_1min_at_start``/``_at_end`` and ``cpu_count``.
Timings depend on the machine's load; say what else was running.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
os.environ.setdefault("MUJOCO_GL", "egl")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--operators", type=int, default=20)
    ap.add_argument("--trials", type=int, default=3)
    ap.add_argument("--tasks", default="grasping,cutting")
    ap.add_argument(
        "--max-sim-s", type=float, default=None, help="cap on a trial's sim time (a smoke run)"
    )
    ap.add_argument("--progress", action="store_true", help="show the progress bar")
    args = ap.parse_args(argv)

    from app.runtime.study_index import StudyIndex
    from app.study.sweep import run_sweep

    tasks = [t for t in args.tasks.split(",") if t]
    load0 = os.getloadavg()[0]
    rows = []
    with tempfile.TemporaryDirectory(prefix="gazeguide-bench-study-") as runs:
        cpu0 = _cpu_s(args.workers)
        t0 = time.perf_counter()
        for task in tasks:
            summary = run_sweep(
                task,
                sets="paper",
                operators=args.operators,
                trials=args.trials,
                runs_dir=runs,
                workers=args.workers,
                progress=args.progress,
                max_sim_s=args.max_sim_s,
            )
            with StudyIndex(summary.folder) as idx:
                rows += idx.trials()
            if summary.interrupted:  # Ctrl-C: no figures from a part of the sweep
                print("bench/study.py: interrupted", file=sys.stderr)
                return 130
        wall = time.perf_counter() - t0
        workers_cpu = _cpu_s(args.workers) - cpu0
    sim_total = sum(r["sim_time_s"] or 0.0 for r in rows)
    trial_wall = sum(r["wall_s"] or 0.0 for r in rows)
    out = {
        "simulated": True,
        "label": "SIMULATION",
        "trials": len(rows),
        "aborted": sum(r["outcome"] == "aborted" for r in rows),
        "tasks": tasks,
        "sets": 8,
        "operators": args.operators,
        "trials_per_operator": args.trials,
        "max_sim_s": args.max_sim_s,
        "workers": args.workers,
        "wall_s": round(wall, 2),
        "trials_per_s": round(len(rows) / wall, 3),
        "sim_s_total": round(sim_total, 1),
        "real_time_factor_per_worker": round(sim_total / (wall * args.workers), 2),
        "trial_real_time_factor": round(sim_total / max(trial_wall, 1e-9), 2),
        "workers_cpu_s": round(workers_cpu, 2),
        "cpu_real_time_factor_per_worker": round(sim_total / max(workers_cpu, 1e-9), 2),
        "mean_trial_sim_s": round(sim_total / max(len(rows), 1), 2),
        "load_average_1min_at_start": round(load0, 2),
        "load_average_1min_at_end": round(os.getloadavg()[0], 2),
        "cpu_count": os.cpu_count(),
    }
    if args.json:
        print(json.dumps(out))
    else:
        for k, v in out.items():
            print(f"{k}: {v}")
    return 0


def _cpu_s(workers: int) -> float:
    """CPU seconds (user + system) of the trials so far: of the reaped worker processes
    (the runner waits for its pool to exit), or of this process with one worker."""
    who = resource.RUSAGE_CHILDREN if workers > 1 else resource.RUSAGE_SELF
    r = resource.getrusage(who)
    return r.ru_utime + r.ru_stime


if __name__ == "__main__":
    sys.exit(main())
