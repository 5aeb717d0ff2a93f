"""Safety boundary: membership exactly as SPEC 6, nearest allowed point, and the
god-object proxy (never rests in the forbidden region, never pops through)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from app.controller.boundary import (
    BoundaryParams,
    ProxyRenderer,
    boundary_force,
    closest_allowed_point,
    is_allowed,
    penetration_depth,
    region_step_bound_m,
    unit_axis,
)

T0 = (0.0, 0.0, 0.0)
# theta = 45 deg: the wall radius is S + h, easy to check by hand.
B45 = BoundaryParams(bottom_radius_m=0.03, height_m=0.05, wall_angle_deg=45.0)


def _local(p, target=T0, axis=(0.0, 0.0, 1.0)):
    a = np.asarray(unit_axis(axis))
    v = np.asarray(p, float) - np.asarray(target, float)
    h = float(v @ a)
    return h, float(np.linalg.norm(v - h * a))


def _in_funnel(p, bp, target=T0, axis=(0.0, 0.0, 1.0), eps=1e-9):
    h, r = _local(p, target, axis)
    cot = 1.0 / math.tan(math.radians(bp.wall_angle_deg))
    return -eps <= h <= bp.height_m + eps and r <= bp.bottom_radius_m + max(h, 0.0) * cot + eps


# ---- BoundaryParams -------------------------------------------------------------------


def test_params_are_keyword_only_and_validated():
    with pytest.raises(TypeError):
        BoundaryParams(0.03, 0.05, 60.0)  # type: ignore[misc]
    with pytest.raises(ValueError, match="bottom_radius_m"):
        BoundaryParams(bottom_radius_m=-0.01, height_m=0.05, wall_angle_deg=60.0)
    with pytest.raises(ValueError, match="height_m"):
        BoundaryParams(bottom_radius_m=0.01, height_m=float("nan"), wall_angle_deg=60.0)
    with pytest.raises(ValueError, match="wall_angle_deg"):
        BoundaryParams(bottom_radius_m=0.01, height_m=0.05, wall_angle_deg=0.0)
    assert B45.rim_radius_m == pytest.approx(0.08)


# ---- membership on hand-made points ---------------------------------------------------


@pytest.mark.parametrize(
    ("point", "allowed"),
    [
        ((0.0, 0.0, 0.0), True),  # bottom centre
        ((0.0, 0.0, -1e-6), False),  # just below the bottom
        ((0.03, 0.0, 0.0), True),  # bottom edge
        ((0.0301, 0.0, 0.0), False),  # just outside the bottom edge
        ((0.05, 0.0, 0.02), True),  # on the wall at h = 2 cm (radius 5 cm)
        ((0.0, -0.05, 0.02), True),  # same, other azimuth
        ((0.0501, 0.0, 0.02), False),  # just outside the wall
        ((0.0, 0.0, 0.049), True),  # inside the funnel, near the top
        ((0.0798, 0.0, 0.0499), True),  # at the rim, just below the plane
        ((0.081, 0.0, 0.0499), False),  # outside the rim, just below the plane
        ((0.5, 0.0, 0.05), True),  # on the upper plane (h >= H), far out
        ((0.5, 0.0, 0.0499), False),  # just below the plane, far out
        ((0.5, 0.3, 1.0), True),  # high above
        ((0.2, 0.0, -0.2), False),  # below the bottom plane, outside
    ],
)
def test_membership_hand_made(point, allowed):
    assert is_allowed(point, T0, B45) is allowed


def test_height_zero_means_off():
    off = BoundaryParams(bottom_radius_m=0.03, height_m=0.0, wall_angle_deg=45.0)
    for p in [(0.0, 0.0, -1.0), (0.5, 0.0, -0.01), (0.0, 0.0, 0.0)]:
        assert is_allowed(p, T0, off)


def test_target_and_axis_are_respected():
    tgt = (0.4, 0.1, 0.2)
    # approach along world +x (e.g. toward the camera): h is measured along x
    assert is_allowed((0.42, 0.1, 0.2), tgt, B45, axis=(1.0, 0.0, 0.0))
    assert not is_allowed((0.399, 0.1, 0.2), tgt, B45, axis=(1.0, 0.0, 0.0))
    assert not is_allowed((0.42, 0.1, 0.2 + 0.06), tgt, B45, axis=(1.0, 0.0, 0.0))
    # the axis need not be unit length
    assert is_allowed((0.4, 0.1, 0.22), tgt, B45, axis=(0.0, 0.0, 7.0))
    assert not is_allowed((0.4, 0.1, 0.199), tgt, B45, axis=(0.0, 0.0, 7.0))
    with pytest.raises(ValueError, match="axis"):
        is_allowed((0.0, 0.0, 0.0), tgt, B45, axis=(0.0, 0.0, 0.0))


def test_vertical_wall_is_a_cylinder():
    cyl = BoundaryParams(bottom_radius_m=0.02, height_m=0.1, wall_angle_deg=90.0)
    assert is_allowed((0.02, 0.0, 0.09), T0, cyl)
    assert not is_allowed((0.0201, 0.0, 0.09), T0, cyl)


# ---- nearest allowed point ------------------------------------------------------------

params_st = st.builds(
    lambda s, h, th: BoundaryParams(bottom_radius_m=s, height_m=h, wall_angle_deg=th),
    st.floats(0.01, 0.07),
    st.floats(0.005, 0.15),
    st.floats(5.0, 85.0),
)
coord = st.floats(-0.25, 0.25)


@settings(max_examples=150, deadline=None)
@given(params_st, coord, coord, coord, st.integers(0, 2**31 - 1))
def test_closest_allowed_point_is_allowed_and_nearest(bp, x, y, z, seed):
    p = (x, y, z)
    q = closest_allowed_point(p, T0, bp)
    assert is_allowed(q, T0, bp)
    if is_allowed(p, T0, bp):
        assert q == p
        assert penetration_depth(p, T0, bp) == 0.0
        return
    d = math.dist(p, q)
    assert penetration_depth(p, T0, bp) == pytest.approx(d)
    # No allowed point in the same half-plane (axisymmetric region) is nearer.
    rng = np.random.default_rng(seed)
    h, r = _local(p)
    u = np.array([x, y, 0.0]) / r if r > 0 else np.array([1.0, 0.0, 0.0])
    rs = np.abs(r + rng.uniform(-1.5 * d, 1.5 * d, 4000))
    hs = h + rng.uniform(-1.5 * d, 1.5 * d, 4000)
    for ri, hi in zip(rs, hs, strict=True):
        cand = ri * u + hi * np.array([0.0, 0.0, 1.0])
        if is_allowed(cand, T0, bp):
            assert math.dist(p, cand) >= d - 2e-9


# ---- the proxy (god-object) -----------------------------------------------------------


def _segment_allowed(a, b, bp, target=T0, axis=(0.0, 0.0, 1.0), n=25):
    a = np.asarray(a)
    b = np.asarray(b)
    return all(is_allowed(a + u * (b - a), target, bp, axis) for u in np.linspace(0.0, 1.0, n))


@settings(max_examples=30, deadline=None)
@given(params_st, st.integers(0, 2**31 - 1), st.floats(0.1, 1.0))
def test_proxy_random_walk_never_rests_or_travels_in_forbidden(bp, seed, speed_m_s):
    """A tool wandering at up to 1 m/s (1 mm per 1 ms tick): the proxy is always allowed
    and each tick's move lies in the allowed region (no pop-through)."""
    rng = np.random.default_rng(seed)
    start = (0.0, 0.0, 0.5 * bp.height_m)
    pr = ProxyRenderer(start_world_m=start)
    tool = np.array(start)
    prev = np.array(start)
    vel = np.zeros(3)
    for _ in range(400):
        vel = 0.9 * vel + rng.normal(0.0, 0.3, 3) * speed_m_s
        n = np.linalg.norm(vel)
        if n > speed_m_s:
            vel *= speed_m_s / n
        tool = np.clip(tool + vel * 1e-3, -0.2, 0.2)
        p = np.array(pr.update(tool, T0, bp, dt_s=1e-3))
        assert is_allowed(p, T0, bp)
        assert _segment_allowed(prev, p, bp, n=9)
        prev = p


