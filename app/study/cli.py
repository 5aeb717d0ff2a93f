"""``gazeguide study ...``: plan, run, report and sweep user studies."""

from __future__ import annotations

import argparse
import json
import os
import sys


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "study",
        help="user studies: plan, run (people or simulated operators), report, sweep",
        description="The paper's study protocol from a config (configs/study.yaml), its "
        "storage in runs/<study>/study.sqlite, its analysis and figures, and the "
        "boundary-parameter sweep.",
    )
    sub = p.add_subparsers(dest="study_command", metavar="STUDY_COMMAND", required=True)

    plan = sub.add_parser("plan", help="print the study's schedule (participant order, seeds)")
    _config_args(plan)
    plan.add_argument("--json", action="store_true", help="one JSON object per line")
    plan.set_defaults(func=_plan)

    run = sub.add_parser(
        "run",
        help="run or resume a study (headless, simulated operators)",
        description="Run every planned trial not yet complete; a rerun resumes. Trials "
        "with people are run from the console (gazeguide study supervise CONFIG).",
    )
    _config_args(run)
    run.add_argument(
        "--simulated", action="store_true", help="simulated operators (SIMULATION), headless"
    )
    run.add_argument("--workers", type=int, default=1, help="local worker processes")
    run.add_argument("--ray", default=None, metavar="ADDRESS", help="run on a Ray cluster")
    run.add_argument("--no-progress", action="store_true", help="no progress bar")
    run.set_defaults(func=_run)

    report = sub.add_parser("report", help="statistics and figures of a study folder")
    report.add_argument("dir", metavar="DIR", help="the study's folder (runs/<study>)")
    report.add_argument("--json", action="store_true", help="print the statistics as JSON")
    report.add_argument(
        "--html",
        nargs="?",
        const="",
        default=None,
        metavar="FILE",
        help="write the HTML report (default DIR/report/report.html) with its PNG figures",
    )
    report.set_defaults(func=_report)

    replay = sub.add_parser(
        "replay",
        help="play recorded trials back in a console of their own",
        description="Serve a console (own ports; a live console is not disturbed) that "
        "replays the recorded trials of a study folder: trial list, timeline, play/pause, "
        "0.25-4x.",
    )
    replay.add_argument("dir", metavar="DIR", help="the study's folder (runs/<study>)")
    replay.add_argument("--trial", type=int, default=None, help="trial id to start with")
    replay.add_argument(
        "--host", default="127.0.0.1", help="address to listen on (default 127.0.0.1)"
    )
    replay.add_argument("--port", type=int, default=8090, help="viser port (default 8090)")
    replay.add_argument("--api-port", type=int, default=8010, help="API port (default 8010)")
    replay.add_argument(
        "--token", default=None, help="supervisor token of the console (default: random)"
    )
    replay.set_defaults(func=_replay)

    sup = sub.add_parser(
        "supervise",
        help="run a study with people from the console: the supervisor steps through it",
        description="Start the runtime (the devices of the study's system config; the "
        "simulation by default) and the console with a study panel: the next participant, "
        "condition and trial, the study's progress; start, mark the outcome, count "
        "attempts, abort, write the report. Every trial is recorded into runs/<study>/.",
    )
    _config_args(sup)
    sup.add_argument("--task", choices=("grasping", "cutting"), default=None,
                     help="the task this console runs (default: the next trial's)")  # fmt: skip
    sup.add_argument("--host", default="127.0.0.1", help="address to listen on (default 127.0.0.1)")
    sup.add_argument("--port", type=int, default=8080, help="viser port (default 8080)")
    sup.add_argument("--api-port", type=int, default=8000, help="API port (default 8000)")
    sup.add_argument(
        "--estop-port", type=int, default=8001, help="the e-stop station's port (default 8001)"
    )
    sup.add_argument(
        "--token", default=None, help="supervisor token (default: a random one, printed)"
    )
    sup.set_defaults(func=_supervise)

    from app.study.sweep_cli import register_sweep

    register_sweep(sub)


def _config_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("config", metavar="CONFIG", help="study YAML (e.g. configs/study.yaml)")
    p.add_argument(
        "--set", action="append", default=[], metavar="KEY=VALUE", help="override a study key"
    )
    p.add_argument(
        "--runs-dir", default="runs", help="folder holding the study folders (default runs)"
    )


def _load(args):
    from app.study.config import load_study_config

    return load_study_config(args.config, args.set)


