"""Configuration loading (see :mod:`app.config.base`) and the controller's config."""

from app.config.base import (
    CONFIG_DIR,
    ConfigError,
    ConfigModel,
    apply_overrides,
    load_config,
    read_yaml,
    validate_config,
)

__all__ = [
    "CONFIG_DIR",
    "ConfigError",
    "ConfigModel",
    "apply_overrides",
    "load_config",
    "read_yaml",
    "validate_config",
]
