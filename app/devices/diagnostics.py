"""What ``gazeguide devices list`` and ``devices check`` measure: whether an adapter's
SDK imports, what it can see connected, and per device streamed for N seconds its rate,
dropouts, latency (where the device stamps its samples) and value ranges. Checks only
read: no force is output (zero is written to a haptic device) and the arm is never
moved."""

from __future__ import annotations

import importlib
import math
import statistics
import time
from dataclasses import dataclass, field
from typing import Any

from app.devices.base import DeviceTimeout


@dataclass(frozen=True)
class SdkStatus:
    module: str | None  # None: built in (simulation, fakes)
    importable: bool
    detail: str = ""


def sdk_status(factory: str) -> SdkStatus:
    """Import the adapter module (no SDK), then its ``SDK_MODULE``."""
    adapter = importlib.import_module(factory.partition(":")[0])
    name = getattr(adapter, "SDK_MODULE", None)
    if name is None:
        return SdkStatus(None, True, "built in")
    try:
        importlib.import_module(name)
    except ImportError as exc:
        return SdkStatus(name, False, f"not installed ({exc.name or exc})")
    except (OSError, RuntimeError) as exc:  # installed, but its system library is missing
        return SdkStatus(name, False, f"installed but cannot load: {exc}")
    return SdkStatus(name, True, "installed")


def discover(factory: str, timeout_s: float = 1.0) -> list[str] | None:
    """What the adapter sees connected; None when it cannot look without connecting."""
    adapter = importlib.import_module(factory.partition(":")[0])
    fn = getattr(adapter, "discover", None)
    if fn is None:
        return None
    return list(fn(timeout_s))


@dataclass
class StreamStats:
    """Counts and ranges of one streamed device."""

    started_s: float = field(default_factory=time.monotonic)
    samples: int = 0
    invalid: int = 0
    gaps: int = 0
    timeouts: int = 0
    latencies_s: list[float] = field(default_factory=list)
    ranges: dict[str, list[float]] = field(default_factory=dict)
    last_t_s: float | None = None

    def add(self, t_s: float, *, valid: bool = True, gap_s: float | None = None, **values):
        self.samples += 1
        if not valid:
            self.invalid += 1
        if gap_s is not None and self.last_t_s is not None and t_s - self.last_t_s > gap_s:
            self.gaps += 1
        self.last_t_s = t_s
        for k, v in values.items():
            if v is None or not math.isfinite(v):
                continue
            r = self.ranges.setdefault(k, [v, v])
            r[0], r[1] = min(r[0], v), max(r[1], v)

    def rate_hz(self, elapsed_s: float) -> float:
        return self.samples / elapsed_s if elapsed_s > 0 else 0.0

    def report(self, elapsed_s: float, *, gap_s: float | None) -> list[str]:
        lines = [f"rate: {self.rate_hz(elapsed_s):.1f} Hz ({self.samples} in {elapsed_s:.1f} s)"]
        pct = 100.0 * self.invalid / max(1, self.samples)
        drop = f"dropouts: {self.invalid} invalid/lost ({pct:.1f} %)"
        if gap_s is not None:
            drop += f", {self.gaps} gaps > {gap_s * 1e3:.1f} ms"
        drop += f", {self.timeouts} read timeouts"
        lines.append(drop)
        if self.latencies_s:
            med = statistics.median(self.latencies_s) * 1e3
            lines.append(
                f"latency: {med:.1f} ms median sample age at read (max "
                f"{max(self.latencies_s) * 1e3:.1f} ms)"
            )
        else:
            lines.append("latency: not reported by this device")
        for k, (lo, hi) in self.ranges.items():
            lines.append(f"{k}: {lo:.4g} .. {hi:.4g}")
        return lines


def stream(
    kind: str, device: Any, seconds: float, clock=time.monotonic
) -> tuple[StreamStats, float, float | None]:
    """Read ``device`` for ``seconds`` with its fresh read: (stats, elapsed s, gap s)."""
    st = StreamStats()
    t0 = time.monotonic()
    end = t0 + seconds
    gap = None
    if kind == "gaze":
        gap = 2.5 / float(device.rate_hz)
    while time.monotonic() < end:
        try:
            if kind == "gaze":
                for s in device.read_fresh(0.25):
                    st.add(s.t_s, valid=s.valid, gap_s=gap, x_px=s.x_px, y_px=s.y_px)
                    st.latencies_s.append(clock() - s.t_s)
            elif kind == "haptic":
                s = device.read_fresh(0.05)
                device.write_force((0.0, 0.0, 0.0))
                p = s.pos_device_m
                st.add(s.t_s, x_m=p[0], y_m=p[1], z_m=p[2])
                st.latencies_s.append(clock() - s.t_s)
            elif kind == "depth":
                f = device.read_fresh(1.0)
                good = f.depth_m[f.depth_m > 0]
                st.add(
                    f.t_s,
                    valid=good.size > 0,
                    depth_m=float(good.min()) if good.size else None,
                    depth_max_m=float(good.max()) if good.size else None,
                    valid_depth_fraction=good.size / max(1, f.depth_m.size),
                )
            elif kind == "robot":
                s = device.read_fresh(0.1)
                p = s.tool_pos_world_m
                st.add(s.t_s, x_m=p[0], y_m=p[1], z_m=p[2])
                time.sleep(0.02)
        except DeviceTimeout:
            st.timeouts += 1
    return st, time.monotonic() - t0, gap
