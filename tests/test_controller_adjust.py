"""Adjustment by confidence (SPEC 7): sci, adjusted boundary, gain, rate limiter."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from app.controller.adjust import (
    BoundaryAdjust,
    BoundaryRanges,
    BoundaryRateLimiter,
    BoundaryRates,
    adjust_boundary,
    guidance_gain,
    scaled_confidence,
)
from app.controller.boundary import BoundaryParams

CUTTING = BoundaryParams(bottom_radius_m=0.05, height_m=0.05, wall_angle_deg=30.0)  # set 2
GRASPING = BoundaryParams(bottom_radius_m=0.03, height_m=0.05, wall_angle_deg=60.0)  # set 5


def test_scaled_confidence_examples():
    assert scaled_confidence(0.0) == -1.0
    assert scaled_confidence(0.6) == 0.0
    assert scaled_confidence(1.0) == 1.0
    assert scaled_confidence(0.3) == pytest.approx(-0.5)
    assert scaled_confidence(0.8) == pytest.approx(0.5)
    assert scaled_confidence(0.5, threshold=0.5) == 0.0
    with pytest.raises(ValueError, match="threshold"):
        scaled_confidence(0.5, threshold=1.0)


def test_cutting_worked_examples():
    hi = adjust_boundary(CUTTING, scaled_confidence(1.0))
    assert hi.bottom_radius_m == pytest.approx(0.03, abs=1e-12)
    assert hi.height_m == pytest.approx(0.10, abs=1e-12)
    assert hi.wall_angle_deg == pytest.approx(55.0, abs=1e-12)
    lo = adjust_boundary(CUTTING, scaled_confidence(0.0))
    assert lo.bottom_radius_m == pytest.approx(0.07, abs=1e-12)
    assert lo.height_m == pytest.approx(0.0, abs=1e-12)
    assert lo.wall_angle_deg == pytest.approx(5.0, abs=1e-12)
    # at the threshold nothing moves
    assert adjust_boundary(CUTTING, scaled_confidence(0.6)) == CUTTING


def test_grasping_clamps_to_ranges():
    hi = adjust_boundary(GRASPING, 1.0)
    assert hi.bottom_radius_m == pytest.approx(0.01)
    assert hi.height_m == pytest.approx(0.10)
    assert hi.wall_angle_deg == pytest.approx(85.0)
    lo = adjust_boundary(GRASPING, -1.0)
    assert (lo.bottom_radius_m, lo.height_m, lo.wall_angle_deg) == pytest.approx((0.05, 0.0, 35.0))


def test_guidance_gain():
    assert guidance_gain(-1.0) == 0.0
    assert guidance_gain(0.0) == 0.0
    assert guidance_gain(0.4) == 0.4
    assert guidance_gain(1.0) == 1.0
    assert guidance_gain(scaled_confidence(0.5)) == 0.0


@settings(max_examples=300, deadline=None)
@given(
    st.floats(0.01, 0.07),
    st.floats(0.0, 0.15),
    st.floats(5.0, 85.0),
    st.floats(0.0, 1.0),
    st.floats(0.05, 0.95),
    st.floats(-0.06, 0.06),
    st.floats(-0.15, 0.15),
    st.floats(-80.0, 80.0),
)
def test_adjusted_parameters_always_within_range(s, h, th, ci, t, ms, mh, mth):
    rng = BoundaryRanges()
    out = adjust_boundary(
        BoundaryParams(bottom_radius_m=s, height_m=h, wall_angle_deg=th),
        scaled_confidence(ci, t),
        max_adjust=BoundaryAdjust(bottom_radius_m=ms, height_m=mh, wall_angle_deg=mth),
        ranges=rng,
    )
    assert rng.bottom_radius_m[0] <= out.bottom_radius_m <= rng.bottom_radius_m[1]
    assert rng.height_m[0] <= out.height_m <= rng.height_m[1]
    assert rng.wall_angle_deg[0] <= out.wall_angle_deg <= rng.wall_angle_deg[1]
    assert -1.0 <= scaled_confidence(ci, t) <= 1.0


def test_rate_limiter_bounds_each_step_and_ramps_a_new_target():
    lim = BoundaryRateLimiter(rates=BoundaryRates())
    dt = 1e-3
    lim.step(CUTTING, dt)  # first step: S, theta from the set values, H from 0
    assert lim.height_m == pytest.approx(0.05 * dt)
    assert lim.bottom_radius_m == CUTTING.bottom_radius_m
    for _ in range(2000):
        prev = lim.rendered
        cur = lim.step(adjust_boundary(CUTTING, 1.0), dt)
        assert abs(cur.bottom_radius_m - prev.bottom_radius_m) <= 0.05 * dt + 1e-15
        assert abs(cur.height_m - prev.height_m) <= 0.05 * dt + 1e-15
        assert abs(cur.wall_angle_deg - prev.wall_angle_deg) <= 50.0 * dt + 1e-12
    assert lim.rendered == adjust_boundary(CUTTING, 1.0)
    lim.new_target()
    assert lim.height_m == 0.0
    r = lim.step(adjust_boundary(CUTTING, 1.0), 0.5)
    assert r.height_m == pytest.approx(0.025)
    with pytest.raises(ValueError, match="dt_s"):
        lim.step(CUTTING, -1.0)
