"""The Touch's force limits and stylus friction (app.controller.force_limits)."""

from __future__ import annotations

import math

import pytest

from app.controller.force_limits import ForceLimiter, ForceLimitSettings

DT = 1e-3


def _run(lim: ForceLimiter, force, n: int, vel=(0.0, 0.0, 0.0)) -> list[float]:
    out = []
    for _ in range(n):
        f = lim.render(*lim.limit(*force, *vel))
        out.append(math.sqrt(sum(v * v for v in f)))
    return out


def test_peak_cap_and_short_pulses_pass():
    lim = ForceLimiter(ForceLimitSettings(friction_n=0.0))
    mags = _run(lim, (10.0, 0.0, 0.0), 100)  # 100 ms asking for 10 N
    assert max(mags) == pytest.approx(3.3)
    assert min(mags) == pytest.approx(3.3)  # a short pull at the peak is allowed
    # exponential average over a 1 s window after 0.1 s at 3.3 N
    assert lim.average_force_n == pytest.approx(3.3 * -math.expm1(-0.1), rel=1e-3)


def test_a_held_force_is_brought_down_to_the_continuous_rating_smoothly():
    st = ForceLimitSettings(friction_n=0.0)
    lim = ForceLimiter(st)
    avgs, mags = [], []
    for _ in range(8000):  # 8 s asking for the peak
        f = lim.render(*lim.limit(0.0, 3.3, 0.0, 0.0, 0.0, 0.0))
        mags.append(math.sqrt(sum(v * v for v in f)))
        avgs.append(lim.average_force_n)
    assert max(avgs) <= st.continuous_force_n + 1e-9  # the invariant, every tick
    assert mags[-1] == pytest.approx(st.continuous_force_n, abs=0.02)
    steps = [abs(b - a) for a, b in zip(mags, mags[1:], strict=False)]
    assert max(steps) < 0.05  # no kick as the cap comes down (N per 1 ms tick)


def test_friction_opposes_motion_and_vanishes_at_rest():
    lim = ForceLimiter(ForceLimitSettings(friction_n=0.1, friction_velocity_m_s=0.01))
    fx, fy, fz = lim.friction(0.05, 0.0, 0.0)
    assert (fx, fy, fz) == pytest.approx((-0.1, 0.0, 0.0))
    assert lim.friction(0.0, -0.005, 0.0) == pytest.approx((0.0, 0.05, 0.0))  # tapered
    assert lim.friction(0.0, 0.0, 0.0) == (0.0, 0.0, 0.0)
    f = lim.render(*lim.limit(0.0, 0.0, 0.0, 0.0, 0.0, 0.2))
    assert f == pytest.approx((0.0, 0.0, -0.1))


def test_safe_state_restarts_the_average_at_zero():
    lim = ForceLimiter(ForceLimitSettings(friction_n=0.0))
    _run(lim, (0.0, 0.0, 0.8), 500)
    assert lim.average_force_n > 0.3
    lim.note_zero()
    assert lim.average_force_n == 0.0 and lim.last_force_n == 0.0


def test_render_recaps_what_a_later_limit_moved():
    lim = ForceLimiter(ForceLimitSettings(friction_n=0.0, peak_force_n=2.0))
    lim.limit(0.0, 0.0, 5.0, 0.0, 0.0, 0.0)
    assert lim.render(0.0, 0.0, 3.0) == pytest.approx((0.0, 0.0, 2.0))


@pytest.mark.parametrize(
    ("kw", "match"),
    [
        ({"peak_force_n": 0.0}, "peak_force_n"),
        ({"continuous_force_n": 4.0}, "exceeds"),
        ({"continuous_window_s": float("nan")}, "continuous_window_s"),
        ({"friction_n": -0.1}, "friction_n"),
        ({"friction_velocity_m_s": 0.0}, "friction_velocity_m_s"),
        ({"taper_fraction": 0.0}, "taper_fraction"),
    ],
)
def test_bad_settings_are_refused(kw, match):
    with pytest.raises(ValueError, match=match):
        ForceLimitSettings(**kw)
