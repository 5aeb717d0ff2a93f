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


def make_pipeline(history_window_s=None, *, dwell_s=0.1, retarget_distance_m=0.03, **target_kw):
    T = np.eye(4)
    T[:3, :3] = np.array([[1.0, 0, 0], [0, -1.0, 0], [0, 0, -1.0]])  # looking down from 1 m
    T[:3, 3] = [0.0, 0.0, 1.0]
    tg = GazeTargeter(intrinsics=K, T_world_camera=T, config=TargetConfig(**target_kw))
    cfg = PipelineConfig(
        dwell_s=dwell_s, retarget_distance_m=retarget_distance_m, history_window_s=history_window_s
    )
    return GazePipeline(targeter=tg, pane=PANE, config=cfg)


def look(p, t0, x, y, patch, *, dur=0.3, rate=60.0, valid=True):
    outs = []
    for i in range(int(dur * rate)):
        outs.append(p.push(t0 + i / rate, x, y, valid, patch))
    return outs


def test_fixation_sets_target_after_the_dwell_and_holds_it():
    depth = np.full((480, 640), 0.8)
    depth[:, 400:] = 0.0  # the right part of the image has no valid depth
    patch = depth_patch_from_image(depth)
    p = make_pipeline()
    outs = look(p, 0.0, 960.0, 540.0, patch)  # screen centre = image (319.5, 239.5)
    first = next(i for i, o in enumerate(outs) if o.target_world_m is not None)
    assert outs[first].new_target and outs[first].estimate.duration_s >= 0.1
    assert all(o.target_world_m is None for o in outs[:first])
    np.testing.assert_allclose(outs[-1].target_world_m, [0.0, 0.0, 0.2], atol=1e-9)
    assert sum(o.new_target for o in outs) == 1 and p.new_targets == 1
    # a new fixation where there is no depth: no new target, the previous one stays,
    # and the fixation is reported missed once
    outs = look(p, 1.0, 1500.0, 540.0, patch)
    assert all(o.target_world_m is not None for o in outs)
    np.testing.assert_allclose(outs[-1].target_world_m, [0.0, 0.0, 0.2], atol=1e-9)
    assert any(o.reason == "no_depth" for o in outs) and sum(o.missed for o in outs) == 1
    # a fixation off the video pane never targets
    outs = look(p, 2.0, 100.0, 100.0, patch)
    assert all(o.image_px is None for o in outs) and not any(o.target_updated for o in outs)


def test_a_glance_shorter_than_the_dwell_does_not_move_the_target():
    patch = depth_patch_from_image(np.full((480, 640), 0.8))
    p = make_pipeline(dwell_s=0.8)
    look(p, 0.0, 960.0, 540.0, patch, dur=1.5)  # object A, 1.5 s
    a = p.target_world_m.copy()
    outs = look(p, 1.5, 1300.0, 540.0, patch, dur=0.5)  # a 0.5 s glance at B, 10 cm away
    assert not any(o.target_updated for o in outs)
    np.testing.assert_allclose(outs[-1].target_world_m, a)
    outs = look(p, 2.0, 960.0, 540.0, patch, dur=1.0)  # back on A: same object, no change
    assert not any(o.new_target for o in outs) and p.new_targets == 1
    outs = look(p, 3.0, 1300.0, 540.0, patch, dur=1.2)  # B for longer than the dwell
    assert sum(o.new_target for o in outs) == 1 and p.new_targets == 2
    assert outs[-1].target_world_m[0] > 0.05


def test_target_follows_the_fixation_as_it_goes_on():
    # the depth under the gaze changes while one fixation lasts (a surface the first
    # samples read wrongly): the target follows the running estimate, as a refinement
    depth = np.full((480, 640), 0.8)
    p = make_pipeline(dwell_s=0.1)
    outs = []
    for i in range(60):
        depth[:, :] = 0.8 - 0.0002 * i  # 12 mm over the fixation, well under 3 cm
        outs.append(p.push(i / 60.0, 960.0, 540.0, True, depth_patch_from_image(depth)))
    ups = [o for o in outs if o.target_updated]
    assert len(ups) > 20 and sum(o.new_target for o in outs) == 1
    # the target is the running mean of the points under the fixation: it moved from
    # the first estimate toward the latest point
    z_first, z_last = ups[0].target_world_m[2], outs[-1].target_world_m[2]
    assert z_first + 0.003 < z_last < 1.0 - (0.8 - 0.0002 * 59)


