"""``--config FILE_OR_DIR`` and ``--set KEY=VALUE`` for every command that builds the
system (``gazeguide demo``, ``serve``, ``trial``, ...)."""

from __future__ import annotations

import argparse

from app.system.config import SECTIONS, SystemConfig, load_system_config


def add_config_arguments(parser: argparse.ArgumentParser) -> None:
    """Add ``--config`` and the repeatable ``--set`` to ``parser``."""
    parser.add_argument(
        "--config",
        default=None,
        metavar="FILE_OR_DIR",
        help="a folder like configs/ (controller.yaml, gaze.yaml, runtime.yaml, sim.yaml, "
        "devices.yaml; a missing file = its defaults), one YAML file with those sections, "
        "or one section's own file (default: the embedded defaults)",
    )
    parser.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override one key, as section.dotted.key=value (sections: "
        + ", ".join(SECTIONS)
        + "), e.g. --set runtime.robot_rate_hz=30 --set devices.gaze.type=fake",
    )


def system_config_from_args(args: argparse.Namespace) -> SystemConfig:
    """The system config the parsed ``--config``/``--set`` describe (ConfigError if bad)."""
    return load_system_config(getattr(args, "config", None), getattr(args, "overrides", ()))
