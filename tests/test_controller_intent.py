"""Intent confidence (SPEC 3): features, closed-form naive Bayes, JSON, tracker."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from sklearn.naive_bayes import GaussianNB

from app.controller.intent import (
    IntentModel,
    IntentModelError,
    IntentTracker,
    confidence_from_posterior,
    gaze_features,
)


def _training(rng, n=300):
    """Synthetic features: tight fixations (intent) vs scattered gaze (no intent)."""
    xi = np.c_[rng.gamma(4, 2, n), rng.gamma(4, 1, n), rng.normal(130, 12, n)]
    xn = np.c_[rng.gamma(4, 20, n), rng.gamma(4, 9, n), rng.normal(115, 20, n)]
    return np.r_[xi, xn], np.r_[np.ones(n, int), np.zeros(n, int)]


@pytest.fixture(scope="module")
def model():
    X, y = _training(np.random.default_rng(0))
    return IntentModel(rate_hz=120.0, unit="px", metadata={"synthetic": True}).fit(X, y)


# ---- features ---------------------------------------------------------------------------


def test_features_worked_example():
    # x = 0..8, y = 0: smoothed = 2, 3, 4, 5, 6 (9 points -> 5); mean 4; distances
    # 2, 1, 0, 1, 2: G1 = 2, G2 = 1.2, G3 = 3 (1, 0, 1 are strictly below 1.2).
    g1, g2, g3 = gaze_features(np.arange(9.0), np.zeros(9))
    assert g1 == pytest.approx(2.0, abs=1e-12)
    assert g2 == pytest.approx(1.2, abs=1e-12)
    assert g3 == 3 and isinstance(g3, int)


def test_features_smooth_first_and_need_five_points():
    # A single outlier is averaged down by the 5-point filter before the distances.
    x = np.zeros(9)
    x[4] = 10.0
    g1, g2, _ = gaze_features(x, np.zeros(9))
    # smoothed: 2, 2, 2, 2, 2 -> all at the mean
    assert g1 == pytest.approx(0.0, abs=1e-12) and g2 == pytest.approx(0.0, abs=1e-12)
    assert gaze_features([1, 2, 3, 4, 5], [0, 0, 0, 0, 0]) == (0.0, 0.0, 0)
    with pytest.raises(ValueError, match="at least 5"):
        gaze_features([1, 2, 3, 4], [1, 2, 3, 4])
    with pytest.raises(ValueError, match="equally long"):
        gaze_features([1, 2, 3, 4, 5], [1, 2, 3, 4])
    with pytest.raises(ValueError, match="finite"):
        gaze_features([1, 2, math.nan, 4, 5], [1, 2, 3, 4, 5])


def test_confidence_from_posterior():
    assert confidence_from_posterior(0.0) == 0.0
    assert confidence_from_posterior(0.49) == 0.0
    assert confidence_from_posterior(0.5) == 0.0
    assert confidence_from_posterior(0.75) == pytest.approx(0.5)
    assert confidence_from_posterior(1.0) == 1.0
    with pytest.raises(ValueError):
        confidence_from_posterior(1.2)


# ---- model ----------------------------------------------------------------------------------


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_closed_form_posterior_equals_sklearn(seed):
    rng = np.random.default_rng(seed)
    X, y = _training(rng, n=200 + 50 * seed)
    m = IntentModel(rate_hz=60.0).fit(X, y)
    ref = GaussianNB().fit(X, y)
    Xt = np.r_[X, rng.uniform(0, 200, (300, 3))]
    mine = np.array([m.posterior(x) for x in Xt])
    np.testing.assert_allclose(mine, ref.predict_proba(Xt)[:, 1], rtol=0, atol=1e-9)


def test_json_round_trip_is_plain_data(model):
    text = model.to_json()
    data = json.loads(text)
    assert data["rate_hz"] == 120.0 and data["unit"] == "px"
    assert data["metadata"]["synthetic"] is True
    m2 = IntentModel.from_json(text)
    for f in [(5.0, 3.0, 120), (80.0, 40.0, 100), (0.0, 0.0, 0)]:
        assert m2.posterior(f) == model.posterior(f)
    assert m2.metadata == model.metadata


def _mutated(model, **changes):
    data = json.loads(model.to_json())
    data.update(changes)
    return json.dumps(data)


@pytest.mark.parametrize(
    ("text_fn", "message"),
    [
        (lambda m: "not json", "not valid JSON"),
        (lambda m: "[1, 2]", "JSON object"),
        (lambda m: _mutated(m, format="pickle"), "format"),
        (lambda m: _mutated(m, var=[[1, 1, -1], [1, 1, 1]]), "variances"),
        (lambda m: _mutated(m, var=[[1, 1], [1, 1]]), "2x3"),
        (lambda m: _mutated(m, class_prior=[0.2, 0.2]), "priors"),
        (lambda m: _mutated(m, unit="mm"), "unit"),
        (lambda m: _mutated(m, rate_hz="fast"), "rate_hz"),
        (lambda m: _mutated(m, theta=[[1, 2, "x"], [1, 2, 3]]), "intent model"),
        (
            lambda m: json.dumps({k: v for k, v in json.loads(m.to_json()).items() if k != "var"}),
            "field 'var' is missing",
        ),
    ],
)
def test_from_json_refuses_invalid_models(model, text_fn, message):
    with pytest.raises(IntentModelError, match=message):
        IntentModel.from_json(text_fn(model))


def test_rate_and_unit_are_enforced(model):
    model.ensure_compatible(120.0, "px")
    with pytest.raises(IntentModelError, match="120 Hz.*60 Hz"):
        model.ensure_compatible(60.0, "px")
    with pytest.raises(IntentModelError, match="'deg'"):
        model.ensure_compatible(120.0, "deg")
    with pytest.raises(IntentModelError, match="60 Hz"):
        IntentTracker(model, rate_hz=60.0)
    with pytest.raises(IntentModelError, match="not fitted"):
        IntentModel().posterior((1.0, 2.0, 3.0))
    with pytest.raises(IntentModelError, match="both classes"):
        IntentModel().fit(np.ones((4, 3)), [1, 1, 1, 1])


# ---- tracker ---------------------------------------------------------------------------------


@pytest.mark.parametrize("rate_hz", [60.0, 120.0])
def test_tracker_equals_features_on_last_valid_window(rate_hz):
    X, y = _training(np.random.default_rng(5))
    m = IntentModel(rate_hz=rate_hz).fit(X, y)
    tr = IntentTracker(m, rate_hz=rate_hz)
    n = round(2.0 * rate_hz)
    rng = np.random.default_rng(7)
    valid_x, valid_y = [], []
    t = 0.0
    for i in range(3 * n):
        t += 1.0 / rate_hz
        valid = rng.random() > 0.1  # 10 % dropped samples (blinks): skipped, not counted
        x, y_ = 600 + 30 * math.sin(i / 25) + rng.normal(0, 4), 400 + rng.normal(0, 4)
        est = tr.push(t, x if valid else math.nan, y_ if valid else math.nan, valid)
        if valid:
            valid_x.append(x)
            valid_y.append(y_)
        if len(valid_x) < n:
            assert est.confidence == 0.0 and est.features is None
        elif valid:
            ref = gaze_features(valid_x[-n:], valid_y[-n:])
            assert est.features[0] == pytest.approx(ref[0], rel=1e-9, abs=1e-9)
            assert est.features[1] == pytest.approx(ref[1], rel=1e-9, abs=1e-9)
            assert est.features[2] == ref[2]
            assert est.p_intent == pytest.approx(m.posterior(ref), abs=1e-9)
            assert est.confidence == pytest.approx(confidence_from_posterior(est.p_intent))


def _fixating(tr, t0, n, rate_hz=120.0):
    est = None
    rng = np.random.default_rng(int(t0 * 1000))
    for i in range(n):
        est = tr.push(t0 + i / rate_hz, 500 + rng.normal(0, 2), 300 + rng.normal(0, 2), True)
    return est, t0 + n / rate_hz


def _scaled_training(rate_hz):
    """A model fitted at ``rate_hz`` on 2 s segments of steady fixations (intent) and of
    gaze wandering over the screen (no intent): G3 counts samples, so it is per rate."""
    rng = np.random.default_rng(11)
    n = round(2.0 * rate_hz)
    X, y = [], []
    for _ in range(60):
        X.append(gaze_features(500 + rng.normal(0, 2, n), 300 + rng.normal(0, 2, n)))
        y.append(1)
        walk = np.cumsum(rng.normal(0, 15, (n, 2)), axis=0)
        X.append(gaze_features(500 + walk[:, 0], 300 + walk[:, 1]))
        y.append(0)
    return IntentModel(rate_hz=rate_hz, unit="px").fit(X, y)


@pytest.mark.parametrize("rate_hz", [60.0, 120.0])
def test_blink_keeps_confidence_where_the_last_valid_segment_put_it(rate_hz):
    """SPEC 3: invalid samples are skipped; a 0.3 s blink leaves ci as it was."""
    tr = IntentTracker(_scaled_training(rate_hz), rate_hz=rate_hz)
    est, t = _fixating(tr, 0.0, round(3 * rate_hz), rate_hz)
    assert est.confidence > 0.5  # a steady fixation reads as intent
    n_blink = round(0.3 * rate_hz)
    during = [tr.push(t + i / rate_hz, math.nan, math.nan, False) for i in range(n_blink)]
    assert all(e.confidence == est.confidence for e in during)
    assert all(e.p_intent == est.p_intent and not e.tracking_lost for e in during)
    # the window was not shortened: the next valid sample has a full segment again
    after, _ = _fixating(tr, t + 0.3, 1, rate_hz)
    assert after.features is not None and after.confidence > 0.5


@pytest.mark.parametrize("rate_hz", [60.0, 120.0])
def test_loss_longer_than_limit_gives_zero_until_tracking_returns(rate_hz):
    tr = IntentTracker(_scaled_training(rate_hz), rate_hz=rate_hz)
    est, t = _fixating(tr, 0.0, round(3 * rate_hz), rate_hz)
    assert est.confidence > 0.5
    t_last_valid = t - 1.0 / rate_hz
    # 1.2 s without tracking: ci kept up to 0.75 s after the last valid sample, 0 after
    lost = [
        (t + i / rate_hz, tr.push(t + i / rate_hz, math.nan, math.nan, False))
        for i in range(round(1.2 * rate_hz))
    ]
    for ti, e in lost:
        if ti - t_last_valid <= 0.75:
            assert e.confidence == est.confidence and not e.tracking_lost
        else:
            assert e.confidence == 0.0 and e.p_intent == 0.0 and e.tracking_lost
    assert lost[-1][1].tracking_lost
    # a short gap right after the loss keeps reporting lost (0), not the old estimate
    assert tr.push(t + 1.25, math.nan, math.nan, False).confidence == 0.0
    # tracking returns: confidence is computed again (SPEC: 0 only while lost)
    back, _ = _fixating(tr, t + 1.3, 1, rate_hz)
    assert not back.tracking_lost and back.confidence > 0.5


def test_never_tracked_is_lost(model):
    tr = IntentTracker(model, rate_hz=120.0)
    e = tr.push(0.0, math.nan, math.nan, False)
    assert e.tracking_lost and e.confidence == 0.0


def test_tracker_restart_after_loss_and_reset(model):
    tr = IntentTracker(model, rate_hz=120.0, restart_after_loss=True)
    _, t = _fixating(tr, 0.0, 240)
    for i in range(120):
        tr.push(t + i / 120, math.nan, math.nan, False)
    est, _ = _fixating(tr, t + 1.0, 239)
    assert est.confidence == 0.0 and est.features is None  # window refilling
    est, _ = _fixating(tr, t + 3.0, 1)
    assert est.features is not None
    tr.reset()
    assert tr.valid_count == 0
    assert tr.push(10.0, 1.0, 1.0, True).confidence == 0.0


def test_tracking_loss_rule_boundaries():
    from app.controller.intent import TrackingLoss

    loss = TrackingLoss(0.75)
    assert loss.lost_at(0.0)  # nothing tracked yet
    loss.valid_at(1.0)
    assert not loss.lost_at(1.75)  # exactly 0.75 s: not more than
    assert loss.lost_at(1.7501)
    assert loss.lost_at(float("nan"))
    loss.valid_at(1.8)
    assert not loss.lost_at(1.8)
    loss.reset()
    assert loss.lost_at(2.0)
    with pytest.raises(ValueError, match="tracking_loss_s"):
        TrackingLoss(0.0)
