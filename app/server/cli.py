"""``gazeguide demo`` and ``gazeguide serve``: the console with a runtime behind it.

``demo`` runs everything in simulation (labelled so everywhere) and needs nothing else
installed; ``serve --config FILE`` serves whatever devices the file configures. Both
print the URLs and the supervisor token, and shut down on Ctrl-C (SIGINT) or SIGTERM
within about 2 s with the ports freed.
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading


def register(subparsers) -> None:
    demo = subparsers.add_parser(
        "demo",
        help="run the whole loop in simulation with the browser console",
        description="Simulated eye and operator running trials in a loop, the runtime, "
        "the viser console and the HTTP API. Prints the URLs and the supervisor token.",
    )
    _common(demo)
    demo.add_argument("--task", choices=("grasping", "cutting"), default="grasping")
    demo.add_argument("--seed", type=int, default=0)
    demo.add_argument(
        "--no-loop",
        action="store_true",
        help="do not start trials automatically (by default a new trial starts a few "
        "seconds after one succeeds or fails; one stopped by a person is left stopped)",
    )
    demo.add_argument(
        "--record",
        default=None,
        metavar="STUDY",
        help="record every trial into the study folder runs/STUDY (its study.sqlite and "
        "traces; default: runs/default, as runtime.yaml's recording says)",
    )
    demo.add_argument(
        "--fake",
        action="store_true",
        help="use the console's stand-in runtime (plausible data, no physics) instead of "
        "the simulation",
    )
    demo.set_defaults(func=run_demo)

    serve = subparsers.add_parser(
        "serve",
        help="serve the console for a device configuration",
        description="Start the runtime for the devices in FILE and serve the console.",
    )
    serve.add_argument("--config", required=True, metavar="FILE", help="runtime YAML file")
    serve.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    _common(serve)
    serve.set_defaults(func=run_serve)


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--host", default="127.0.0.1", help="bind address (default 127.0.0.1)")
    p.add_argument("--port", type=int, default=8080, help="viser console port (default 8080)")
    p.add_argument("--api-port", type=int, default=8000, help="HTTP API port (default 8000)")
    p.add_argument("--token", default=None, help="supervisor token (default: random)")


def _console_config(args):
    from app.server.console import ConsoleConfig

    return ConsoleConfig(
        host=args.host, viser_port=args.port, api_port=args.api_port, token=args.token
    )


def make_demo_runtime(*, task: str, seed: int, fake: bool = False, study: str | None = None):
    """The simulated runtime for the demo, or the console's stand-in when ``fake``;
    ``study``: record into ``runs/<study>/`` (see app.runtime.study_index)."""
    from app.server.fake_runtime import FakeRuntime

    if fake:
        return FakeRuntime(seed=seed)
    from app.runtime.process import start_demo_runtime

    if study is None:
        return start_demo_runtime(task=task, seed=seed)
    return start_demo_runtime(task=task, seed=seed, record=True, study=study)


def run_demo(args) -> int:
    try:
        cfg = _console_config(args)
    except ValueError as exc:
        print(f"gazeguide demo: {exc}", file=sys.stderr)
        return 2
    print("starting the simulation runtime ...", flush=True)
    if args.record is not None and args.fake:
        print("gazeguide demo: --record needs the simulation (not --fake)", file=sys.stderr)
        return 2
    if args.record is not None:
        from app.runtime.study_index import check_study_name

        try:
            check_study_name(args.record)
        except ValueError as exc:
            print(f"gazeguide demo: --record {args.record!r}: {exc}", file=sys.stderr)
            return 2
    runtime = make_demo_runtime(task=args.task, seed=args.seed, fake=args.fake, study=args.record)
    return _serve(
        runtime,
        cfg,
        banner="gazeguide demo (SIMULATION)",
        scene=(args.task, args.seed),
        trial_loop=not args.no_loop,
    )


def run_serve(args) -> int:
    try:
        cfg = _console_config(args)
    except ValueError as exc:
        print(f"gazeguide serve: {exc}", file=sys.stderr)
        return 2
    from app.runtime.process import start_runtime_from_config

    try:
        runtime = start_runtime_from_config(args.config, overrides=args.set)
    except ValueError as exc:  # ConfigError is a ValueError and names key and range
        print(f"gazeguide serve: {exc}", file=sys.stderr)
        return 2
    from app.runtime.config import load_runtime_config

    dev = load_runtime_config(args.config, args.set or ()).devices
    scene = (dev.task, dev.seed) if getattr(dev, "type", None) == "sim" else None
    return _serve(runtime, cfg, banner=f"gazeguide serve ({args.config})", scene=scene)


class TrialLoop:
    """The demo's trials in a loop, through the command queue like any client: start one
    when idle, and the next ``pause_s`` after one succeeded or failed. A trial stopped by
    a person, or an e-stop, is left alone.

    With ``first_seed`` (the simulated scene's seed), each next trial gets the next seed,
    so the world is laid out anew (a new target placed at random, the ball back on its
    stand); without a new seed the finished scene would count as an instant success."""

    def __init__(self, runtime, *, pause_s: float = 3.0, first_seed: int | None = None) -> None:
        self._rt = runtime
        self._pause_s = pause_s
        self._ended_at: float | None = None
        self._started_once = False
        self._next_seed = None if first_seed is None else first_seed + 1

    def _next_trial_seed(self) -> int | None:
        seed = self._next_seed
        if seed is not None:
            self._next_seed = seed + 1
        return seed

    def poll(self) -> None:
        import time

        from app.runtime.api import StartTrial

        snap = self._rt.snapshot()
        if snap.estop or snap.trial_state in ("running", "stopped"):
            self._ended_at = None
            return
        if snap.trial_state == "idle" and not self._started_once:
            self._started_once = True
            self._rt.submit(StartTrial(who="demo-loop"))
            return
        if snap.trial_state in ("succeeded", "failed"):
            now = time.monotonic()
            if self._ended_at is None:
                self._ended_at = now
            elif now - self._ended_at >= self._pause_s:
                self._ended_at = None
                self._rt.submit(StartTrial(who="demo-loop", seed=self._next_trial_seed()))


def _serve(
    runtime,
    cfg,
    *,
    banner: str,
    scene: tuple[str, int] | None = None,
    trial_loop: bool = False,
) -> int:
    from app.server.console import Console

    stop = threading.Event()

    def _on_signal(signum, frame):
        stop.set()

    old = {s: signal.signal(s, _on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    console = Console(runtime, config=cfg, owns_runtime=True, scene=scene)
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
        print(f"  supervisor token:               {console.token}", flush=True)
        print("  Ctrl-C to stop", flush=True)
        loop = (
            TrialLoop(runtime, first_seed=scene[1] if scene is not None else None)
            if trial_loop
            else None
        )
        while not stop.wait(0.2):
            if loop is not None:
                loop.poll()
    finally:
        console.close()
        for s, h in old.items():
            signal.signal(s, h)
    print("stopped", flush=True)
    return 0
