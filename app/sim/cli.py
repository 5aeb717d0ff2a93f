"""``gazeguide trial``: one whole simulated trial, headless (simulation)."""

from __future__ import annotations

import argparse
import json
import os
import sys


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "trial",
        help="run one simulated trial (MuJoCo scene, simulated eye and hand, real controller)",
        description=(
            "Run one whole trial with the simulated devices and the real controller and "
            "print its result. Everything reported is SIMULATION."
        ),
    )
    p.add_argument("--task", choices=("grasping", "cutting"), required=True)
    p.add_argument("--assist", choices=("none", "guidance", "boundary"), required=True)
    p.add_argument(
        "--no-intent",
        action="store_true",
        help="assistance without intent adjustment (guidance gain 1, the task's boundary)",
    )
    p.add_argument("--seed", type=int, default=0, help="trial seed (layout, participant, noise)")
    p.add_argument("--headless", action="store_true", help="no console (the only mode here)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--config", default=None, help="simulation YAML (default configs/sim.yaml)")
    p.add_argument(
        "--set", action="append", default=[], metavar="KEY=VALUE", help="override a sim config key"
    )
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    os.environ.setdefault("MUJOCO_GL", "egl")
    from app.config.base import ConfigError
    from app.sim.config import load_sim_config
    from app.sim.trial import run_trial

    try:
        cfg = load_sim_config(args.config, args.set)
    except ConfigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    result = run_trial(
        task=args.task,
        assist=args.assist,
        intent_adjusted=not args.no_intent,
        seed=args.seed,
        sim_config=cfg,
    )
    d = result.to_json_dict()
    if args.json:
        print(json.dumps(d))
    else:
        outcome = "success" if d["success"] else f"failure ({d['failure_reason']})"
        print(
            f"SIMULATION trial {d['task']}/{d['assist']}"
            f"{'' if d['intent_adjusted'] else ' (no intent)'} seed {d['seed']}: {outcome}, "
            f"task time {d['time_s']:.2f} s, {d['attempts']} attempt(s), "
            f"{d['sim_time_s']:.1f} s simulated in {d['wall_time_s']:.2f} s wall"
        )
    return 0
