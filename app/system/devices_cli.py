"""``gazeguide devices list`` and ``gazeguide devices check``.

``list`` shows every registered adapter, whether its SDK is installed and importable,
and what it sees connected; it exits 0 whether or not anything is connected.

``check [--gaze TYPE[:ARG]] [--haptic TYPE[:ARG]] [--depth TYPE[:ARG]] [--robot
TYPE[:ARG]] [--seconds N]`` connects to what is named (and only that), streams for N
seconds and prints per device its rate first, then dropouts, latency where the device
stamps its samples, and value ranges. ARG is the type's main setting: the LSL stream
name, the Tobii / Pupil / Kinova address, the RealSense serial or recording file, the
OpenCV source, the Touch / SpaceMouse device name. Other settings come from the
devices section of ``--config`` when its type matches, and ``--set``. Exit 0 when every
named stream ran; 1 (with what is missing and what to try) otherwise; 2 for bad
arguments. Checks never output force or move the arm.

It lives with the composition root because it loads the system config (``--config``,
``--set``) and builds devices through the registry as the system does.
"""

from __future__ import annotations

import argparse
import sys
import time
from typing import Any

from app.config.base import ConfigError, ConfigModel, apply_overrides
from app.devices.base import DeviceError, DeviceUnavailable
from app.devices.diagnostics import discover, sdk_status, stream
from app.devices.registry import KINDS, build, config_for, entries
from app.system.build import device_context
from app.system.cli_args import add_config_arguments, system_config_from_args

# (kind, type) -> the setting ``TYPE:ARG`` sets
ARG_KEYS = {
    ("gaze", "lsl"): "stream_name",
    ("gaze", "tobii"): "address",
    ("gaze", "pupil"): "address",
    ("haptic", "touch"): "device_name",
    ("haptic", "spacemouse"): "device_name",
    ("depth", "opencv"): "source",
    ("robot", "kortex"): "ip",
}


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("devices", help="list the device adapters, check real devices")
    dsub = p.add_subparsers(dest="devices_command", metavar="SUBCOMMAND")
    lp = dsub.add_parser("list", help="adapters, their SDKs, what is connected")
    lp.add_argument("--timeout", type=float, default=1.0, help="discovery time per adapter (s)")
    lp.set_defaults(func=cmd_list)
    cp = dsub.add_parser("check", help="connect to the named devices and stream N seconds")
    for kind in KINDS:
        cp.add_argument(f"--{kind}", metavar="TYPE[:ARG]", default=None,
                        help=f"the {kind} device to check (see devices list)")  # fmt: skip
    cp.add_argument("--seconds", type=float, default=5.0, help="how long to stream (s)")
    add_config_arguments(cp)
    cp.set_defaults(func=cmd_check)
    p.set_defaults(func=lambda args: (p.print_help(), 2)[1])


def cmd_list(args: argparse.Namespace) -> int:
    for e in entries():
        status = sdk_status(e.factory)
        line = f"{e.kind:<7} {e.type_name:<11} "
        if status.module is None:
            line += "built in"
        else:
            line += f"{status.module}: {status.detail}"
            if not status.importable and e.extra:
                line += f" (pip install 'gazeguide[{e.extra}]')"
            if not status.importable and e.system_libs:
                line += f" (needs {', '.join(e.system_libs)})"
        print(line + (f"  - {e.summary}" if e.summary else ""))
        if status.module is not None and status.importable:
            try:
                found = discover(e.factory, args.timeout)
            except Exception as exc:  # discovery is best effort; say why it failed
                print(f"{'':20}could not look for devices: {exc}")
                continue
            if found is None:
                print(f"{'':20}(cannot tell without connecting: `gazeguide devices check`)")
            elif not found:
                print(f"{'':20}nothing connected")
            for item in found or ():
                print(f"{'':20}connected: {item}")
    return 0