def _plan(args) -> int:
    from app.config.base import ConfigError
    from app.study.protocol import schedule

    try:
        cfg = _load(args)
    except ConfigError as exc:
        print(f"gazeguide study plan: {exc}", file=sys.stderr)
        return 2
    for t in schedule(cfg):
        c = t.condition
        if args.json:
            row = {
                "participant": t.participant,
                "position": t.position,
                "task": c.task,
                "assistance": c.assistance,
                "intent_adjusted": c.intent_adjusted,
                "trial_index": t.trial_index,
                "seed": t.seed,
            }
            print(json.dumps(row))
        else:
            print(
                f"{t.participant} #{t.position + 1:>3}: {c.task:<8} {c.label:<40} "
                f"trial {t.trial_index + 1}  seed {t.seed}"
            )
    return 0


def _run(args) -> int:
    os.environ.setdefault("MUJOCO_GL", "egl")
    from app.config.base import ConfigError
    from app.study.study import run_simulated_study

    try:
        cfg = _load(args)
    except ConfigError as exc:
        print(f"gazeguide study run: {exc}", file=sys.stderr)
        return 2
    if not args.simulated:
        print(
            "gazeguide study run: trials with people are run by the supervisor in the "
            "console (gazeguide study supervise CONFIG); add --simulated to run the study "
            "headless with simulated operators",
            file=sys.stderr,
        )
        return 2
    if args.workers < 1:
        print("gazeguide study run: --workers must be >= 1", file=sys.stderr)
        return 2
    try:
        summary = run_simulated_study(
            cfg,
            runs_dir=args.runs_dir,
            workers=args.workers,
            ray_address=args.ray,
            progress=not args.no_progress,
        )
    except ConfigError as exc:
        print(f"gazeguide study run: {exc}", file=sys.stderr)
        return 2
    left = summary.planned - summary.done_before - summary.ran
    state = "interrupted" if summary.interrupted else "done"
    print(
        f"SIMULATION study {cfg.name}: {state}; {summary.ran} trial(s) run now, "
        f"{summary.done_before} were already complete, {left} left; "
        f"index {summary.folder / 'study.sqlite'}",
        flush=True,
    )
    if summary.interrupted:
        print("rerun the same command to resume", file=sys.stderr)
        return 130
    return 0


def _report(args) -> int:
    from pathlib import Path

    from app.study.html_report import write_html_report
    from app.study.report import build_report, report_text

    folder = Path(args.dir)
    if not (folder / "study.sqlite").exists():
        print(f"gazeguide study report: {folder / 'study.sqlite'} does not exist", file=sys.stderr)
        return 2
    report = build_report(folder)
    if args.json:
        print(json.dumps(report, indent=1, allow_nan=False, default=str))
    else:
        print(report_text(report))
    if args.html is not None:
        out = Path(args.html) if args.html else folder / "report" / "report.html"
        write_html_report(report, out, folder=folder)
        print(f"HTML report: {out}", file=sys.stderr)
    return 0


def _replay(args) -> int:
    import signal
    import threading
    from pathlib import Path

    from app.server.console import ConsoleConfig
    from app.study.replay_console import start_replay_console

    folder = Path(args.dir)
    if not (folder / "study.sqlite").exists():
        print(f"gazeguide study replay: {folder / 'study.sqlite'} does not exist", file=sys.stderr)
        return 2
    try:
        cfg = ConsoleConfig(
            host=args.host, viser_port=args.port, api_port=args.api_port, token=args.token
        )
        console, replay = start_replay_console(folder, trial_id=args.trial, config=cfg)
    except (ValueError, OSError, RuntimeError) as exc:
        print(f"gazeguide study replay: {exc}", file=sys.stderr)
        return 2
    stop = threading.Event()
    old = {s: signal.signal(s, lambda *a: stop.set()) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        label = "SIMULATION " if replay.trial.row["simulated"] else ""
        print(f"gazeguide study replay ({label}recorded trials of {folder})", flush=True)
        print(f"  console:          {console.urls()['console']}", flush=True)
        # the panel's supervisor login (a replay is read-only: it unlocks no writes)
        print(f"  supervisor token: {console.token}", flush=True)
        print("  Ctrl-C to stop", flush=True)
        stop.wait()
    finally:
        console.close()
        for s, h in old.items():
            signal.signal(s, h)
    return 0


def _supervise(args) -> int:
    os.environ.setdefault("MUJOCO_GL", "egl")
    from app.config.base import ConfigError
    from app.server.console import ConsoleConfig
    from app.study.supervisor_console import serve_study

    try:
        cfg = _load(args)
        console_cfg = ConsoleConfig(
            host=args.host,
            viser_port=args.port,
            api_port=args.api_port,
            estop_port=args.estop_port,
            token=args.token,
        )
    except (ConfigError, ValueError) as exc:
        print(f"gazeguide study supervise: {exc}", file=sys.stderr)
        return 2
    return serve_study(
        cfg,
        runs_dir=args.runs_dir,
        task=args.task,
        console_config=console_cfg,
    )
