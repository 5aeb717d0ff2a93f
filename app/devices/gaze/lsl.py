"""Gaze from a Lab Streaming Layer stream (``pip install gazeguide[lsl]``).

A pull thread drains the inlet (``pull_chunk``) into a queue; ``read_new`` and
``read_fresh`` drain that queue, ``read_latest`` peeks. Timestamps: the inlet's clock
synchronisation (``proc_clocksync | proc_dejitter``) maps the sender's clock onto this
host's LSL clock, and one offset measured at connect maps that onto
``time.monotonic()``; :func:`~app.devices.reads.host_to_clock` maps that onto the
runtime's clock (``clock``).
"""

from __future__ import annotations

import importlib
import math
import threading
import time
from collections.abc import Callable
from typing import Any

from app.devices.base import DeviceDisconnected, DeviceUnavailable, GazeSample
from app.devices.gaze.config import LslGazeConfig
from app.devices.gaze.queue import GazeQueue, QueuedGazeSource
from app.devices.reads import host_to_clock

_X_NAMES = ("x", "gaze_x", "gazex", "x_px", "screen_x", "norm_pos_x", "gaze_point_x")
_Y_NAMES = ("y", "gaze_y", "gazey", "y_px", "screen_y", "norm_pos_y", "gaze_point_y")
_PULL_TIMEOUT_S = 0.05

SDK_MODULE = "pylsl"  # the SDK `gazeguide devices list` checks


def import_pylsl() -> Any:
    try:
        return importlib.import_module("pylsl")
    except (ImportError, RuntimeError, OSError) as exc:
        raise DeviceUnavailable(
            f"LSL gaze needs pylsl: pip install 'gazeguide[lsl]' (its wheels bundle "
            f"liblsl; on other platforms install liblsl from your package manager) ({exc})"
        ) from exc


def channel_labels(info: Any) -> list[str]:
    """Channel labels from the stream's XML description ('' where none)."""
    labels: list[str] = []
    ch = info.desc().child("channels").child("channel")
    for _ in range(info.channel_count()):
        labels.append(ch.child_value("label") if not ch.empty() else "")
        ch = ch.next_sibling() if not ch.empty() else ch
    return labels


def pick_channel(labels: list[str], wanted: str | int | None, defaults, fallback: int) -> int:
    """Index of the channel ``wanted`` names (label or index), else the first label in
    ``defaults``, else ``fallback``."""
    n = len(labels)
    low = [s.strip().lower() for s in labels]
    if isinstance(wanted, int):
        if not 0 <= wanted < n:
            raise ValueError(f"channel {wanted} out of range (the stream has {n})")
        return wanted
    if isinstance(wanted, str):
        if wanted.strip().lower() not in low:
            raise ValueError(f"no channel labelled {wanted!r} (labels: {labels})")
        return low.index(wanted.strip().lower())
    for name in defaults:
        if name in low:
            return low.index(name)
    if fallback >= n:
        raise ValueError(f"the stream has {n} channel(s); gaze needs x and y")
    return fallback


