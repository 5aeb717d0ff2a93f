"""The device registry: device kind -> ``type:`` name -> config model + factory.

As in LeRobot, a device is chosen in config by ``type:`` and built from its own typed
config. Adding one is one module (the adapter, with its config model) and one
:func:`device_entry` in :mod:`app.devices.catalog`'s table. The factory is registered by import
path (``"module.path:function"``), so an optional vendor SDK is imported only when that
type is actually built; a missing SDK raises :class:`DeviceUnavailable` naming the pip
extra and the system library to install.

A factory is called as ``factory(cfg, context)`` with the type's validated config and the
:class:`DeviceContext` the composition root hands out (the clock, the simulated world when
one runs). The devices config (``configs/devices.yaml``) names one type per kind::

    gaze:   {type: sim}          # sim | fake | ... (see `entries("gaze")`)
    haptic: {type: sim}
    depth:  {type: sim}
    robot:  {type: sim}

each mapping also holding that type's settings (``gaze: {type: lsl, stream_name: X}``).
"""

from __future__ import annotations

import importlib
import threading
from collections.abc import Callable, Mapping
from typing import Any

from pydantic import ValidationError

from app.config.base import ConfigModel, describe_validation_error

# raised when a type's SDK or system library is missing (the adapters raise it too)
from app.devices.base import DeviceUnavailable
from app.devices.catalog import BUILT_IN
from app.devices.entry import KINDS, DeviceContext, DeviceEntry, device_entry

__all__ = [
    "KINDS",
    "DeviceContext",
    "DeviceEntry",
    "DeviceUnavailable",
    "build",
    "config_for",
    "device_entry",
    "entries",
    "entry",
    "register",
    "unregister",
]

_ENTRIES: dict[tuple[str, str], DeviceEntry] = {}
_LOCK = threading.Lock()


def register(entry: DeviceEntry) -> DeviceEntry:
    """Register a plug-in's or a test's own type, built with :func:`device_entry`.

    Registering the same (kind, type) twice with a different entry is refused (two
    modules claiming one name is a bug)."""
    return _add(entry)


def _add(entry: DeviceEntry) -> DeviceEntry:
    with _LOCK:
        old = _ENTRIES.get((entry.kind, entry.type_name))
        if old is not None and old != entry:
            raise ValueError(
                f"device {entry.kind}/{entry.type_name} is already registered ({old.factory})"
            )
        _ENTRIES[(entry.kind, entry.type_name)] = entry
    return entry


def unregister(kind: str, type_name: str) -> None:
    """Forget a registered type (a test's own entry); unknown names are ignored."""
    with _LOCK:
        _ENTRIES.pop((kind, type_name), None)


def entries(kind: str | None = None) -> list[DeviceEntry]:
    """Registered types (of ``kind``, or all), sorted by kind then type."""
    if kind is not None and kind not in KINDS:
        raise ValueError(f"device kind {kind!r}: expected one of {', '.join(KINDS)}")
    return sorted(
        (e for e in _ENTRIES.values() if kind is None or e.kind == kind),
        key=lambda e: (KINDS.index(e.kind), e.type_name),
    )


def entry(kind: str, type_name: str) -> DeviceEntry:
    found = _ENTRIES.get((kind, type_name))
    if found is None:
        known = ", ".join(e.type_name for e in entries(kind)) or "none"
        raise ValueError(f"unknown {kind} device type {type_name!r} (known: {known})")
    return found


def config_for(kind: str, data: Mapping[str, Any] | ConfigModel) -> ConfigModel:
    """Validate one kind's mapping (``{type: ..., settings...}``) into its type's model.

    Raises ``ValueError`` naming the kind, key, value and what is allowed."""
    if isinstance(data, ConfigModel):
        entry(kind, str(getattr(data, "type", "")))  # a known type of this kind
        return data
    if not isinstance(data, Mapping):
        raise ValueError(f"{kind}: expected a mapping with a 'type' key, got {data!r}")
    type_name = data.get("type")
    if not isinstance(type_name, str):
        known = ", ".join(e.type_name for e in entries(kind))
        raise ValueError(f"{kind}.type missing or not a name (known: {known})")
    model = entry(kind, type_name).config_model
    try:
        return model.model_validate(dict(data))
    except ValidationError as exc:
        lines = [describe_validation_error(e, kind) for e in exc.errors()]
        raise ValueError("; ".join(lines)) from None


def _load_factory(e: DeviceEntry) -> Callable[[ConfigModel, DeviceContext], Any]:
    module_name, _, attr = e.factory.partition(":")
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:
        if (exc.name or "").split(".")[0] == "app":
            raise  # our own module is broken: no hint would be true
        # An SDK missing below our own adapter module: say what to install.
        hint = []
        if e.extra:
            hint.append(f"pip install 'gazeguide[{e.extra}]'")
        if e.system_libs:
            hint.append("system library: " + ", ".join(e.system_libs))
        how = "; ".join(hint) or "see the adapter's docstring"
        raise DeviceUnavailable(
            f"{e.kind} device type {e.type_name!r} is not available here ({exc.name or exc}): {how}"
        ) from exc
    return getattr(module, attr)


def build(kind: str, cfg: ConfigModel | Mapping[str, Any], context: DeviceContext) -> Any:
    """Build the ``kind`` device ``cfg`` describes (not connected yet)."""
    model = config_for(kind, cfg)
    e = entry(kind, str(model.type))  # type: ignore[attr-defined]
    device = _load_factory(e)(model, context)
    context.built[kind] = device
    return device


for _built_in in BUILT_IN:
    _add(_built_in)