def _sweep(bp, start, direction, speed_m_s, dist_m, axis=(0.0, 0.0, 1.0), target=T0):
    """Move the tool from ``start`` along ``direction`` at ``speed_m_s`` (1 kHz); return
    (tool, proxy) arrays. Every proxy position must be allowed."""
    d = np.asarray(direction, float)
    d /= np.linalg.norm(d)
    n = int(round(dist_m / (speed_m_s * 1e-3)))
    pr = ProxyRenderer(start_world_m=start)
    tools, proxies = [], []
    prev = np.asarray(start, float)
    for i in range(1, n + 1):
        tool = np.asarray(start) + d * speed_m_s * 1e-3 * i
        p = np.array(pr.update(tool, target, bp, unit_axis(axis), 1e-3))
        assert is_allowed(p, target, bp, axis)
        assert _segment_allowed(prev, p, bp, target, axis, n=5)
        prev = p
        tools.append(tool)
        proxies.append(p)
    return np.array(tools), np.array(proxies)


speeds = st.sampled_from([0.2, 1.0])
azimuths = st.floats(0.0, 2.0 * math.pi)


def _radial(az):
    return np.array([math.cos(az), math.sin(az), 0.0])


@settings(max_examples=15, deadline=None)
@given(params_st, speeds, azimuths, st.floats(0.1, 0.9))
def test_sweep_through_wall_stays_inside(bp, speed, az, frac):
    """Out through the wall below the plane and on, far past the rim: the proxy stays on
    the funnel side, never gets onto the plane outside."""
    h0 = frac * bp.height_m
    tools, proxies = _sweep(bp, (0.0, 0.0, h0), _radial(az), speed, bp.rim_radius_m + 0.08)
    for p in proxies:
        assert _in_funnel(p, bp), p
    # The tool really went through the wall (it ends well outside).
    assert not is_allowed(tools[-1], T0, bp)


