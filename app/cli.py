"""The ``gazeguide`` command. Each area registers its own subcommands from its own
``cli`` module (listed in :data:`SUBCOMMAND_MODULES`; a new area adds one line)."""

from __future__ import annotations

import argparse
import importlib
import sys

from app.config.logs import configure_logging

# Each module has ``register(subparsers)`` adding its subcommands, each of which sets
# ``func`` (called with the parsed args; returns an exit code).
SUBCOMMAND_MODULES = (
    "app.system.cli",  # demo, serve, trial
    "app.gaze.cli",  # gaze detect
    "app.study.cli",  # study plan, run, report, sweep, replay, supervise
    "app.system.devices_cli",  # devices list, devices check
    "app.devices.calibration.cli",  # calibrate camera|pane|workspace
    "app.system.intent_cli",  # intent train, evaluate, simulate
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="gazeguide",
        description="Gaze-guided haptic teleoperation: console, simulation and tools.",
    )
    parser.add_argument(
        "--log-level",
        default=None,
        choices=("DEBUG", "INFO", "WARNING", "ERROR"),
        help="log level (default INFO); logs go to stderr",
    )
    parser.add_argument(
        "--log-file",
        default=None,
        metavar="PATH",
        help="also append the logs of every gazeguide process to PATH (default: no file)",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in SUBCOMMAND_MODULES:
        importlib.import_module(name).register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    configure_logging(level=args.log_level, file=args.log_file, process="main")
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    return int(args.func(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