def device_config(
    devices_cfg: Any, kind: str, spec: str, overrides: list[str] | tuple[str, ...] = ()
) -> ConfigModel:
    """The config of ``TYPE[:ARG]`` for ``kind``: the configured settings when the
    configured type is the same, the type's defaults otherwise, ARG on top, then
    ``overrides`` (``key=value`` within this device's mapping)."""
    type_name, _, arg = spec.partition(":")
    configured = getattr(devices_cfg, kind, None)
    if configured is not None and getattr(configured, "type", None) == type_name:
        data = configured.model_dump()
    else:
        data = {"type": type_name}
    if arg:
        if (kind, type_name) == ("depth", "realsense"):
            key = "bag_file" if arg.endswith((".bag", ".db3")) else "serial"
        else:
            key = ARG_KEYS.get((kind, type_name))
        if key is None:
            raise ValueError(f"{kind} type {type_name!r} takes no ':ARG'")
        data[key] = int(arg) if key == "source" and arg.isdigit() else arg
    if overrides:
        data = apply_overrides(data, list(overrides))
    return config_for(kind, data)


def cmd_check(args: argparse.Namespace) -> int:
    named = {k: getattr(args, k) for k in KINDS if getattr(args, k)}
    if not named:
        print(
            "devices check: name at least one of --gaze/--haptic/--depth/--robot", file=sys.stderr
        )
        return 2
    if not args.seconds > 0:
        print("devices check: --seconds must be > 0", file=sys.stderr)
        return 2
    # --set devices.<kind>.KEY=V for a checked device applies to that device's settings
    # (whose type may differ from the configured one); the rest to the system config.
    mine = {k: [] for k in named}
    rest = []
    for text in args.overrides:
        kind = next((k for k in named if text.startswith(f"devices.{k}.")), None)
        if kind is None:
            rest.append(text)
        else:
            mine[kind].append(text[len(f"devices.{kind}.") :])
    args.overrides = rest
    try:
        system = system_config_from_args(args)
        configs = {k: device_config(system.devices, k, spec, mine[k]) for k, spec in named.items()}
    except (ConfigError, ValueError) as exc:
        print(f"devices check: {exc}", file=sys.stderr)
        return 2
    for kind, cfg in configs.items():
        if cfg.type in ("sim", "fake"):
            print(
                f"devices check: {kind} {cfg.type!r} is simulated; nothing to check",
                file=sys.stderr,
            )
            return 2
        if cfg.type == "browser":
            print(
                f"devices check: {kind} 'browser' is fed by the operator page: start "
                "`gazeguide serve` with it and open /operator to use it",
                file=sys.stderr,
            )
            return 2
    context = device_context(system, time.monotonic)
    ok = True
    for kind, cfg in configs.items():
        ok &= _check_one(kind, cfg, context, args.seconds)
    return 0 if ok else 1


def _check_one(kind: str, cfg: ConfigModel, context: Any, seconds: float) -> bool:
    title = f"{kind} {cfg.type}"
    try:
        device = build(kind, cfg, context)
        device.connect()
    except DeviceUnavailable as exc:
        print(f"{title}: MISSING: {exc}")
        return False
    except (DeviceError, OSError, RuntimeError) as exc:
        print(f"{title}: NOT CONNECTED: {exc}")
        return False
    try:
        if kind == "haptic":
            device.write_force((0.0, 0.0, 0.0))
        st, elapsed, gap = stream(kind, device, seconds)
    except DeviceError as exc:
        print(f"{title}: FAILED while streaming: {exc}")
        return False
    finally:
        device.close()
    what = getattr(device, "stream_name", "") or getattr(device, "device_name", "")
    print(f"{title}" + (f" ({what})" if what else ""))
    for line in st.report(elapsed, gap_s=gap):
        print(f"  {line}")
    if kind == "haptic" and not getattr(device, "force_feedback", True):
        print("  force feedback: none (position only)")
    if st.samples == 0:
        print(f"  FAILED: no data in {seconds:g} s: is the device streaming? (see above)")
        return False
    return True
