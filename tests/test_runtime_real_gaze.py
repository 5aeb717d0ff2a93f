"""Core with the team's real gaze pipeline (app.gaze + IntentTracker) over fake devices:
screen px -> video pane -> image px, fixation -> depth -> target, ci from the model."""

from __future__ import annotations

import numpy as np
import pytest

from app.controller import intent
from app.devices.base import GazeSample
from app.devices.fake_set import FakeClock, make_fake_devices
from app.runtime.core import Core
from app.runtime.fakes import FakeAssist
from app.runtime.real_adapters import RealGazePipeline

RATE = 60.0


def _model():
    rng = np.random.default_rng(0)
    X, y = [], []
    n = round(2 * RATE)
    for _ in range(40):
        fx = 2.0 * rng.standard_normal(n)  # a fixation: a few px of noise
        X.append(intent.gaze_features(fx, 2.0 * rng.standard_normal(n)))
        y.append(1)
        sx = rng.uniform(0, 1500, n)  # scanning the screen
        X.append(intent.gaze_features(sx, rng.uniform(0, 1000, n)))
        y.append(0)
    return intent.IntentModel(rate_hz=RATE, unit="px").fit(X, y)


def test_core_with_real_gaze_pipeline():
    clock = FakeClock()
    dev = make_fake_devices(clock)
    pipe = RealGazePipeline(
        gaze_config=None, intent_model=_model(), gaze=dev.gaze, camera=dev.camera
    )
    core = Core(dev, assist=FakeAssist(), gaze_pipeline=pipe)
    rng = np.random.default_rng(1)
    # default video pane: screen (320, 60) size 1280x960 showing a 640x480 image
    sx, sy = 320 + 2 * 400.5, 60 + 2 * 300.5  # image px (400, 300)
    t_next = 0.0
    for i in range(3000):
        clock.t_s = (i + 1) * 1e-3
        while t_next <= clock.t_s:
            x, y = sx + rng.normal(0, 1.5), sy + rng.normal(0, 1.5)
            dev.gaze.feed(GazeSample(t_s=t_next, x_px=x, y_px=y))
            t_next += 1 / RATE
        core.tick(clock.t_s)
    s = core.snapshot()
    assert s.fixating and s.gaze_px == pytest.approx((400.0, 300.0), abs=5)
    assert s.target_world_m is not None
    # fake camera looks straight down from 1 m; image (400, 300) -> x 0.16, y -0.12 m
    assert s.target_world_m[0] == pytest.approx(0.16, abs=0.01)
    assert s.target_world_m[1] == pytest.approx(-0.12, abs=0.01)
    assert s.confidence > 0.9 and s.p_intent > 0.9