@settings(max_examples=15, deadline=None)
@given(params_st, speeds, azimuths, st.floats(0.0, 0.6))
def test_sweep_past_rim_does_not_pop_onto_plane(bp, speed, az, climb):
    """Out and slightly up through the wall just below the rim, ending below the plane
    outside: the proxy never pops over the rim onto the plane."""
    h0 = bp.height_m - min(0.003, 0.5 * bp.height_m)
    d = _radial(az) + np.array([0.0, 0.0, climb * (bp.height_m - h0) / 0.1])
    tools, proxies = _sweep(bp, (0.0, 0.0, h0), d, speed, bp.rim_radius_m + 0.1)
    for tool, p in zip(tools, proxies, strict=True):
        if not is_allowed(tool, T0, bp):
            assert _in_funnel(p, bp), (tool, p)


@settings(max_examples=15, deadline=None)
@given(params_st, speeds, azimuths, st.floats(0.002, 0.04))
def test_sweep_under_plane_edge_does_not_drop_into_funnel(bp, speed, az, depth):
    """Pushed down through the plane outside the rim, then inward under it past the plane's
    edge: while the tool is in the forbidden region the proxy stays on the plane."""
    depth = min(depth, 0.9 * bp.height_m)
    r0 = bp.rim_radius_m + 0.03
    start = tuple(r0 * _radial(az) + np.array([0.0, 0.0, bp.height_m + 0.01]))
    pr = ProxyRenderer(start_world_m=start)
    # down 1 cm + depth, then inward to the axis
    path = [np.array(start) + np.array([0.0, 0.0, -k]) for k in np.arange(0, 0.01 + depth, 1e-3)]
    low = path[-1]
    for k in np.arange(0.0, r0, speed * 1e-3):
        path.append(low - k * _radial(az))
    prev = np.array(start)
    saw_contact = False
    for tool in path:
        p = np.array(pr.update(tool, T0, bp))
        assert is_allowed(p, T0, bp)
        assert _segment_allowed(prev, p, bp, n=9)
        if not is_allowed(tool, T0, bp):
            saw_contact = True
            h, _ = _local(p)
            assert h >= bp.height_m - 1e-9, (tool, p)
        prev = p
    assert saw_contact