class LslGaze(QueuedGazeSource):
    """:class:`~app.devices.base.GazeSource` over an LSL inlet."""

    def __init__(
        self, config: LslGazeConfig, *, clock: Callable[[], float] = time.monotonic
    ) -> None:
        self.config = config
        self._to_clock = host_to_clock(clock)
        self.rate_hz = float(config.rate_hz)
        self.screen_width_px = config.screen_width_px
        self.screen_height_px = config.screen_height_px
        self.stream_name = ""
        self.stream_type = ""
        self._inlet: Any = None
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._q = GazeQueue("LSL gaze", clock, max_samples=int(config.max_buffer_s * 5000))
        self._host_minus_lsl_s = 0.0

    # ---- lifecycle ----
    def connect(self) -> None:
        if self._thread is not None:
            return
        lsl = import_pylsl()
        cfg = self.config
        if cfg.stream_name:
            prop, value = "name", cfg.stream_name
        else:
            prop, value = "type", cfg.stream_type
        found = lsl.resolve_byprop(prop, value, 1, cfg.resolve_timeout_s)
        if not found:
            raise DeviceDisconnected(
                f"no LSL stream with {prop} {value!r} within {cfg.resolve_timeout_s} s: "
                "is the tracker's LSL app streaming, on this network? "
                "(`gazeguide devices list` shows the streams it sees)"
            )
        inlet = lsl.StreamInlet(
            found[0],
            max_buflen=cfg.max_buffer_s,
            recover=True,
            processing_flags=lsl.proc_clocksync | lsl.proc_dejitter,
        )
        info = inlet.info(cfg.resolve_timeout_s)
        labels = channel_labels(info)
        self._ix = pick_channel(labels, cfg.x_channel, _X_NAMES, 0)
        self._iy = pick_channel(labels, cfg.y_channel, _Y_NAMES, 1)
        self._iv = None
        if cfg.valid_channel is not None:
            self._iv = pick_channel(labels, cfg.valid_channel, (), -1)
        srate = float(info.nominal_srate())
        if srate > 0:
            self.rate_hz = srate
        self.stream_name, self.stream_type = info.name(), info.type()
        inlet.open_stream(cfg.resolve_timeout_s)
        inlet.time_correction(cfg.resolve_timeout_s)  # first estimate before samples
        self._host_minus_lsl_s = _clock_offset(lsl.local_clock)
        self._inlet = inlet
        self._stop.clear()
        self._q.set_open(True)
        self._thread = threading.Thread(target=self._pull, name="lsl-gaze", daemon=True)
        self._thread.start()

    def close(self) -> None:
        t, self._thread = self._thread, None
        if t is None:
            return
        self._stop.set()
        self._q.set_open(False)
        t.join(timeout=2.0)
        inlet, self._inlet = self._inlet, None
        if inlet is not None:
            inlet.close_stream()

    @property
    def samples_received(self) -> int:
        return self._q.received

    # ---- pull thread ----
    def _to_sample(self, row, t_s: float) -> GazeSample:
        x, y = float(row[self._ix]), float(row[self._iy])
        ok = math.isfinite(x) and math.isfinite(y)
        if self._iv is not None:
            ok = ok and float(row[self._iv]) > 0.5
        if not ok:
            return GazeSample(t_s, math.nan, math.nan, False, False)
        if self.config.units == "normalized":
            x, y = x * self.screen_width_px, y * self.screen_height_px
        return GazeSample(t_s=t_s, x_px=x, y_px=y)

    def _pull(self) -> None:
        inlet = self._inlet
        offset = self._host_minus_lsl_s
        try:
            while not self._stop.is_set():
                rows, stamps = inlet.pull_chunk(timeout=_PULL_TIMEOUT_S)
                if not rows:
                    continue
                shift = self._to_clock(offset)  # LSL -> host -> runtime clock
                pairs = zip(rows, stamps, strict=True)
                self._q.push(self._to_sample(r, float(t) + shift) for r, t in pairs)
        except Exception as exc:  # the stream is gone: reads raise DeviceDisconnected
            self._q.fail(exc)


def _clock_offset(local_clock) -> float:
    """``time.monotonic() - local_clock()``, the tightest of a few paired readings."""
    best_gap, best = math.inf, 0.0
    for _ in range(7):
        a = time.monotonic()
        lsl_t = local_clock()
        b = time.monotonic()
        if b - a < best_gap:
            best_gap, best = b - a, 0.5 * (a + b) - lsl_t
    return best


def build(config: LslGazeConfig, context: Any = None) -> LslGaze:
    return LslGaze(config, clock=getattr(context, "clock", time.monotonic))


def discover(timeout_s: float = 1.0) -> list[str]:
    """The LSL streams visible from here (name, type, channels, rate)."""
    lsl = import_pylsl()
    return [
        f"LSL stream {i.name()!r} type {i.type()!r}, {i.channel_count()} ch at "
        f"{i.nominal_srate():g} Hz from {i.hostname()}"
        for i in lsl.resolve_streams(wait_time=timeout_s)
    ]
