"""SnapshotFrames: the console's renders of the core's snapshots (one per snapshot)."""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from app.devices.fake_set import make_fake_devices
from app.runtime.camera_frames import SnapshotFrames
from app.runtime.core import Core
from app.runtime.fakes import FakeAssist, FakeGazePipeline


class CountingRenderer:
    def __init__(self) -> None:
        self.calls: list[tuple[tuple, object]] = []

    def render(self, qpos, *, scene_seed=None) -> np.ndarray:
        self.calls.append((tuple(qpos), scene_seed))
        return np.full((4, 6, 3), len(self.calls), dtype=np.uint8)


def _core_snapshot():
    core = Core(
        make_fake_devices(time.monotonic), assist=FakeAssist(), gaze_pipeline=FakeGazePipeline()
    )
    core.tick(time.monotonic())
    return core.snapshot()


def test_one_render_per_snapshot_with_its_qpos_and_scene_seed():
    made: list[CountingRenderer] = []

    def factory() -> CountingRenderer:
        made.append(CountingRenderer())
        return made[-1]

    frames = SnapshotFrames(factory)
    assert made == []  # built at the first frame, not before
    snap = dataclasses.replace(_core_snapshot(), t_s=1.0, qpos=(0.1, 0.2), extra={"scene_seed": 7})
    t, img = frames.frame(snap)
    assert t == 1.0 and img.shape == (4, 6, 3) and img[0, 0, 0] == 1
    assert frames.frame(snap)[1] is img  # the same snapshot: no second render
    later = dataclasses.replace(snap, t_s=1.01, qpos=(0.3, 0.4), extra={})
    t2, img2 = frames.frame(later)
    assert t2 == 1.01 and img2[0, 0, 0] == 2
    assert len(made) == 1
    assert made[0].calls == [((0.1, 0.2), 7), ((0.3, 0.4), None)]


def test_a_snapshot_without_qpos_has_no_frame():
    frames = SnapshotFrames(CountingRenderer)
    assert frames.frame(dataclasses.replace(_core_snapshot(), qpos=None)) is None