@settings(max_examples=15, deadline=None)
@given(params_st, speeds, st.floats(0.0, 0.95), st.floats(0.0, 1.5))
def test_sweep_through_bottom_stays_on_bottom(bp, speed, frac_r, outward):
    """Down through the bottom (and its edge, with an outward component) to well below:
    the proxy stays in the funnel, on or above the bottom."""
    start = (frac_r * bp.bottom_radius_m, 0.0, 0.5 * bp.height_m)
    d = np.array([outward, 0.0, -1.0])
    _, proxies = _sweep(bp, start, d, speed, 0.5 * bp.height_m + 0.06)
    for p in proxies:
        assert _in_funnel(p, bp)
        assert _local(p)[0] >= -1e-12


def test_sweep_through_wall_along_other_axis():
    """Same mechanism with the approach axis along world -x and an offset target."""
    tgt = (0.5, 0.1, 0.2)
    axis = (-1.0, 0.0, 0.0)
    start = (0.5 - 0.025, 0.1, 0.2)
    _, proxies = _sweep(B45, start, (0.0, 0.0, 1.0), 1.0, 0.2, axis=axis, target=tgt)
    for p in proxies:
        assert _in_funnel(p, B45, tgt, axis)


def test_free_motion_proxy_is_the_tool():
    pr = ProxyRenderer(start_world_m=(0.0, 0.0, 0.2))
    for z in np.linspace(0.2, 0.06, 50):
        tool = (0.3, 0.0, float(z))
        assert pr.update(tool, T0, B45) == tool
    # boundary off: the proxy is the tool wherever it is
    assert pr.update((0.3, 0.0, -0.3), T0, None) == (0.3, 0.0, -0.3)


def test_region_rising_past_a_still_tool_keeps_proxy_allowed_with_bounded_steps():
    """The plane rises (5 cm/s) past a tool held still outside the funnel: the proxy is
    allowed under every tick's parameters, rides up on the plane, and each step is within
    region_step_bound_m; the robot command too (plus its chase)."""
    pr = ProxyRenderer(start_world_m=(0.2, 0.0, 0.01))
    tool = (0.2, 0.0, 0.01)
    old = BoundaryParams(bottom_radius_m=0.05, height_m=0.0005, wall_angle_deg=45.0)
    prev, prev_cmd = np.array(tool), np.array(tool)
    for i in range(1, 2000):
        bp = BoundaryParams(
            bottom_radius_m=0.05, height_m=min(0.0005 + 5e-5 * i, 0.1), wall_angle_deg=45.0
        )
        p = np.array(pr.update(tool, T0, bp, dt_s=1e-3))
        cmd = np.array(pr.command_world_m)
        assert penetration_depth(p, T0, bp) <= 1e-9
        assert penetration_depth(cmd, T0, bp) <= 1e-9
        bound = region_step_bound_m(old, bp)
        assert np.linalg.norm(p - prev) <= bound + 1e-12
        assert np.linalg.norm(cmd - prev_cmd) <= bound + 2 * pr.max_speed_m_per_s * 1e-3 + 1e-12
        prev, prev_cmd, old = p, cmd, bp
    assert prev[2] == pytest.approx(0.1 + 1e-9, abs=1e-6)  # on the plane, above the tool


def test_boundary_force_spring_damper_capped_never_pulls():
    kw = dict(stiffness_n_per_m=300.0, damping_n_s_per_m=2.0, cap_n=3.3)
    assert boundary_force((0.0, 0.0, 0.0), (1.0, 0.0, 0.0), **kw) == (0.0, 0.0, 0.0)
    # 5 mm along +y, still: k e
    assert boundary_force((0.0, 0.005, 0.0), (0.0, 0.0, 0.0), **kw) == pytest.approx((0, 1.5, 0))
    # moving deeper (against e) adds damping; moving out subtracts it
    assert boundary_force((0.0, 0.005, 0.0), (0.0, -0.1, 0.0), **kw)[1] == pytest.approx(1.7)
    assert boundary_force((0.0, 0.005, 0.0), (0.0, 0.1, 0.0), **kw)[1] == pytest.approx(1.3)
    assert boundary_force((0.0, 0.005, 0.0), (0.0, 5.0, 0.0), **kw) == (0.0, 0.0, 0.0)
    f = boundary_force((0.03, 0.04, 0.0), (0.0, 0.0, 0.0), **kw)
    assert math.hypot(*f) == pytest.approx(3.3) and f[0] / f[1] == pytest.approx(0.75)
