"""The LSL gaze adapter against a real pylsl outlet over loopback (resolve scope
'machine': discovery and data never leave this host)."""

from __future__ import annotations

import contextlib
import math
import time

import pytest

pylsl = pytest.importorskip("pylsl")
pylsl.set_config_content("[multicast]\nResolveScope = machine\n[ports]\nIPv6 = disable\n")

from app.devices.base import DeviceDisconnected, DeviceTimeout, StaleReading  # noqa: E402
from app.devices.gaze.config import LslGazeConfig  # noqa: E402
from app.devices.gaze.lsl import LslGaze  # noqa: E402


def _outlet(name: str, *, labels=("x", "y"), stype="Gaze", srate=120.0):
    info = pylsl.StreamInfo(name, stype, len(labels), srate, pylsl.cf_float32, f"{name}-src")
    chans = info.desc().append_child("channels")
    for label in labels:
        chans.append_child("channel").append_child_value("label", label)
    return pylsl.StreamOutlet(info)


def _push_until_read(outlet, gaze, rows, *, rounds=200):
    """Push ``rows`` and read back until as many samples came (bounded)."""
    got = []
    for row in rows:
        outlet.push_sample(row)
    for _ in range(rounds):
        with contextlib.suppress(DeviceTimeout):
            got.extend(gaze.read_fresh(0.05))
        if len(got) >= len(rows):
            break
    return got


def test_two_float_channels_no_validity_nan_is_lost():
    outlet = _outlet("gg-test-xy")
    gaze = LslGaze(LslGazeConfig(stream_name="gg-test-xy", resolve_timeout_s=10.0))
    gaze.connect()
    try:
        assert gaze.is_connected and gaze.rate_hz == 120.0
        assert (gaze.stream_name, gaze.stream_type) == ("gg-test-xy", "Gaze")
        before = time.monotonic()
        got = _push_until_read(outlet, gaze, [[100.0, 200.0], [math.nan, math.nan], [5.0, 6.0]])
        after = time.monotonic()
        assert [(s.x_px, s.y_px) for s in got if s.valid] == [(100.0, 200.0), (5.0, 6.0)]
        lost = [s for s in got if not s.valid]
        assert len(lost) == 1 and math.isnan(lost[0].x_px)
        # the stream's clock maps onto the host's monotonic clock
        assert all(before - 1.0 <= s.t_s <= after + 0.1 for s in got)
        assert gaze.read_latest(5.0).x_px == 5.0
    finally:
        gaze.close()
        assert not gaze.is_connected
        gaze.close()  # idempotent
    with pytest.raises(DeviceDisconnected):
        gaze.read_new()


def test_selection_by_type_labels_and_normalized_units():
    outlet = _outlet("gg-test-norm", labels=("valid", "gaze_y", "gaze_x"), stype="GazeNorm")
    cfg = LslGazeConfig(
        stream_type="GazeNorm",
        valid_channel="valid",
        units="normalized",
        screen_width_px=1000,
        screen_height_px=500,
        resolve_timeout_s=10.0,
    )
    gaze = LslGaze(cfg)
    gaze.connect()
    try:
        got = _push_until_read(outlet, gaze, [[1.0, 0.5, 0.25], [0.0, 0.5, 0.25]])
        assert len(got) == 2
        assert got[0].valid and (got[0].x_px, got[0].y_px) == (250.0, 250.0)
        assert not got[1].valid  # validity channel 0
    finally:
        gaze.close()


def test_latest_goes_stale_and_fresh_times_out():
    outlet = _outlet("gg-test-stale")
    gaze = LslGaze(LslGazeConfig(stream_name="gg-test-stale", resolve_timeout_s=10.0))
    gaze.connect()
    try:
        assert len(_push_until_read(outlet, gaze, [[1.0, 2.0]])) == 1
        with pytest.raises(DeviceTimeout):
            gaze.read_fresh(0.05)
        with pytest.raises(StaleReading):
            gaze.read_latest(0.0)
    finally:
        gaze.close()


def test_no_stream_names_what_to_check():
    gaze = LslGaze(LslGazeConfig(stream_name="gg-no-such-stream", resolve_timeout_s=0.3))
    with pytest.raises(DeviceDisconnected, match="LSL app"):
        gaze.connect()
    assert not gaze.is_connected
