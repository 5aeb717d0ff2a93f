"""One registered device type, and what a device factory is handed.

Kept below the registry and the catalog so the catalog (a table of entries) and every
adapter (which reads its :class:`DeviceContext`) import neither the registry nor each
other: the registry imports the catalog, nothing imports back.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from app.config.base import ConfigModel
from app.devices.base import DeviceUnavailable

KINDS = ("gaze", "haptic", "depth", "robot")


@dataclass(frozen=True)
class DeviceEntry:
    """One registered device type."""

    kind: str
    type_name: str
    config_model: type[ConfigModel]
    factory: str  # "module.path:function", imported when built
    extra: str | None = None  # pip extra with the SDK, e.g. "lsl" -> pip install gazeguide[lsl]
    system_libs: tuple[str, ...] = ()
    summary: str = ""


def device_entry(
    kind: str,
    type_name: str,
    *,
    config_model: type[ConfigModel],
    factory: str,
    extra: str | None = None,
    system_libs: tuple[str, ...] | list[str] | None = None,
    summary: str = "",
) -> DeviceEntry:
    """A checked entry for ``type_name`` of device ``kind``.

    ``config_model`` must have a field ``type: Literal["<type_name>"]``; ``factory`` is
    ``"module.path:function"``."""
    if kind not in KINDS:
        raise ValueError(f"device kind {kind!r}: expected one of {', '.join(KINDS)}")
    type_field = config_model.model_fields.get("type")
    if type_field is None or getattr(type_field.annotation, "__args__", (None,)) != (type_name,):
        raise ValueError(f"{config_model.__name__} must have a field type: Literal[{type_name!r}]")
    if ":" not in factory:
        raise ValueError(f"factory {factory!r}: expected 'module.path:function'")
    return DeviceEntry(
        kind=kind,
        type_name=type_name,
        config_model=config_model,
        factory=factory,
        extra=extra,
        system_libs=tuple(system_libs or ()),
        summary=summary,
    )


@dataclass
class DeviceContext:
    """What a factory may use besides its own config.

    ``clock``: the clock every device stamps its samples on. ``sim_world``: the running
    simulated world (``app.sim.world.SimWorld``) when any device is simulated, else None.
    """

    clock: Callable[[], float]
    sim_world: Any = None
    controller: Any = None  # ControllerConfig: the haptic device's force limits
    runtime: Any = None  # RuntimeConfig: the arm's speed limit, the robot timeout
    gaze_pane: Any = None  # the gaze pipeline's VideoPane: browser gaze maps image px by it
    built: dict[str, Any] = field(default_factory=dict)  # kind -> device built so far


def require_sim_world(kind: str, context: DeviceContext) -> Any:
    """The simulated world a ``sim`` device runs on; a clear error without one."""
    if context.sim_world is None:
        raise DeviceUnavailable(
            f"the simulated {kind} device needs the simulated world: build the devices "
            "with app.system.build.build_devices (it starts the world for any sim device)"
        )
    return context.sim_world
