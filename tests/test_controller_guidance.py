"""Guidance field (SPEC 5): weight, combined point, normalized strength, gf_max."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from app.controller.guidance import (
    combined_point,
    gf_max,
    gf_max_isotropic,
    guidance_strength,
    potential_weight,
)

SIGMA = 0.4
D = (0.3, 0.3, 1.0)  # 1.0 on the depth axis (device z)
unit = st.floats(0.0, 1.0)
point = st.tuples(unit, unit, unit)


def test_weight_uses_sigma_squared_as_covariance():
    pg = (0.5, 0.5, 0.5)
    assert potential_weight(pg, pg, SIGMA) == 1.0
    # one sigma away along an axis: exp(-1/2)
    assert potential_weight((0.9, 0.5, 0.5), pg, SIGMA) == pytest.approx(math.exp(-0.5), 1e-12)
    # Sigma^-1 = diag(sigma^2) (the paper's typo) would give exp(-0.5 * 0.16 * 0.25) ~ 0.98
    assert potential_weight((1.0, 0.5, 0.5), pg, SIGMA) == pytest.approx(
        math.exp(-0.5 * 0.25 / 0.16), 1e-12
    )
    # per-axis sigma
    assert potential_weight((0.6, 0.5, 0.5), pg, (0.1, 1.0, 1.0)) == pytest.approx(
        math.exp(-0.5), 1e-12
    )


def test_combined_point_examples():
    pj = np.array([0.2, 0.3, 0.4])
    pg = np.array([0.6, 0.5, 0.5])
    np.testing.assert_array_equal(combined_point(pj, pg, SIGMA, 0.0), pj)
    c = combined_point(pj, pg, SIGMA, D)
    w = potential_weight(pj, pg, SIGMA)
    np.testing.assert_allclose(c, pj * (1 - w * np.array(D)) + pg * w * np.array(D), atol=1e-15)
    # at the target c is the target
    np.testing.assert_allclose(combined_point(pg, pg, SIGMA, D), pg, atol=1e-15)


def _profile(distances, axis=2):
    pg = np.array([0.0, 0.0, 0.0])
    out = []
    for r in distances:
        pj = pg.copy()
        pj[axis] = r
        out.append(float(np.linalg.norm(guidance_strength(pj, pg, SIGMA, D))))
    return np.array(out)


def test_profile_in_units_of_sigma():
    r = np.linspace(0.0, 1.0, 2001)
    prof = _profile(r)
    assert prof[0] == 0.0  # zero at the target
    peak = int(np.argmax(prof))
    assert r[peak] == pytest.approx(SIGMA, abs=1e-3)  # largest at distance sigma
    assert prof[peak] == pytest.approx(1.0, abs=1e-9)  # on the d = 1 axis it reaches 1
    assert np.all(prof[r > 3 * SIGMA] < 0.06 * prof[peak])  # under 6 % beyond 3 sigma
    # along a d = 0.3 axis the peak is 0.3 of it, at the same distance
    prof_x = _profile(r, axis=0)
    assert r[int(np.argmax(prof_x))] == pytest.approx(SIGMA, abs=1e-3)
    assert prof_x.max() == pytest.approx(0.3, abs=1e-9)


@pytest.mark.parametrize("sigma", [0.1, 0.25, 0.4, 0.7, 1.0])
@pytest.mark.parametrize("d", [(0.3, 0.3, 1.0), (1.0, 1.0, 1.0), (0.5, 0.2, 0.1), 0.7])
def test_gf_max_matches_closed_form_for_isotropic_sigma(sigma, d):
    assert gf_max(sigma, d) == pytest.approx(gf_max_isotropic(sigma, d), rel=1e-9)


def test_gf_max_numeric_for_wide_sigma():
    # sigma > 1: the optimum is at the cube's corner region, not at distance sigma;
    # the numeric value is the true maximum over a dense sample.
    sigma = (1.5, 0.3, 2.0)
    m = gf_max(sigma, D)
    rng = np.random.default_rng(1)
    delta = rng.uniform(0, 1, (200000, 3))
    s = np.asarray(sigma)
    w = np.exp(-0.5 * np.sum((delta / s) ** 2, 1))
    vals = w * np.linalg.norm(delta * np.asarray(D), axis=1)
    assert vals.max() <= m * (1 + 1e-9)
    assert vals.max() >= 0.99 * m


# gf_max is a grid search (tens of ms, cached): draw sigma and d from a few shapes.
SIGMAS = [0.4, (0.1, 0.4, 0.8), (1.5, 0.3, 2.0), (0.05, 0.05, 0.05)]
DS = [D, (1.0, 1.0, 1.0), (0.0, 0.5, 0.2), (0.9, 0.0, 0.0)]


@settings(max_examples=300, deadline=None)
@given(point, point, st.sampled_from(SIGMAS), st.sampled_from(DS))
def test_normalized_strength_never_above_one(pj, pg, sigma, d):
    gf = guidance_strength(pj, pg, sigma, d)
    assert np.linalg.norm(gf) <= 1.0 + 1e-9


def test_zero_weights_give_zero_force_and_bad_inputs_raise():
    np.testing.assert_array_equal(guidance_strength((0.1, 0.2, 0.3), (0.5, 0.5, 0.5), 0.4, 0), 0)
    with pytest.raises(ValueError, match="sigma"):
        potential_weight((0, 0, 0), (1, 1, 1), 0.0)
    with pytest.raises(ValueError, match="d"):
        combined_point((0, 0, 0), (1, 1, 1), 0.4, 1.5)
    with pytest.raises(ValueError, match="3-vector"):
        combined_point((0, 0), (1, 1, 1), 0.4, 0.5)
    with pytest.raises(ValueError, match="finite"):
        guidance_strength((math.nan, 0, 0), (1, 1, 1), 0.4, 0.5)
