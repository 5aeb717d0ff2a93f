"""``gazeguide demo``, ``gazeguide serve`` and ``gazeguide trial``: each parses its
arguments, loads the one system config (``--config FILE_OR_DIR``, ``--set KEY=VALUE``)
and calls a builder of :mod:`app.system`.

- ``demo``: everything in simulation (labelled so everywhere), trials in a loop;
- ``serve``: the console for the devices the config names (``devices.*.type``);
- ``trial``: one headless simulated trial, its result printed (``--json``: one object).

``demo`` and ``serve`` print the URLs and the supervisor token and shut down on Ctrl-C
(SIGINT) or SIGTERM within about 2 s with the ports freed.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import threading

from app.config.base import ConfigError
from app.server.priority import NICE_RANGE
from app.system.cli_args import add_config_arguments, system_config_from_args
from app.system.config import SystemConfig


def register(subparsers) -> None:
    demo = subparsers.add_parser(
        "demo",
        help="run the whole loop in simulation with the browser console",
        description="Simulated eye and operator running trials in a loop, the runtime, "
        "the viser console and the HTTP API (SIMULATION). Prints the URLs and the "
        "supervisor token. --task and --seed are runtime.task and sim.seed.",
    )
    add_config_arguments(demo)
    _console_arguments(demo)
    _record_argument(demo)
    demo.add_argument(
        "--task",
        choices=("grasping", "cutting"),
        default=None,
        help="the task the demo starts with (default: runtime.task, grasping)",
    )
    demo.add_argument(
        "--seed",
        type=seed_int,
        default=None,
        help="scene seed of the first trial, 0..2^31-1 (default: sim.seed); each next "
        "trial takes the next seed",
    )
    demo.add_argument(
        "--no-loop",
        action="store_true",
        help="do not start trials automatically (by default a new trial starts a few "
        "seconds after one succeeds or fails; one stopped by a person is left stopped)",
    )
    demo.set_defaults(func=run_demo)

    serve = subparsers.add_parser(
        "serve",
        help="serve the console for a device configuration",
        description="Start the runtime for the devices the config names (devices.*.type) "
        "and serve the console.",
    )
    add_config_arguments(serve)
    _console_arguments(serve)
    _record_argument(serve)
    serve.set_defaults(func=run_serve)

    trial = subparsers.add_parser(
        "trial",
        help="run one simulated trial (MuJoCo scene, simulated eye and hand, real controller)",
        description="Run one whole trial with the simulated devices and the real "
        "controller and print its result. Everything reported is SIMULATION.",
    )
    add_config_arguments(trial)
    trial.add_argument(
        "--task",
        choices=("grasping", "cutting"),
        required=True,
        help="grasping: pick the ball off its stand among obstacles; cutting: cut the "
        "paper strip in its marked zone",
    )
    trial.add_argument(
        "--assist",
        choices=("none", "guidance", "boundary"),
        required=True,
        help="none: no haptic aid; guidance: a gentle pull toward the gaze target; "
        "boundary: a forbidden-region wall keeping the tool inside a funnel over the target",
    )
    trial.add_argument(
        "--no-intent",
        action="store_true",
        help="assistance without intent adjustment (guidance gain 1, the task's boundary)",
    )
    trial.add_argument(
        "--seed", type=seed_int, default=0, help="trial seed, 0..2^31-1 (layout, noise)"
    )
    trial.add_argument(
        "--participant",
        type=seed_int,
        default=None,
        help="simulated participant id, 0..2^31-1 (their eye and hand traits; default: "
        "sim.participant, else the seed)",
    )
    trial.add_argument(
        "--headless",
        action="store_true",
        help="accepted for scripts: a trial always runs without a console or window, on "
        "a simulated clock as fast as the CPU allows",
    )
    trial.add_argument(
        "--json", action="store_true", help="print one JSON object: " + JSON_KEYS_HELP
    )
    trial.set_defaults(func=run_trial_command)


JSON_KEYS_HELP = (
    "task, assist, intent_adjusted, seed; success (bool) and failure_reason (null, or "
    "timeout / ball_dropped / obstacle_disturbed / surroundings_hit / ...); time_s = the "
    "task time, simulated seconds from the start of the simulated operator's reach to the "
    "trial's decision (the scan of the scene and the look at the target before the reach, "
    "sim.eye.scan_duration_s + look_ahead_s = 5 s by default, are not counted); "
    "sim_time_s = the whole simulated trial, those included; wall_time_s = the real time "
    "it took; attempts = closes of the gripper or scissors. All SIMULATION"
)


def seed_int(text: str) -> int:
    """An argparse type: an integer in 0..2^31-1 (a seed or an id)."""
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") from None
    if not 0 <= v < 2**31:
        raise argparse.ArgumentTypeError(f"{v} is out of range: use 0..{2**31 - 1}")
    return v


def port_int(text: str) -> int:
    """An argparse type: a TCP port, 1..65535."""
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a port number") from None
    if not 1 <= v <= 65535:
        raise argparse.ArgumentTypeError(f"port {v} is out of range: use 1..65535")
    return v


def nice_int(text: str) -> int:
    """An argparse type: a nice value, -20..19."""
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a nice value") from None
    if v not in NICE_RANGE:
        raise argparse.ArgumentTypeError(f"nice {v} is out of range: use -20..19")
    return v


def _console_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--host", default="127.0.0.1", help="bind address (default 127.0.0.1)")
    p.add_argument("--port", type=port_int, default=8080, help="viser console port (default 8080)")
    p.add_argument(
        "--api-port",
        type=port_int,
        default=8000,
        help="HTTP API and operator screen port (default 8000)",
    )
    p.add_argument(
        "--estop-port",
        type=port_int,
        default=8001,
        help="the e-stop station's port (default 8001): POST /estop with the supervisor "
        "token, served by a real-time process of its own that no load on the console delays",
    )
    p.add_argument(
        "--token",
        default=None,
        help="supervisor token: every write and the console's controls (default: random)",
    )
    p.add_argument(
        "--operator-token",
        default=None,
        help="the operator screen's token: operator input and hand-over only (default: random)",
    )
    p.add_argument(
        "--console-nice",
        type=nice_int,
        default=None,
        metavar="N",
        help="run the console process at nice N (-20..19; default -10: more CPU for the "
        "e-stop and status on a loaded machine; needs root or CAP_SYS_NICE, else it runs "
        "as started and warns; the status's console_priority says which)",
    )


def _record_argument(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--record",
        nargs="?",
        const="default",
        default=None,
        metavar="STUDY",
        help="record every trial into the study folder <runtime.recording.dir>/STUDY "
        "(default ./runs/STUDY, STUDY default 'default': its study.sqlite and the traces "
        "beside it); trial numbers continue across runs of a study. Without it nothing "
        "is written to disk",
    )


def _load(args, command: str, extra_overrides: list[str] = ()) -> SystemConfig | None:
    try:
        cfg = system_config_from_args(args)
        return cfg.with_overrides(list(extra_overrides))
    except ConfigError as exc:
        print(f"gazeguide {command}: {exc}", file=sys.stderr)
        return None


def _console_config(args):
    from app.server.console import ConsoleConfig

    return ConsoleConfig(
        host=args.host,
        viser_port=args.port,
        api_port=args.api_port,
        estop_port=args.estop_port,
        token=args.token,
        operator_token=args.operator_token,
        **({} if args.console_nice is None else {"nice": args.console_nice}),
    )


def _record_overrides(args) -> list[str]:
    if args.record is None:
        return []
    return ["runtime.recording.enabled=true", f"runtime.study={args.record}"]


def _port_busy(host: str, port: int) -> bool:
    import socket

    with socket.socket() as s:
        try:
            s.bind((host, port))
        except OSError:
            return True
    return False


def _busy_ports_message(args) -> str | None:
    for name, port, flag in (
        ("console", args.port, "--port"),
        ("API", args.api_port, "--api-port"),
        ("e-stop station", args.estop_port, "--estop-port"),
    ):
        if _port_busy(args.host, port):
            return (
                f"the {name} port {port} on {args.host} is busy (another program, or "
                f"another gazeguide, listens there): stop it or choose another with {flag}"
            )
    return None


def run_demo(args) -> int:
    extra = []
    if args.task is not None:
        extra.append(f"runtime.task={args.task}")
    if args.seed is not None:
        extra.append(f"sim.seed={args.seed}")
    if args.record is not None:
        from app.runtime.study_index import check_study_name

        try:
            check_study_name(args.record)
        except ValueError as exc:
            print(f"gazeguide demo: --record: {exc}", file=sys.stderr)
            return 2
    cfg = _load(args, "demo", extra + _record_overrides(args))
    if cfg is None:
        return 2
    if not cfg.devices.all_sim:
        print(
            f"gazeguide demo: runs everything in simulation, but the config names devices "
            f"{cfg.devices.types()}; use gazeguide serve for real devices",
            file=sys.stderr,
        )
        return 2
    return _serve(args, cfg, banner="gazeguide demo (SIMULATION)", trial_loop=not args.no_loop)


def run_serve(args) -> int:
    cfg = _load(args, "serve", _record_overrides(args))
    if cfg is None:
        return 2
    label = " (SIMULATION)" if cfg.devices.any_sim else ""
    return _serve(args, cfg, banner=f"gazeguide serve ({args.config or 'defaults'}){label}")


def _serve(args, cfg: SystemConfig, *, banner: str, trial_loop: bool = False) -> int:
    from app.system.demo_loop import TrialLoop
    from app.system.runtime import build_console, start_runtime

    try:
        console_cfg = _console_config(args)
    except ValueError as exc:
        print(f"{banner}: {exc}", file=sys.stderr)
        return 2
    busy = _busy_ports_message(args)
    if busy is not None:
        print(f"{banner}: {busy}", file=sys.stderr)
        return 2
    stop = threading.Event()

    def _on_signal(signum, frame):
        stop.set()

    old = {s: signal.signal(s, _on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        print("starting the runtime ...", flush=True)
        try:
            runtime = start_runtime(cfg)
        except (RuntimeError, OSError, TimeoutError) as exc:
            print(f"{banner}: cannot start the runtime: {exc}", file=sys.stderr)
            return 1
        console = build_console(cfg, runtime, console_cfg)
        try:
            try:
                console.start()
            except (RuntimeError, OSError) as exc:
                print(f"{banner}: cannot start: {exc}", file=sys.stderr)
                return 1
            urls = console.urls()
            print(banner, flush=True)
            print(f"  console (supervisor/observers): {urls['console']}", flush=True)
            print(f"  operator screen:                {urls['operator']}", flush=True)
            print(f"  API docs:                       {urls['api_docs']}", flush=True)
            if "estop" in urls:
                print(f"  e-stop station (POST, token):   {urls['estop']}", flush=True)
                print(f"  e-stop page (a button):         {urls['estop_page']}", flush=True)
            print(f"  supervisor token:               {console.token}", flush=True)
            print(f"  operator token (operator only): {console.operator_token}", flush=True)
            print(f"  recording:                      {_recording_line(cfg)}", flush=True)
            print("  Ctrl-C to stop", flush=True)
            loop = TrialLoop(runtime, first_seed=cfg.sim.seed) if trial_loop else None
            while not stop.wait(0.2):
                if loop is not None:
                    loop.poll()
        finally:
            console.close()
    finally:
        for s, h in old.items():
            signal.signal(s, h)
    print("stopped", flush=True)
    return 0


def _recording_line(cfg: SystemConfig) -> str:
    rec = cfg.runtime.recording
    if not rec.enabled:
        return "off (nothing is written; --record STUDY keeps the trials)"
    return f"on: study {cfg.runtime.study!r} under {os.path.abspath(rec.dir)}"


def run_trial_command(args: argparse.Namespace) -> int:
    os.environ.setdefault("MUJOCO_GL", "egl")
    cfg = _load(args, "trial")
    if cfg is None:
        return 2
    from app.system.trial import run_trial

    try:
        result = run_trial(
            cfg,
            task=args.task,
            assist=args.assist,
            intent_adjusted=not args.no_intent,
            seed=args.seed,
            participant=args.participant,
        )
    except ValueError as exc:
        print(f"gazeguide trial: {exc}", file=sys.stderr)
        return 2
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
