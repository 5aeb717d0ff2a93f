"""Writing calibration results into the system config, so ``--config`` loads them.

``target`` is either one system YAML (top-level sections ``controller``, ``gaze``,
``devices``, ...) or a config folder holding one YAML per section
(``controller.yaml``, ``gaze.yaml``, ``devices.yaml``): the form
``load_system_config`` reads. Only the keys given change; the rest of each file is
kept (its comments are not: PyYAML does not keep them, so the file gets a header that
says it was written by calibration).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

from app.config.base import read_yaml

HEADER = "# Written by `gazeguide calibrate` (values below were measured); edit with care.\n"


def _set(node: dict, dotted: str, value: Any) -> None:
    parts = dotted.split(".")
    for p in parts[:-1]:
        child = node.get(p)
        if not isinstance(child, dict):
            child = {}
            node[p] = child
        node = child
    node[parts[-1]] = value


def write_calibration(target: str | Path, updates: dict[str, Any]) -> list[Path]:
    """Apply ``{"section.dotted.key": value}`` to ``target``; returns the files written."""
    target = Path(target)
    by_file: dict[Path, dict[str, Any]] = {}
    for key, value in updates.items():
        section, _, rest = key.partition(".")
        if not rest:
            raise ValueError(f"calibration key {key!r}: expected section.key")
        if target.is_dir():
            by_file.setdefault(target / f"{section}.yaml", {})[rest] = value
        else:
            by_file.setdefault(target, {})[key] = value
    written = []
    for path, keys in by_file.items():
        data = read_yaml(path) if path.exists() else {}
        for dotted, value in keys.items():
            _set(data, dotted, value)
        path.write_text(HEADER + yaml.safe_dump(data, sort_keys=False))
        written.append(path)
    return written
