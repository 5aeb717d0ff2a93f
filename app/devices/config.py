"""The devices config (``configs/devices.yaml``, ``SystemConfig.devices``): one mapping per
device kind, its ``type:`` choosing the registered adapter and the rest its settings::

    gaze:   {type: sim}
    haptic: {type: sim}
    depth:  {type: sim}
    robot:  {type: sim}

Any mix of real and simulated types is allowed: the simulated world runs whenever one
device is ``sim``. Each mapping is validated into its type's own config model.
"""

from __future__ import annotations

from typing import Any

from pydantic import Field, SerializeAsAny, field_validator

from app.config.base import ConfigModel
from app.devices.registry import KINDS, config_for


def _default(kind: str):
    return lambda: config_for(kind, {"type": "sim"})


class DevicesConfig(ConfigModel):
    """Which device of each kind the system drives (see the module docstring)."""

    gaze: SerializeAsAny[ConfigModel] = Field(default_factory=_default("gaze"))
    haptic: SerializeAsAny[ConfigModel] = Field(default_factory=_default("haptic"))
    depth: SerializeAsAny[ConfigModel] = Field(default_factory=_default("depth"))
    robot: SerializeAsAny[ConfigModel] = Field(default_factory=_default("robot"))

    @field_validator(*KINDS, mode="before")
    @classmethod
    def _typed(cls, value: Any, info) -> ConfigModel:
        return config_for(info.field_name, value)

    def types(self) -> dict[str, str]:
        """kind -> type name, e.g. ``{"gaze": "sim", ...}``."""
        return {k: str(getattr(self, k).type) for k in KINDS}

    @property
    def any_sim(self) -> bool:
        """True when at least one device is the simulation's (the world must run)."""
        return "sim" in self.types().values()

    @property
    def all_sim(self) -> bool:
        return set(self.types().values()) == {"sim"}
