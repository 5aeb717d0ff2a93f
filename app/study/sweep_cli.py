"""``gazeguide study sweep``: the boundary-parameter study with simulated operators."""

from __future__ import annotations

import json
import os
import sys


def register_sweep(sub) -> None:
    p = sub.add_parser(
        "sweep",
        help="boundary-parameter sweep with simulated operators (SIMULATION)",
        description="Run the safety boundary with each candidate set (theta, H, S) by the "
        "same simulated operators on the same scenes and print the failure-rate table "
        "(paper: beside the paper's people; grid: with a recommended set). Resumable.",
    )
    p.add_argument("--task", choices=("grasping", "cutting"), required=True, help="the task swept")
    p.add_argument("--sets", choices=("paper", "grid"), default="paper",
                   help="the paper's candidate sets, or a grid around them")  # fmt: skip
    p.add_argument("--operators", type=int, default=20, help="simulated operators per set")
    p.add_argument("--trials", type=int, default=3, help="trials per operator and set")
    p.add_argument("--seed", type=int, default=0, help="scene seeds")
    p.add_argument("--population-seed", type=int, default=0, help="simulated operators")
    p.add_argument("--name", default=None, help="study folder name (default sweep-TASK-SETS)")
    p.add_argument("--runs-dir", default="runs", help="folder holding the study folders")
    p.add_argument("--workers", type=int, default=1, help="trials run in parallel")
    p.add_argument("--ray", default=None, metavar="ADDRESS", help="run on this Ray cluster")
    p.add_argument("--max-sim-s", type=float, default=None, help="cap on a trial's sim time")
    p.add_argument(
        "--set", action="append", default=[], metavar="SECTION.KEY=VALUE",
        help="system config override for the trials (e.g. sim.eye.rate_hz=60)",
    )  # fmt: skip
    p.add_argument("--config", default=None, help="system config file or folder")
    p.add_argument("--json", action="store_true", help="print the table as JSON")
    p.add_argument("--no-progress", action="store_true", help="no progress line on stderr")
    p.set_defaults(func=_sweep)


def _sweep(args) -> int:
    os.environ.setdefault("MUJOCO_GL", "egl")
    from pathlib import Path

    from app.config.base import ConfigError
    from app.study.config import SystemRef
    from app.study.sweep import run_sweep, sweep_table, sweep_text

    if args.workers < 1 or args.operators < 1 or args.trials < 1:
        print(
            "gazeguide study sweep: --workers, --operators, --trials must be >= 1", file=sys.stderr
        )
        return 2
    try:
        summary = run_sweep(
            args.task,
            sets=args.sets,
            operators=args.operators,
            trials=args.trials,
            runs_dir=args.runs_dir,
            name=args.name,
            seed=args.seed,
            population_seed=args.population_seed,
            workers=args.workers,
            ray_address=args.ray,
            system=SystemRef(config=args.config, set=tuple(args.set)),
            max_sim_s=args.max_sim_s,
            progress=not args.no_progress,
        )
    except (ConfigError, ValueError) as exc:
        print(f"gazeguide study sweep: {exc}", file=sys.stderr)
        return 2
    table = sweep_table(Path(summary.folder))
    if args.json:
        print(json.dumps(table, indent=1, allow_nan=False))
    else:
        print(sweep_text(table))
    if summary.interrupted:
        print("interrupted: rerun the same command to resume", file=sys.stderr)
        return 130
    return 0
