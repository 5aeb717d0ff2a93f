"""Geometry, fixation filter (online == batch), tracking loss, targeting."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from app.devices.base import CameraIntrinsics
from app.gaze.fixation import (
    FIXATION,
    LABEL_NAMES,
    LOST,
    SACCADE,
    FixationConfig,
    FixationFilter,
    TrackingLossMonitor,
    filter_recording,
    final_labels_of,
    label_recording,
)
from app.gaze.geometry import ScreenGeometry, VideoPane
from app.gaze.target import GazeTargeter, TargetConfig, depth_patch_from_image, robust_depth_m

GEO = ScreenGeometry(width_px=1920, height_px=1080, width_cm=53.0, height_cm=30.0, distance_cm=60.0)


def push_all(t, x, y, v, *, config=None, geometry=None):
    f = FixationFilter(config or FixationConfig(), geometry=geometry)
    return [
        f.push(a, b, c, d)
        for a, b, c, d in zip(t.tolist(), x.tolist(), y.tolist(), v.tolist(), strict=True)
    ]


def fixation_recording(rng, *, n=3000, rate_hz=500.0, noise_px=3.0, dwell=100):
    t = np.arange(n) / rate_hz
    centres = rng.uniform(100, 1800, size=(n // dwell + 1, 2))
    pos = np.repeat(centres, dwell, axis=0)[:n]
    x = pos[:, 0] + rng.normal(0, noise_px, n)
    y = pos[:, 1] + rng.normal(0, noise_px, n)
    return t, x, y, np.ones(n, dtype=bool), np.arange(n) % dwell == 0


# ---- geometry ------------------------------------------------------------------------


def test_px_deg_round_trip_and_centre():
    assert GEO.px_to_deg(960, 540) == (0.0, 0.0)
    xd, yd = GEO.px_to_deg(1920, 540)
    assert xd == pytest.approx(math.degrees(math.atan(26.5 / 60.0)))
    assert yd == 0.0
    xs = np.array([0.0, 100.0, 1919.0])
    back = GEO.deg_to_px(*GEO.px_to_deg(xs, xs / 2))
    np.testing.assert_allclose(back[0], xs, atol=1e-9)
    np.testing.assert_allclose(back[1], xs / 2, atol=1e-9)


@given(st.floats(0, 1919), st.floats(0, 1079))
def test_local_scale_matches_exact_angle(x, y):
    # one px displacement: the local scale and the exact angle agree within the
    # foreshortening of an oblique view (at most ~11 % at this screen's corners)
    exact = GEO.px_to_deg_distance(x, y, x + 1.0, y)
    local = GEO.deg_per_px_at(x, y)
    assert 0.85 * exact <= local <= 1.15 * exact


def test_geometry_rejects_bad_values():
    with pytest.raises(ValueError, match="distance_cm"):
        ScreenGeometry(width_px=10, height_px=10, width_cm=1, height_cm=1, distance_cm=0)


def test_video_pane_maps_and_inverts():
    pane = VideoPane(
        x_px=320, y_px=60, width_px=1280, height_px=960, image_width_px=640, image_height_px=480
    )
    assert pane.screen_to_image(320, 60) == (-0.5, -0.5)
    assert pane.screen_to_image(319.9, 100) is None
    assert pane.screen_to_image(1600, 100) is None  # right edge is outside
    assert pane.screen_to_image(math.nan, 100) is None
    u, v = pane.screen_to_image(960, 540)
    assert (u, v) == (319.5, 239.5)
    assert pane.image_to_screen(u, v) == pytest.approx((960, 540))
    assert pane.image_to_screen(640, 0) is None


# ---- fixation filter -----------------------------------------------------------------


def test_stable_fixation_is_labelled_fixation_and_saccades_break():
    rng = np.random.default_rng(1)
    t, x, y, v, onsets = fixation_recording(rng)
    lab = label_recording(t, x, y, v)
    # every jump between fixation centres is a break: the first sample of each new fixation
    # is not yet a fixation (window of one sample), the rest are, once the window has
    # settled (a small step, or settle_time_s: a few samples at most at 500 Hz)
    assert np.all(lab[onsets] == SACCADE)
    assert np.mean(lab[~onsets] == FIXATION) > 0.98
    after = np.flatnonzero(onsets) + 6
    assert np.all(lab[after[after < lab.size]] == FIXATION)


def test_settling_keeps_a_decelerating_tail_out_of_the_fixation():
    # a slow, steady glide after a jump (a saccade's tail at 500 Hz) is not a fixation until
    # a step is as small as the noise, or settle_time_s passed
    cfg = FixationConfig(settle_time_s=1.0, settle_k=1.5, dispersion_k=3.0)
    f = FixationFilter(cfg)
    rng = np.random.default_rng(0)
    for i in range(200):  # a fixation with 1 px noise teaches the filter its noise
        f.push(i * 0.002, 100 + rng.normal(0, 1), 100 + rng.normal(0, 1), True)
    t0 = 200 * 0.002
    assert f.push(t0, 400.0, 100.0, True).label == "saccade"  # the jump
    # a 2.8 px step: inside the step and dispersion thresholds (~5.1 and ~3.2 px here), so
    # the window grows, but above the settle threshold (1.5 x ~1.7 px): not yet a fixation
    est = f.push(t0 + 0.002, 402.8, 100.0, True)
    assert est.label == "saccade" and est.duration_s == pytest.approx(0.002)
    est = f.push(t0 + 0.004, 401.4, 100.0, True)  # a small step: settled
    assert est.label == "fixation" and est.duration_s == pytest.approx(0.004)
    # without the settle rule the 2.8 px step would already count as fixation
    g = FixationFilter(FixationConfig(settle_time_s=1.0, settle_k=100.0, dispersion_k=3.0))
    rng = np.random.default_rng(0)
    for i in range(200):
        g.push(i * 0.002, 100 + rng.normal(0, 1), 100 + rng.normal(0, 1), True)
    g.push(t0, 400.0, 100.0, True)
    assert g.push(t0 + 0.002, 402.8, 100.0, True).label == "fixation"


def test_estimate_is_the_window_centroid_and_duration_grows():
    f = FixationFilter()
    pts = [(0.0, 100.0, 100.0), (0.002, 101.0, 99.0), (0.004, 99.0, 101.0)]
    for t, x, y in pts:
        est = f.push(t, x, y, True)
    assert est.fixating and est.label == "fixation"
    assert est.x_px == pytest.approx(100.0) and est.y_px == pytest.approx(100.0)
    assert est.duration_s == pytest.approx(0.004)
    est = f.push(0.006, 600.0, 600.0, True)  # a saccade: window falls back to one sample
    assert est.label == "saccade" and not est.fixating and est.duration_s == 0.0
    assert (est.x_px, est.y_px) == (600.0, 600.0)


@pytest.mark.parametrize("geometry", [None, GEO])
def test_push_and_batch_agree_exactly(geometry):
    rng = np.random.default_rng(7)
    n = 6000
    t = np.cumsum(rng.uniform(0.0005, 0.04, n))  # irregular, fractional
    t[100:110] = t[100]  # duplicated timestamps
    centres = rng.uniform(0, 1920, size=(n // 40 + 1, 2))
    pos = np.repeat(centres, rng.integers(5, 80), axis=0)[:n]
    if pos.shape[0] < n:
        pos = np.vstack([pos, np.repeat(pos[-1:], n - pos.shape[0], axis=0)])
    noise = np.repeat(rng.uniform(0.5, 30.0, n // 500 + 1), 500)[:n]  # changing noise level
    x = pos[:, 0] + rng.normal(0, 1, n) * noise
    y = pos[:, 1] + rng.normal(0, 1, n) * noise
    v = rng.random(n) > 0.05
    x[rng.random(n) < 0.02] = np.nan
    y[rng.random(n) < 0.02] = np.inf
    est = push_all(t, x, y, v, geometry=geometry)
    res = filter_recording(t, x, y, v, geometry=geometry)
    codes = np.array([LABEL_NAMES.index(e.label) for e in est], dtype=np.uint8)
    np.testing.assert_array_equal(codes, res.labels_online)
    final = np.array([LABEL_NAMES.index(lab) for lab in final_labels_of(est)], dtype=np.uint8)
    np.testing.assert_array_equal(final, res.labels)
    assert np.sum(final != codes) > 10  # the decision delay revises some onsets here
    np.testing.assert_array_equal(np.array([e.x_px for e in est]), res.x_px)
    np.testing.assert_array_equal(np.array([e.y_px for e in est]), res.y_px)
    np.testing.assert_array_equal(np.array([e.duration_s for e in est]), res.duration_s)
    assert len(set(codes.tolist())) == 3  # the case exercises every label


@settings(max_examples=40, deadline=None)
@given(
    st.lists(
        st.tuples(
            st.floats(0.0, 0.2),
            st.one_of(st.floats(-50, 2000), st.just(math.nan)),
            st.floats(-50, 1200),
            st.booleans(),
        ),
        min_size=1,
        max_size=200,
    ),
    st.integers(1, 5),
    st.integers(1, 20),
    st.sampled_from([-0.5, 0.0, 1.0]),
)
def test_push_and_batch_agree_on_arbitrary_input(samples, min_samples, window, onset_k):
    dt, x, y, v = (np.array(c) for c in zip(*samples, strict=True))
    t = np.cumsum(dt)
    cfg = FixationConfig(
        min_samples=min_samples, noise_window=window, noise_update_every=3, onset_k=onset_k
    )
    est = push_all(t, x, y, v.astype(bool), config=cfg)
    codes = np.array([LABEL_NAMES.index(lab) for lab in final_labels_of(est)], dtype=np.uint8)
    np.testing.assert_array_equal(codes, label_recording(t, x, y, v, config=cfg))
    online = np.array([LABEL_NAMES.index(e.label) for e in est], dtype=np.uint8)
    np.testing.assert_array_equal(online, filter_recording(t, x, y, v, config=cfg).labels_online)


def test_noise_estimate_adapts_to_noise_level():
    rng = np.random.default_rng(3)
    for noise_px in (1.0, 20.0):
        t, x, y, v, onsets = fixation_recording(rng, noise_px=noise_px, dwell=200)
        f = FixationFilter()
        for a, b, c in zip(t, x, y, strict=True):
            f.push(a, b, c, True)
        # median step of 2-D Gaussian noise: sqrt(2 ln 2) * sqrt(2) * sigma ~ 1.67 sigma
        assert f.noise == pytest.approx(1.665 * noise_px, rel=0.35)
        lab = label_recording(t, x, y, v)
        assert np.mean(lab[~onsets] == FIXATION) > 0.97


def test_lost_samples_and_blinks():
    f = FixationFilter()
    for i in range(10):
        f.push(i * 0.01, 100.0, 100.0, True)
    assert f.push(0.10, math.nan, 100.0, True).label == "lost"
    lost = f.push(0.11, 100.0, 100.0, False)  # flagged invalid
    assert lost.label == "lost" and math.isnan(lost.x_px) and not lost.fixating
    # a short dropout is bridged: the fixation goes on
    est = f.push(0.12, 100.0, 100.0, True)
    assert est.label == "fixation" and est.duration_s == pytest.approx(0.12)
    # a blink longer than max_gap_s ends the fixation
    est = f.push(0.12 + 0.3, 100.0, 100.0, True)
    assert est.label == "saccade" and est.duration_s == 0.0


def test_bad_timestamps_are_refused():
    f = FixationFilter()
    f.push(1.0, 0.0, 0.0, True)
    with pytest.raises(ValueError, match="must not decrease"):
        f.push(0.5, 0.0, 0.0, True)
    with pytest.raises(ValueError, match="finite"):
        f.push(math.nan, 0.0, 0.0, True)
    with pytest.raises(ValueError, match="index 2"):
        label_recording([0.0, 1.0, 0.5], [0, 0, 0], [0, 0, 0])


def test_config_validation():
    with pytest.raises(ValueError, match="step_k"):
        FixationConfig(step_k=0.0)
    with pytest.raises(ValueError, match="decision_delay_samples"):
        FixationConfig(decision_delay_samples=2)
    with pytest.raises(ValueError, match="onset_k"):
        FixationConfig(onset_k=math.nan)
    with pytest.raises(ValueError, match="min_samples"):
        FixationConfig(min_samples=0)


@pytest.mark.parametrize("rate_hz", [30.0, 60.0, 120.0, 300.0, 500.0, 1200.0])
def test_any_rate(rate_hz):
    rng = np.random.default_rng(int(rate_hz))
    dwell = max(int(rate_hz * 0.3), 6)
    t, x, y, v, onsets = fixation_recording(rng, n=dwell * 20, rate_hz=rate_hz, dwell=dwell)
    res = filter_recording(t, x, y, v, geometry=GEO)
    online, lab = res.labels_online, res.labels
    assert np.all(online[onsets] == SACCADE) and np.all(lab[onsets] == SACCADE)
    assert np.mean(online[~onsets] == FIXATION) > 0.97
    # rule 5 calls the sample before an (instantaneous) jump its onset; elsewhere it acts
    # only before the rare noise step that breaks a window
    pre = np.roll(onsets, -1)
    assert np.mean(lab[~pre] != online[~pre]) < 0.03
    assert np.mean(lab[~onsets & ~pre] == FIXATION) > 0.97


def test_all_lost_recording():
    lab = label_recording(np.arange(5.0), np.full(5, np.nan), np.zeros(5))
    assert np.all(lab == LOST)


def test_tracking_loss_rule():
    m = TrackingLossMonitor()
    assert m.lost(0.0)  # nothing tracked yet
    assert not m.update(1.0, True)
    assert not m.update(1.75, False)  # exactly 0.75 s: not more than
    assert m.update(1.7501, False)
    assert not m.update(1.8, True)


# ---- targeting -----------------------------------------------------------------------

K = CameraIntrinsics(
    width_px=640, height_px=480, fx_px=525.0, fy_px=525.0, cx_px=319.5, cy_px=239.5
)


def camera_looking_down(height_m=1.0):
    # camera at (0, 0, h), optical axis = world -z;
    # image x right = world +x, image y down = world -y
    T = np.eye(4)
    T[:3, :3] = np.array([[1.0, 0, 0], [0, -1.0, 0], [0, 0, -1.0]])
    T[:3, 3] = [0.0, 0.0, height_m]
    return T


def test_target_deprojects_and_projects_back():
    tg = GazeTargeter(intrinsics=K, T_world_camera=camera_looking_down(), config=TargetConfig())
    depth = np.full((480, 640), 0.8)
    p = tg.target_from_image_px(319.5 + 52.5, 239.5, depth_patch_from_image(depth))
    np.testing.assert_allclose(p, [0.08, 0.0, 0.2], atol=1e-12)
    u, v = tg.project_world_to_image(p)
    assert (u, v) == pytest.approx((372.0, 239.5))
    assert tg.project_world_to_image([0.0, 0.0, 2.0]) is None  # behind the camera


def test_robust_depth_ignores_zeros_and_outliers():
    assert robust_depth_m(np.array([0.0, 0.0, 1.0, 1.1, 0.9, np.nan, 5.0, 1.02])) == pytest.approx(
        1.02
    )
    assert math.isnan(robust_depth_m(np.zeros(9)))
    tg = GazeTargeter(intrinsics=K, T_world_camera=np.eye(4))
    holes = np.zeros((480, 640))
    assert tg.target_from_image_px(100, 100, depth_patch_from_image(holes)) is None
    assert tg.target_with_reason(100, 100, depth_patch_from_image(holes)).reason == "no_depth"
    assert tg.target_with_reason(700, 100, depth_patch_from_image(holes)).reason == "outside_image"


def test_end_effector_and_object_filters():
    cfg = TargetConfig(ee_exclusion_radius_px=20.0, support_z_m=0.0, min_height_m=0.02)
    tg = GazeTargeter(intrinsics=K, T_world_camera=camera_looking_down(), config=cfg)
    depth = np.full((480, 640), 1.0)  # the bare table at z = 0
    depth[200:280, 300:340] = 0.9  # an object 10 cm tall
    patch = depth_patch_from_image(depth)
    assert tg.target_with_reason(100, 100, patch).reason == "no_object"
    r = tg.target_with_reason(320, 240, patch)
    assert r.reason == "ok" and r.p_world_m[2] == pytest.approx(0.1)
    assert (
        tg.target_with_reason(320, 240, patch, end_effector_px=(330, 250)).reason == "end_effector"
    )
    assert tg.target_with_reason(320, 240, patch, end_effector_px=(400, 250)).reason == "ok"


def test_targeter_validates_inputs():
    with pytest.raises(ValueError, match="rigid"):
        GazeTargeter(intrinsics=K, T_world_camera=np.diag([2.0, 1, 1, 1]))
    with pytest.raises(ValueError, match="together"):
        TargetConfig(support_z_m=0.0)


def test_dropped_samples_and_fractional_irregular_times():
    # rows missing from the stream (a gap of a few sample periods, no NaN row) and jittered
    # fractional timestamps do not break a fixation; duration follows the real clock
    rng = np.random.default_rng(4)
    t = 1234.5678 + np.arange(300) / 120.0 + rng.normal(0, 0.0005, 300)
    t = np.sort(t)
    keep = np.ones(300, dtype=bool)
    keep[[50, 51, 52, 120, 200, 201]] = False  # dropped rows
    t = t[keep]
    x = 700 + rng.normal(0, 2, t.size)
    y = 300 + rng.normal(0, 2, t.size)
    est = push_all(t, x, y, np.ones(t.size, dtype=bool))
    assert np.mean([e.label == "fixation" for e in est]) > 0.97  # rare noise breaks only
    after_gap = np.flatnonzero(np.diff(t) > 1.5 / 120.0) + 1
    assert after_gap.size >= 3
    for k in after_gap:  # the samples right after each drop extend the window
        assert est[k].label == "fixation"
        assert est[k].duration_s - est[k - 1].duration_s == pytest.approx(t[k] - t[k - 1])


@settings(max_examples=60, deadline=None)
@given(
    st.lists(st.floats(-1, 1), min_size=4, max_size=4).filter(
        lambda q: sum(v * v for v in q) > 0.01
    ),
    st.lists(st.floats(-2, 2), min_size=3, max_size=3),
    st.floats(0, 639),
    st.floats(0, 479),
    st.floats(0.2, 5.0),
)
def test_deproject_then_project_is_identity(q, trans, u, v, depth):
    w, x, y, z = np.asarray(q) / np.linalg.norm(q)
    R = np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = trans
    tg = GazeTargeter(intrinsics=K, T_world_camera=T)
    p = tg.target_from_image_px(u, v, lambda *_: np.full(5, depth))
    # the point lies at the given depth along the optical axis of the camera
    p_cam = R.T @ (p - np.asarray(trans))
    assert p_cam[2] == pytest.approx(depth, rel=1e-9)
    assert tg.project_world_to_image(p) == pytest.approx((u, v), abs=1e-6)


def _fixation_then(f, last_xy):
    """Push a 200 ms noiseless-ish fixation at (100, 100) (500 Hz), one more sample at
    ``last_xy``, then a saccade sample at (400, 100); return the last two estimates."""
    rng = np.random.default_rng(5)
    for i in range(100):
        f.push(i * 0.002, 100 + rng.normal(0, 1), 100 + rng.normal(0, 1), True)
    small = f.push(0.200, *last_xy, True)
    jump = f.push(0.202, 400.0, 100.0, True)
    return small, jump


def test_decision_delay_revises_the_saccade_onset():
    # the eye starts moving towards x = 400: online still a fixation, finally a saccade
    small, jump = _fixation_then(FixationFilter(), (101.5, 100.0))
    assert small.label == "fixation" and jump.label == "saccade"
    assert jump.prev_label == "saccade" and jump.prev_t_s == 0.200
    # the same sample lying behind the centroid (away from the saccade) stays a fixation
    small, jump = _fixation_then(FixationFilter(), (97.0, 100.0))
    assert small.label == "fixation" and jump.prev_label == "fixation"
    # decision delay off: the final label is the online label
    small, jump = _fixation_then(
        FixationFilter(FixationConfig(decision_delay_samples=0)), (101.5, 100.0)
    )
    assert jump.prev_label == "fixation"
    # a lost sample carries no decision; the previous valid sample's comes with the next
    f = FixationFilter()
    f.push(0.0, 1.0, 1.0, True)
    assert f.push(0.002, 1.0, 1.0, True).prev_label == "saccade"  # window of one: online
    assert f.push(0.004, math.nan, 1.0, True).prev_label is None
    assert f.push(0.006, 1.0, 1.0, True).prev_t_s == 0.002


def test_decision_delay_off_gives_online_labels_in_batch():
    rng = np.random.default_rng(11)
    t, x, y, v, _ = fixation_recording(rng, n=2000, rate_hz=60.0, noise_px=8.0, dwell=15)
    cfg = FixationConfig(decision_delay_samples=0)
    res = filter_recording(t, x, y, v, config=cfg)
    np.testing.assert_array_equal(res.labels, res.labels_online)
    np.testing.assert_array_equal(res.labels_online, filter_recording(t, x, y, v).labels_online)
