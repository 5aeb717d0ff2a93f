"""The seeded synthetic recordings (simulation) and the filter's accuracy on them."""

from __future__ import annotations

import numpy as np
import pytest
from sklearn.metrics import cohen_kappa_score

from app.devices.base import GazeSample
from app.gaze.fixation import FIXATION, LOST, FixationFilter, label_recording
from app.gaze.synthetic import (
    LAB_500HZ,
    REMOTE_60HZ,
    TRUE_BLINK,
    TRUE_FIXATION,
    TRUE_SACCADE,
    generate_recording,
)


@pytest.mark.parametrize("profile", [REMOTE_60HZ, LAB_500HZ])
def test_recording_is_seeded_and_plausible(profile):
    a = generate_recording(profile, duration_s=20.0, seed=11)
    b = generate_recording(profile, duration_s=20.0, seed=11)
    c = generate_recording(profile, duration_s=20.0, seed=12)
    np.testing.assert_array_equal(a.x_px, b.x_px)
    assert not np.array_equal(a.t_s, c.t_s)
    assert np.all(np.diff(a.t_s) >= 0)
    rate = 1.0 / np.median(np.diff(a.t_s))
    assert rate == pytest.approx(profile.rate_hz, rel=0.05)
    assert a.t_s.size < 20.0 * profile.rate_hz  # dropped rows
    assert set(np.unique(a.truth)) == {TRUE_FIXATION, TRUE_SACCADE, TRUE_BLINK}
    assert 0.75 < np.mean(a.truth == TRUE_FIXATION) < 0.95
    assert 0.8 < a.valid.mean() < 0.99
    assert np.all(np.isnan(a.x_px[~a.left_valid & ~a.right_valid]))
    one_eye = a.left_valid ^ a.right_valid
    assert one_eye.any() and np.all(np.isfinite(a.x_px[one_eye]))  # reported, yet invalid


@pytest.mark.parametrize(("profile", "floor"), [(REMOTE_60HZ, 0.55), (LAB_500HZ, 0.7)])
def test_filter_agrees_with_ground_truth(profile, floor):
    # a regression guard on one fixed report seed; the bench gives the full comparison
    rec = generate_recording(profile, duration_s=40.0, seed=123)
    lab = label_recording(rec.t_s, rec.x_px, rec.y_px, rec.valid, geometry=rec.geometry)
    m = rec.valid
    assert np.all(lab[~m] == LOST)
    assert cohen_kappa_score(rec.truth[m] == TRUE_FIXATION, lab[m] == FIXATION) > floor


def test_one_eye_invalid_is_lost_via_gaze_sample():
    f = FixationFilter()
    for i in range(5):
        f.push_sample(GazeSample(t_s=i * 0.01, x_px=50.0, y_px=50.0))
    est = f.push_sample(GazeSample(t_s=0.05, x_px=50.0, y_px=50.0, left_valid=False))
    assert est.label == "lost"
    assert f.push_sample(GazeSample(t_s=0.06, x_px=50.0, y_px=50.0)).label == "fixation"


def test_scatter_sees_correlated_noise():
    # AR(1)-filtered noise (as remote trackers output) has small steps but a wide scatter;
    # the speed threshold follows the measured speed noise, so fixations are not chopped up
    rng = np.random.default_rng(2)
    n, phi, sd = 4000, 0.8, 10.0
    e = np.zeros((n, 2))
    w = rng.normal(0, sd * np.sqrt(1 - phi * phi), (n, 2))
    for i in range(1, n):
        e[i] = phi * e[i - 1] + w[i]
    f = FixationFilter()
    labs = [f.push(i / 60.0, 500 + e[i, 0], 500 + e[i, 1], True).label for i in range(n)]
    assert f.scatter > 1.2 * f.speed_noise / 60.0  # scatter vs the median step (px)
    assert np.mean(np.array(labs) == "fixation") > 0.95
