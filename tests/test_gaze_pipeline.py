"""The gaze loop's path: screen sample -> fixation -> image px -> depth -> world target."""

from __future__ import annotations

import numpy as np
import pytest

from app.devices.base import CameraIntrinsics
from app.gaze.geometry import VideoPane
from app.gaze.pipeline import GazePipeline, PipelineConfig
from app.gaze.target import GazeTargeter, TargetConfig, depth_patch_from_image

K = CameraIntrinsics(
    width_px=640, height_px=480, fx_px=525.0, fy_px=525.0, cx_px=319.5, cy_px=239.5
)
PANE = VideoPane(
    x_px=320, y_px=60, width_px=1280, height_px=960, image_width_px=640, image_height_px=480
)


def make_pipeline(history_window_s=None, **target_kw):
    T = np.eye(4)
    T[:3, :3] = np.array([[1.0, 0, 0], [0, -1.0, 0], [0, 0, -1.0]])  # looking down from 1 m
    T[:3, 3] = [0.0, 0.0, 1.0]
    tg = GazeTargeter(intrinsics=K, T_world_camera=T, config=TargetConfig(**target_kw))
    cfg = PipelineConfig(min_fixation_s=0.1, history_window_s=history_window_s)
    return GazePipeline(targeter=tg, pane=PANE, config=cfg)


def look(p, t0, x, y, patch, *, dur=0.3, rate=60.0, valid=True):
    outs = []
    for i in range(int(dur * rate)):
        outs.append(p.push(t0 + i / rate, x, y, valid, patch))
    return outs


def test_fixation_sets_target_after_min_duration_and_holds_it():
    depth = np.full((480, 640), 0.8)
    depth[:, 400:] = 0.0  # the right part of the image has no valid depth
    patch = depth_patch_from_image(depth)
    p = make_pipeline()
    outs = look(p, 0.0, 960.0, 540.0, patch)  # screen centre = image (319.5, 239.5)
    first = next(i for i, o in enumerate(outs) if o.target_world_m is not None)
    assert outs[first].target_updated and outs[first].estimate.duration_s >= 0.1
    assert all(o.target_world_m is None for o in outs[:first])
    np.testing.assert_allclose(outs[-1].target_world_m, [0.0, 0.0, 0.2], atol=1e-9)
    assert sum(o.target_updated for o in outs) == 1  # a still fixation is targeted once
    # a new fixation where there is no depth: no new target, the previous one stays
    outs = look(p, 1.0, 1500.0, 540.0, patch)
    assert all(o.target_world_m is not None for o in outs)
    np.testing.assert_allclose(outs[-1].target_world_m, [0.0, 0.0, 0.2], atol=1e-9)
    assert any(o.reason == "no_depth" for o in outs)
    # a fixation off the video pane never targets
    outs = look(p, 2.0, 100.0, 100.0, patch)
    assert all(o.image_px is None for o in outs) and not any(o.target_updated for o in outs)


def test_end_effector_fixation_is_ignored():
    patch = depth_patch_from_image(np.full((480, 640), 0.8))
    p = make_pipeline(ee_exclusion_radius_px=15.0)
    outs = [
        p.push(i / 60.0, 960.0, 540.0, True, patch, end_effector_px=(322.0, 241.0))
        for i in range(30)
    ]
    assert all(o.target_world_m is None for o in outs)
    assert any(o.reason == "end_effector" for o in outs)


def test_tracking_loss_after_075_s():
    patch = depth_patch_from_image(np.full((480, 640), 0.8))
    p = make_pipeline()
    look(p, 0.0, 960.0, 540.0, patch)
    t_last = 0.3 - 1 / 60.0
    outs = look(p, 0.3, 960.0, 540.0, patch, dur=1.0, valid=False)
    lost = [o.tracking_lost for o in outs]
    times = [0.3 + i / 60.0 for i in range(len(outs))]
    assert lost == [t - t_last > 0.75 for t in times]
    assert p.push(1.4, 960.0, 540.0, True, patch).tracking_lost is False


def test_pipeline_config_validation():
    with pytest.raises(ValueError, match="max_untracked_s"):
        PipelineConfig(max_untracked_s=0.0)


def test_gaze_config_yaml_restates_defaults_and_builds_a_pipeline():
    from app.config.base import CONFIG_DIR, ConfigError
    from app.gaze.config import GazeConfig, load_gaze_config

    cfg = load_gaze_config(CONFIG_DIR / "gaze.yaml")
    assert cfg == GazeConfig()
    p = cfg.build_pipeline(intrinsics=K, T_world_camera=np.eye(4))
    assert p.pane == PANE and p.config.min_fixation_s == 0.1
    geo = load_gaze_config(
        None,
        ["screen={width_px: 1920, height_px: 1080, width_cm: 53, height_cm: 30, distance_cm: 60}"],
    )
    assert geo.geometry().distance_cm == 60
    with pytest.raises(ConfigError, match="fixation.saccade_speed_k"):
        load_gaze_config(None, ["fixation.saccade_speed_k=-1"])
    with pytest.raises(ConfigError, match="set together"):
        load_gaze_config(None, ["target.support_z_m=0.0"])


@pytest.mark.parametrize("history", [None, 2.0])
def test_gaze_history_keeps_the_most_looked_at_candidate(history):
    depth = np.full((480, 640), 0.8)
    patch = depth_patch_from_image(depth)
    p = make_pipeline(history_window_s=history)
    look(p, 0.0, 960.0, 540.0, patch, dur=1.0)  # object A at the image centre, 1 s
    outs = look(p, 1.0, 1200.0, 540.0, patch, dur=0.3)  # a 0.3 s glance at B
    a = np.array([0.0, 0.0, 0.2])
    if history is None:  # latest fixation wins
        assert outs[-1].target_world_m[0] > 0.05
    else:  # A has more fixation time in the last 2 s
        np.testing.assert_allclose(outs[-1].target_world_m, a, atol=1e-9)
        outs = look(p, 1.3, 1200.0, 540.0, patch, dur=1.5)  # now B for longer
        assert outs[-1].target_world_m[0] > 0.05


def test_target_history_window_and_merging():
    from app.gaze.pipeline import TargetHistory

    h = TargetHistory(window_s=1.0, merge_radius_m=0.05)
    h.observe(0.0, np.array([0.0, 0.0, 0.0]), 0.5)
    h.observe(0.1, np.array([0.02, 0.0, 0.0]), 0.2)  # same candidate
    h.observe(0.2, np.array([1.0, 0.0, 0.0]), 0.6)
    ranked = h.dwell(0.5)
    assert len(ranked) == 2 and ranked[0][1] == pytest.approx(0.7)
    assert h.dwell(1.05)[0][1] == pytest.approx(0.6)  # the first one aged out
    assert h.best(5.0) is None
    with pytest.raises(ValueError, match="window_s"):
        TargetHistory(window_s=0.0)
