"""The one system config: every component's typed config as a section.

``SystemConfig`` has the sections ``controller`` (:class:`ControllerConfig`), ``gaze``
(:class:`GazeConfig`), ``runtime`` (:class:`RuntimeConfig`), ``sim`` (:class:`SimConfig`)
and ``devices`` (:class:`DevicesConfig`). Their field defaults are the embedded defaults;
``configs/<section>.yaml`` restate them (a test checks they agree).

:func:`load_system_config` takes

- nothing: the embedded defaults;
- a folder (such as a copy of ``configs/``) holding ``controller.yaml``, ``gaze.yaml``,
  ``runtime.yaml``, ``sim.yaml``, ``devices.yaml`` (a missing file = that section's
  defaults);
- one YAML file with those top-level sections (any name but a section's), or one
  section's own file, named after it (``.../runtime.yaml`` is the runtime section);

then the overrides ``section.dotted.key=value`` (``runtime.robot_rate_hz=30``,
``controller.ranges.height_m=[0, 0.1]``, ``devices.gaze.type=fake``), values parsed as
YAML. A bad file, key or value raises :class:`~app.config.base.ConfigError` naming the
file, the key, the value and what is allowed.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from pydantic import Field, model_validator

from app.config.base import (
    CONFIG_DIR,
    ConfigError,
    ConfigModel,
    apply_overrides,
    deep_merge,
    parse_override,
    read_yaml,
    validate_config,
)
from app.config.controller import ControllerConfig
from app.devices.config import DevicesConfig
from app.gaze.config import GazeConfig
from app.runtime.config import RuntimeConfig
from app.sim.config import SimConfig

SECTIONS: dict[str, type[ConfigModel]] = {
    "controller": ControllerConfig,
    "gaze": GazeConfig,
    "runtime": RuntimeConfig,
    "sim": SimConfig,
    "devices": DevicesConfig,
}
SHIPPED_DIR = CONFIG_DIR  # configs/ in the repository: the defaults, restated


class SystemConfig(ConfigModel):
    """Everything the system is built from (see the module docstring)."""

    controller: ControllerConfig = Field(default_factory=ControllerConfig)
    gaze: GazeConfig = Field(default_factory=GazeConfig)
    runtime: RuntimeConfig = Field(default_factory=RuntimeConfig)
    sim: SimConfig = Field(default_factory=SimConfig)
    devices: DevicesConfig = Field(default_factory=DevicesConfig)

    @model_validator(mode="after")
    def _consistent(self) -> SystemConfig:
        if self.runtime.task not in self.controller.tasks:
            raise ValueError(
                f"runtime.task = {self.runtime.task!r}: no such task in controller.tasks "
                f"(have {sorted(self.controller.tasks)})"
            )
        return self

    def with_overrides(self, overrides: Sequence[str]) -> SystemConfig:
        """A copy with ``section.dotted.key=value`` overrides applied (validated)."""
        if not overrides:
            return self
        return _build(
            {name: getattr(self, name).model_dump(mode="python") for name in SECTIONS},
            {name: "<config>" for name in SECTIONS},
            overrides,
        )


def _section_files(path: Path) -> tuple[dict[str, dict[str, Any]], dict[str, str]]:
    """Raw data and source label per section from a folder or a file."""
    data: dict[str, dict[str, Any]] = {}
    sources: dict[str, str] = {}
    if path.is_dir():
        for name in SECTIONS:
            f = path / f"{name}.yaml"
            if f.exists():
                data[name] = read_yaml(f)
                sources[name] = str(f)
        return data, sources
    if not path.exists():
        raise ConfigError(f"{path}: no such file or folder")
    raw = read_yaml(path)
    if path.stem in SECTIONS:  # one section's own file, e.g. a copy of runtime.yaml
        return {path.stem: raw}, {path.stem: str(path)}
    unknown = sorted(set(raw) - set(SECTIONS))
    if unknown:
        raise ConfigError(
            f"{path}: unknown top-level section(s) {', '.join(map(repr, unknown))} "
            f"(allowed: {', '.join(SECTIONS)})"
        )
    for name, section in raw.items():
        if section is not None and not isinstance(section, dict):
            raise ConfigError(f"{path}: section '{name}' must be a mapping")
        data[name] = section or {}
        sources[name] = f"{path} [{name}]"
    return data, sources


def _split_overrides(overrides: Sequence[str]) -> dict[str, list[str]]:
    per: dict[str, list[str]] = {name: [] for name in SECTIONS}
    for text in overrides:
        path, _ = parse_override(text)
        if path[0] not in SECTIONS or len(path) < 2:
            raise ConfigError(
                f"override {text!r}: the key must start with a section "
                f"({', '.join(SECTIONS)}), e.g. runtime.robot_rate_hz=30"
            )
        per[path[0]].append(text.split(".", 1)[1])
    return per


def _apply_device_overrides(data: dict[str, Any], overrides: list[str]) -> dict[str, Any]:
    """Device overrides, where choosing another ``type`` drops the old type's settings."""
    out = data
    for text in overrides:
        path, value = parse_override(text)
        if len(path) == 2 and path[1] == "type":
            out = {**out, path[0]: {"type": value}}
        else:
            out = apply_overrides(out, [text])
    return out


def _build(
    raw: dict[str, dict[str, Any]], sources: dict[str, str], overrides: Sequence[str]
) -> SystemConfig:
    per = _split_overrides(overrides)
    sections: dict[str, ConfigModel] = {}
    for name, model in SECTIONS.items():
        data = raw.get(name) or {}
        source = sources.get(name, "<defaults>")
        if per[name]:
            data = deep_merge(model().model_dump(mode="python"), data)
            if name == "devices":
                data = _apply_device_overrides(data, per[name])
            else:
                data = apply_overrides(data, per[name])
            source += " + --set " + " ".join(f"{name}.{o}" for o in per[name])
        sections[name] = validate_config(model, data, source=f"{source} ({name})")
    try:
        return SystemConfig(**sections)
    except ValueError as exc:  # a pydantic ValidationError: cross-section checks
        raise ConfigError(f"invalid configuration: {exc}") from None


def load_system_config(
    path: str | Path | None = None, overrides: Sequence[str] = ()
) -> SystemConfig:
    """The system config from ``path`` (folder, file, or None for the embedded defaults)
    and ``overrides``; see the module docstring."""
    raw: dict[str, dict[str, Any]] = {}
    sources: dict[str, str] = {}
    if path is not None:
        raw, sources = _section_files(Path(path))
    return _build(raw, sources, list(overrides))


def shipped_config() -> SystemConfig:
    """The config of the shipped ``configs/`` folder (equal to the defaults)."""
    return load_system_config(SHIPPED_DIR)