def test_another_fixation_within_the_retarget_distance_does_not_move_the_target():
    patch = depth_patch_from_image(np.full((480, 640), 0.8))
    p = make_pipeline(dwell_s=0.1, retarget_distance_m=0.03)
    look(p, 0.0, 960.0, 540.0, patch, dur=0.5)
    a = p.target_world_m.copy()
    # after a look elsewhere (a gap longer than dwell_max_gap_s), a fixation 10 image px
    # = 20 screen px away: 1.5 cm at 0.8 m, within 3 cm
    outs = look(p, 1.0, 980.0, 540.0, patch, dur=0.5)
    assert not any(o.target_updated for o in outs)
    np.testing.assert_allclose(p.target_world_m, a)
    outs = look(p, 2.0, 1060.0, 540.0, patch, dur=0.5)  # 50 image px: 7.6 cm
    assert sum(o.new_target for o in outs) == 1


def test_end_effector_fixation_is_ignored():
    patch = depth_patch_from_image(np.full((480, 640), 0.8))
    p = make_pipeline(ee_exclusion_radius_px=15.0)
    outs = [
        p.push(i / 60.0, 960.0, 540.0, True, patch, end_effector_px=(322.0, 241.0))
        for i in range(30)
    ]
    assert all(o.target_world_m is None for o in outs)
    assert any(o.reason == "end_effector" for o in outs)


def test_pipeline_config_validation():
    with pytest.raises(ValueError, match="dwell_s"):
        PipelineConfig(dwell_s=-1.0)
    with pytest.raises(ValueError, match="retarget_distance_m"):
        PipelineConfig(retarget_distance_m=float("nan"))


def test_gaze_config_yaml_restates_defaults_and_builds_a_pipeline():
    from app.config.base import CONFIG_DIR, ConfigError
    from app.gaze.config import GazeConfig, load_gaze_config

    cfg = load_gaze_config(CONFIG_DIR / "gaze.yaml")
    assert cfg == GazeConfig()
    p = cfg.build_pipeline(intrinsics=K, T_world_camera=np.eye(4))
    assert p.pane == PANE and p.config == PipelineConfig()
    p = load_gaze_config(None, ["dwell_s=1.5", "retarget_distance_m=0.05"]).build_pipeline(
        intrinsics=K, T_world_camera=np.eye(4)
    )
    assert (p.config.dwell_s, p.config.retarget_distance_m) == (1.5, 0.05)
    geo = load_gaze_config(
        None,
        ["screen={width_px: 1920, height_px: 1080, width_cm: 53, height_cm: 30, distance_cm: 60}"],
    )
    assert geo.geometry().distance_cm == 60
    with pytest.raises(ConfigError, match="fixation.step_k"):
        load_gaze_config(None, ["fixation.step_k=-1"])
    with pytest.raises(ConfigError, match="set together"):
        load_gaze_config(None, ["target.support_z_m=0.0"])
    with pytest.raises(ConfigError, match="dwell_s"):
        load_gaze_config(None, ["dwell_s=-0.1"])


def test_default_dwell_is_longer_than_the_simulated_eyes_glances_and_scanning_fixations():
    from app.sim.config import EyeConfig
    from app.sim.eye import longest_glance_s

    eye = EyeConfig()
    dwell = PipelineConfig().dwell_s
    assert dwell > eye.fixation_duration_s[1]
    assert dwell > longest_glance_s(eye)


@pytest.mark.parametrize("history", [None, 2.0])
def test_gaze_history_keeps_the_most_looked_at_candidate(history):
    depth = np.full((480, 640), 0.8)
    patch = depth_patch_from_image(depth)
    p = make_pipeline(history_window_s=history)
    look(p, 0.0, 960.0, 540.0, patch, dur=1.0)  # object A at the image centre, 1 s
    outs = look(p, 1.0, 1200.0, 540.0, patch, dur=0.3)  # a 0.3 s fixation on B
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
