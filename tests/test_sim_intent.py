"""The simulation's intent model: fitted from simulated collection sessions, shipped."""

from __future__ import annotations

import numpy as np
import pytest

from app.sim import intent_fit


def test_shipped_model_is_synthetic_60hz_px():
    m = intent_fit.load_sim_intent_model()
    assert m.metadata["synthetic"] is True
    assert m.rate_hz == 60.0 and m.unit == "px"


def test_session_labels_follow_the_papers_rule():
    t, x, y, valid, intent, presses = intent_fit.simulate_session(seed=3, presses=3)
    n = 120  # round(2 s x 60 Hz)
    assert len(presses) == 3
    assert intent.sum() == 3 * n
    for tp in presses:
        idx = np.flatnonzero(valid & (t < tp))[-n:]
        assert intent[idx].all()
    assert not intent[~valid].any()


def test_fixation_windows_score_higher_than_scanning_windows():
    from app.controller.intent import gaze_features

    m = intent_fit.load_sim_intent_model()
    rng = np.random.default_rng(0)
    fix = gaze_features(900 + 6 * rng.standard_normal(120), 500 + 6 * rng.standard_normal(120))
    scan = gaze_features(rng.uniform(100, 1800, 120), rng.uniform(100, 1000, 120))
    assert m.posterior(fix) > 0.5 > m.posterior(scan)


@pytest.mark.slow
def test_regenerating_gives_the_shipped_model():
    shipped = intent_fit.load_sim_intent_model()
    meta = shipped.metadata
    fresh = intent_fit.fit_sim_intent_model(
        seed=meta["seed"], sessions=meta["sessions"], presses=meta["presses_per_session"]
    )
    np.testing.assert_allclose(fresh.theta, shipped.theta, rtol=1e-9)
    np.testing.assert_allclose(fresh.var, shipped.var, rtol=1e-9)
    np.testing.assert_allclose(fresh.prior, shipped.prior, rtol=1e-9)


@pytest.mark.slow
def test_another_tracker_rate_gets_a_model_fitted_at_that_rate():
    from app.sim.config import EyeConfig

    m = intent_fit.sim_intent_model_for(EyeConfig(rate_hz=30.0))
    assert m.rate_hz == 30.0 and m.metadata["synthetic"] is True
    assert intent_fit.sim_intent_model_for(EyeConfig()).rate_hz == 60.0  # the shipped one
