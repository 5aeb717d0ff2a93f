"""The assist step: agrees with the public functions, caps and rate-limits its force,
no target means no aid, bad input is refused."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from app.config.controller import ControllerConfig
from app.controller.adjust import BoundaryRates, adjust_boundary, guidance_gain, scaled_confidence
from app.controller.assist import (
    AssistController,
    AssistInput,
    AssistSettings,
    assist_target,
)
from app.controller.boundary import (
    BoundaryParams,
    ProxyRenderer,
    boundary_force,
    is_allowed,
    unit_axis,
)
from app.controller.force_limits import ForceLimitSettings
from app.controller.guidance import guidance_strength

CFG = ControllerConfig()
BASE = CFG.assist_settings("grasping")
WS = BASE.workspace
# Ramps so fast that what is rendered equals what is set within one tick, so the step can
# be checked against the documented functions.
FAST = dict(
    rates=BoundaryRates(bottom_radius_m_per_s=1e9, height_m_per_s=1e9, wall_angle_deg_per_s=1e12),
    guidance_gain_rate_per_s=1e9,
    force_rate_n_per_s=1e12,
    target_rate_m_per_s=1e9,
    release_time_s=1e-9,  # releases complete at once: the bare proxy's output
    # the aids' own math: no stylus friction (its own tests below)
    force_limits=ForceLimitSettings(friction_n=0.0),
)


def _settings(base: AssistSettings = BASE, **kw) -> AssistSettings:
    fields = {f: getattr(base, f) for f in base.__dataclass_fields__}
    fields.update(kw)
    return AssistSettings(**fields)


def _inp(pos, *, vel=(0.0, 0.0, 0.0), target=None, ci=1.0, mode="boundary", adj=True, dt=1e-3):
    return AssistInput(tuple(pos), tuple(vel), target, ci, mode, adj, dt)


dev = st.tuples(st.floats(-0.08, 0.08), st.floats(-0.06, 0.06), st.floats(-0.035, 0.035))
world = st.tuples(st.floats(0.33, 0.57), st.floats(-0.3, 0.3), st.floats(0.02, 0.3))


# ---- the fast step agrees with the documented functions ----------------------------------


@settings(max_examples=200, deadline=None)
@given(
    dev, dev, world, st.floats(0.0, 1.0), st.booleans(), st.sampled_from(["cutting", "grasping"])
)
def test_guidance_step_equals_public_functions(pos, vel, target, ci, adj, task):
    s = _settings(CFG.assist_settings(task), **FAST)
    ctl = AssistController(s)
    ctl.reset(pos)
    out = ctl.step(_inp(pos, vel=vel, target=target, ci=ci, mode="guidance", adj=adj))
    sci = scaled_confidence(ci, s.threshold)
    gain = guidance_gain(sci) if adj else 1.0
    pj = s.workspace.device_to_normalized(pos)
    pg = s.workspace.world_to_normalized(target)
    f = gain * s.guidance_force_cap_n * guidance_strength(pj, pg, s.sigma, s.d)
    np.testing.assert_allclose(out.force_device_n, f, rtol=0, atol=1e-12)
    rot = np.asarray(s.workspace.R_world_device)
    np.testing.assert_allclose(out.guidance_force_world_n, rot @ f, rtol=0, atol=1e-12)
    assert out.scaled_confidence == pytest.approx(sci, abs=1e-12)
    assert out.guidance_gain == pytest.approx(gain, abs=1e-12)
    want = adjust_boundary(s.initial_boundary, sci, max_adjust=s.max_adjust, ranges=s.ranges)
    want = want if adj else s.initial_boundary
    np.testing.assert_allclose(out.boundary_set.as_tuple(), want.as_tuple(), rtol=0, atol=1e-12)
    sw = s.workspace.device_to_world(pos)
    np.testing.assert_allclose(out.stylus_world_m, sw, rtol=0, atol=1e-12)
    np.testing.assert_allclose(out.robot_target_world_m, s.workspace.clamp_world(sw), atol=1e-12)
    assert out.boundary_force_world_n == (0.0, 0.0, 0.0)


def _boundary_force_reference(s: AssistSettings, proxy_w, stylus_w, vel_dev):
    e_w = np.asarray(proxy_w) - np.asarray(stylus_w)
    if not np.any(e_w):
        return np.zeros(3)
    e_d = np.linalg.solve(s.workspace.matrix, e_w)
    pd = np.linalg.norm(e_d)
    n = e_d / pd
    mag = s.boundary_stiffness_n_per_m * pd - s.boundary_damping_n_s_per_m * float(
        np.dot(vel_dev, n)
    )
    f = max(mag, 0.0) * n
    norm = np.linalg.norm(f)
    return f * (s.force_cap_n / norm) if norm > s.force_cap_n else f


@settings(max_examples=40, deadline=None)
@given(
    st.integers(0, 2**31 - 1),
    st.floats(0.0, 1.0),
    st.booleans(),
    st.sampled_from(["cutting", "grasping"]),
)
def test_boundary_step_equals_public_functions(seed, ci, adj, task):
    s = _settings(CFG.assist_settings(task), **FAST)
    rng = np.random.default_rng(seed)
    target = (rng.uniform(0.38, 0.52), rng.uniform(-0.2, 0.2), rng.uniform(0.05, 0.2))
    pos = np.asarray(s.workspace.world_to_device(target)) + np.array([0.0, 0.01, 0.0])
    ctl = AssistController(s)
    ctl.reset(tuple(pos))
    ref = ProxyRenderer(start_world_m=s.workspace.device_to_world(pos))
    axis = unit_axis(s.approach_axis_world)
    vel = np.zeros(3)
    for _ in range(60):
        vel = 0.8 * vel + rng.normal(0, 0.05, 3)
        pos = pos + vel * 1e-3 * 4.0
        out = ctl.step(_inp(pos, vel=vel, target=target, ci=ci, mode="boundary", adj=adj))
        sw = s.workspace.device_to_world(pos)
        assert out.boundary_rendered == out.boundary_set  # fast ramps: rendered = set
        p_ref = ref.update(sw, target, out.boundary_rendered, axis, 1e-3)
        np.testing.assert_allclose(out.proxy_world_m, p_ref, rtol=0, atol=1e-12)
        assert is_allowed(out.proxy_world_m, target, out.boundary_rendered, axis)
        f = _boundary_force_reference(s, out.proxy_world_m, sw, vel)
        np.testing.assert_allclose(out.force_device_n, f, rtol=0, atol=1e-12)
        e_dev = s.workspace.displacement_world_to_device(np.subtract(out.proxy_world_m, sw))
        f_pub = boundary_force(
            e_dev,
            vel,
            stiffness_n_per_m=s.boundary_stiffness_n_per_m,
            damping_n_s_per_m=s.boundary_damping_n_s_per_m,
            cap_n=s.force_cap_n,
        )
        np.testing.assert_allclose(out.force_device_n, f_pub, rtol=0, atol=1e-12)
        assert out.penetration_m == pytest.approx(math.dist(out.proxy_world_m, sw), abs=1e-12)
        # the robot gets the command that chases the proxy (bounded speed), always allowed
        np.testing.assert_allclose(
            out.robot_target_world_m, s.workspace.clamp_world(ref.command_world_m), atol=1e-15
        )
        assert is_allowed(ref.command_world_m, target, out.boundary_rendered, axis)


# ---- force limits -------------------------------------------------------------------------


@settings(max_examples=100, deadline=None)
@given(
    st.floats(0.0, 400.0),
    st.floats(0.0, 4.0),
    st.floats(0.1, 3.3),
    st.integers(0, 2**31 - 1),
    st.sampled_from(["guidance", "boundary"]),
)
def test_force_never_exceeds_cap(k, b, cap, seed, mode):
    s = _settings(
        boundary_stiffness_n_per_m=k, boundary_damping_n_s_per_m=b, force_cap_n=cap, **FAST
    )
    rng = np.random.default_rng(seed)
    ctl = AssistController(s)
    target = (0.45, 0.0, 0.15)
    pos = np.asarray(WS.world_to_device(target)) + np.array([0.0, 0.02, 0.0])
    ctl.reset(tuple(pos))
    for _ in range(150):
        # violent motion: straight down through the funnel and far out
        pos = pos + rng.normal(0, 0.004, 3) + np.array([0.0, -0.002, 0.0])
        vel = rng.normal(0, 2.0, 3)
        out = ctl.step(_inp(pos, vel=vel, target=target, ci=rng.uniform(), mode=mode))
        assert np.linalg.norm(out.force_device_n) <= cap + 1e-12


def _run(ctl, schedule, pos, vel=(0.0, 0.0, 0.0)):
    forces = []
    for target, ci, mode in schedule:
        out = ctl.step(_inp(pos, vel=vel, target=target, ci=ci, mode=mode))
        forces.append(out.force_device_n)
    return np.asarray(forces)


def test_force_change_per_tick_is_bounded_on_confidence_and_target_jumps():
    """Stylus held still in contact with the boundary; confidence flips 0 <-> 1 and the
    target jumps: the rendered boundary's rate limits keep each tick's change small, far
    below the last-resort slew limit (force_rate_n_per_s * dt = 0.5 N)."""
    s = CFG.assist_settings("cutting")
    ctl = AssistController(s)
    t1 = (0.45, 0.0, 0.12)
    t2 = (0.45, 0.12, 0.10)
    # stylus 2 cm (world) below t1's plane, outside the funnel: in contact once H rises
    pos = WS.world_to_device((0.45, 0.09, 0.12 + 0.02))
    ctl.reset(pos)
    sched = [(t1, 1.0, "boundary")] * 3000  # H ramps up to 10 cm
    sched += [(t1, 0.0, "boundary")] * 1500 + [(t1, 1.0, "boundary")] * 1500  # ci jumps
    sched += [(t2, 1.0, "boundary")] * 2000 + [(t1, 0.8, "boundary")] * 2000  # target jumps
    sched += [(None, 0.8, "boundary")] * 500 + [(t1, 0.9, "guidance")] * 1000  # lost, mode
    sched += [(t2, 0.9, "guidance")] * 1000 + [(t2, 0.2, "guidance")] * 500
    f = _run(ctl, sched, pos)
    step = np.linalg.norm(np.diff(np.r_[np.zeros((1, 3)), f], axis=0), axis=1)
    assert np.max(np.linalg.norm(f, axis=1)) > 1.0  # the wall really pushed
    assert step.max() <= 0.08, step.max()
    assert step.max() <= s.force_rate_n_per_s * 1e-3 + 1e-12


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2**31 - 1))
def test_force_change_bounded_under_random_jumps(seed):
    rng = np.random.default_rng(seed)
    s = BASE
    ctl = AssistController(s)
    pos = np.asarray(WS.world_to_device((0.45, 0.0, 0.1)))
    ctl.reset(tuple(pos))
    prev = np.zeros(3)
    target, ci, mode = None, 0.0, "boundary"
    for _ in range(800):
        if rng.random() < 0.01:
            target = (
                None
                if rng.random() < 0.2
                else tuple(rng.uniform([0.35, -0.2, 0.02], [0.55, 0.2, 0.2]))
            )
        if rng.random() < 0.01:
            ci = float(rng.uniform())
        if rng.random() < 0.003:
            mode = str(rng.choice(["none", "guidance", "boundary"]))
        pos = pos + rng.normal(0, 2e-4, 3)
        f = np.asarray(ctl.step(_inp(pos, target=target, ci=ci, mode=mode)).force_device_n)
        assert np.linalg.norm(f - prev) <= s.force_rate_n_per_s * 1e-3 + 1e-12
        prev = f


# ---- no target, intent adjustment off, safe state, bad input -----------------------------


def test_no_target_means_no_aid_and_robot_follows_stylus():
    ctl = AssistController(BASE)
    pos = WS.world_to_device((0.45, 0.05, 0.12))
    ctl.reset(pos)
    target = (0.45, 0.0, 0.1)
    for _ in range(2000):  # the plane rose past the stylus: in contact
        out = ctl.step(_inp(pos, target=target, ci=1.0))
    assert np.linalg.norm(out.force_device_n) > 0.5
    forces = []
    for _ in range(1000):
        out = ctl.step(_inp(pos, target=None, ci=1.0))
        forces.append(np.linalg.norm(out.force_device_n))
    assert forces[0] > 0.1  # released smoothly, not dropped in one tick
    assert out.force_device_n == (0.0, 0.0, 0.0)
    assert out.robot_target_world_m == pytest.approx(WS.device_to_world(pos), abs=1e-12)
    assert out.boundary_rendered.height_m == 0.0
    for mode in ("none", "guidance", "boundary"):
        o = AssistController(BASE).step(_inp(pos, target=None, mode=mode))
        assert o.force_device_n == (0.0, 0.0, 0.0)


def test_intent_adjustment_off_uses_initial_boundary_and_full_gain():
    ctl = AssistController(BASE)
    pos = WS.world_to_device((0.40, 0.0, 0.15))
    for _ in range(600):
        out = ctl.step(_inp(pos, target=(0.45, 0.0, 0.1), ci=0.0, mode="guidance", adj=False))
    assert out.boundary_set == BASE.initial_boundary
    assert out.guidance_gain == 1.0
    assert np.linalg.norm(out.force_device_n) > 0.05


def test_new_target_starts_with_height_zero_and_rises_at_rate():
    ctl = AssistController(BASE)
    pos = WS.world_to_device((0.45, 0.0, 0.25))
    out = ctl.step(_inp(pos, target=(0.45, 0.0, 0.1), ci=1.0))
    assert out.boundary_rendered.height_m == pytest.approx(0.05 * 1e-3)
    for _ in range(999):
        out = ctl.step(_inp(pos, target=(0.45, 0.0, 0.1), ci=1.0))
    assert out.boundary_rendered.height_m == pytest.approx(0.05, abs=1e-9)  # 5 cm/s for 1 s
    assert out.boundary_set.height_m == pytest.approx(0.10)
    out = ctl.step(_inp(pos, target=(0.45, 0.2, 0.1), ci=1.0))  # a jump > 3 cm: new target
    assert out.boundary_rendered.height_m == pytest.approx(0.05 * 1e-3)


def test_zero_output_and_bad_inputs():
    ctl = AssistController(BASE)
    z = ctl.zero_output()
    assert z.force_device_n == (0.0, 0.0, 0.0)
    assert z.robot_target_world_m == WS.clamp_world(ctl.proxy_world_m)
    pos = (0.0, 0.0, 0.0)
    bad = [
        dict(pos=(math.nan, 0.0, 0.0)),
        dict(pos=pos, ci=1.5),
        dict(pos=pos, dt=0.0),
        dict(pos=pos, mode="push"),
        dict(pos=pos, target=(0.4, math.inf, 0.1)),
    ]
    for kw in bad:
        p = kw.pop("pos")
        with pytest.raises(ValueError, match="AssistInput"):
            ctl.step(_inp(p, **kw))


def test_settings_validation_and_target_offset():
    with pytest.raises(ValueError, match="threshold"):
        _settings(threshold=1.0)
    with pytest.raises(ValueError, match="d"):
        _settings(d=(0.3, 0.3, 1.5))
    with pytest.raises(ValueError, match="axis"):
        _settings(approach_axis_world=(0.0, 0.0, 0.0))
    grasp = CFG.assist_settings("grasping")
    assert grasp.target_offset_direction == "view_ray"
    # no camera position: down the approach axis (SPEC 4's wording)
    assert assist_target((0.5, 0.0, 0.2), grasp) == pytest.approx((0.5, 0.0, 0.2 - 0.0335))
    # camera straight above: the view ray is the approach axis
    got = assist_target((0.5, 0.0, 0.2), grasp, camera_world_m=(0.5, 0.0, 1.0))
    assert got == pytest.approx((0.5, 0.0, 0.2 - 0.0335), abs=1e-12)
    with pytest.raises(ValueError, match="target_offset_direction"):
        _settings(target_offset_direction="sideways")
    assert assist_target((0.5, 0.0, 0.2), CFG.assist_settings("cutting")) == (0.5, 0.0, 0.2)
    b = BoundaryParams(bottom_radius_m=0.02, height_m=0.08, wall_angle_deg=40.0)
    got = CFG.assist_settings("cutting", bottom_radius_m=0.02, height_m=0.08, wall_angle_deg=40.0)
    assert got.initial_boundary == b


@settings(max_examples=100, deadline=None)
@given(
    st.floats(0.3, 1.5),
    st.floats(-math.pi, math.pi),
    st.floats(math.radians(15.0), math.radians(80.0)),
    st.floats(0.0, 0.8),
)
def test_view_ray_offset_reaches_the_ball_centre_from_an_oblique_camera(dist, az, elev, aim):
    """A ball (radius = the grasping offset) seen from a camera looking down at an angle:
    the gazed point is where a ray from the camera first meets the ball. Moved along the
    view ray by the radius it lands on the centre when the ray goes through the centre;
    along world up it is off by about radius * sqrt(2 - 2 sin(elevation))."""
    s = CFG.assist_settings("grasping")
    rad = s.target_offset_m
    centre = np.array([0.45, 0.05, 0.1])
    cam = centre + dist * np.array(
        [math.cos(elev) * math.cos(az), math.cos(elev) * math.sin(az), math.sin(elev)]
    )
    d = (centre - cam) / np.linalg.norm(centre - cam)
    gazed = cam + (np.linalg.norm(centre - cam) - rad) * d  # near side, on the ray
    got = np.asarray(assist_target(tuple(gazed), s, camera_world_m=tuple(cam)))
    np.testing.assert_allclose(got, centre, atol=1e-12)
    down = np.asarray(assist_target(tuple(gazed), s))
    want_err = rad * math.sqrt(2.0 - 2.0 * math.sin(elev))
    assert np.linalg.norm(down - centre) == pytest.approx(want_err, abs=1e-9)
    # a ray that misses the centre (gaze off-centre on the ball): the view-ray target is
    # still within the ball, at most the aiming offset away from the centre's depth
    perp = np.cross(d, [0.0, 0.0, 1.0])
    perp /= np.linalg.norm(perp)
    q = centre + aim * rad * perp  # a point the gaze ray passes through
    d2 = (q - cam) / np.linalg.norm(q - cam)
    b = float(np.dot(cam - centre, d2))
    t = -b - math.sqrt(b * b - (np.dot(cam - centre, cam - centre) - rad * rad))
    hit = cam + t * d2
    got2 = np.asarray(assist_target(tuple(hit), s, camera_world_m=tuple(cam)))
    assert np.linalg.norm(got2 - centre) <= rad + 1e-12


@pytest.mark.parametrize("rendered", [(0.0, 0.0, 0.0), (math.nan, 0.0, 0.0)])
def test_note_rendered_restarts_the_force_change_limit_from_what_was_rendered(rendered):
    s = _settings(**{**FAST, "force_rate_n_per_s": 20.0})  # 0.02 N per 1 ms tick
    ctl = AssistController(s)
    c = WS.device_center_m
    target = WS.device_to_world((c[0] + 0.05, c[1], c[2]))
    for _ in range(200):
        f = ctl.step(_inp(c, target=target, mode="guidance", adj=False)).force_device_n
    steady_n = math.sqrt(sum(x * x for x in f))
    assert steady_n > 0.1  # five ticks of change and more
    again = ctl.step(_inp(c, target=target, mode="guidance", adj=False)).force_device_n
    assert math.sqrt(sum(x * x for x in again)) == pytest.approx(steady_n, rel=1e-3)
    ctl.note_rendered(rendered)  # the caller rendered zero (non-finite counts as zero)
    first = ctl.step(_inp(c, target=target, mode="guidance", adj=False)).force_device_n
    assert math.sqrt(sum(x * x for x in first)) <= 0.02 + 1e-9


# ---- the device's limits and the stylus friction in the step -----------------------------


def test_step_renders_the_stylus_friction_in_every_mode():
    ctl = AssistController(BASE)
    mu = BASE.force_limits.friction_n
    assert mu > 0.0
    pos = (0.0, 0.0, 0.0)
    still = ctl.step(_inp(pos, mode="none"))
    assert still.force_device_n == (0.0, 0.0, 0.0)
    for _ in range(20):  # the force-change limit lets it build within a tick or two
        moving = ctl.step(_inp(pos, vel=(0.0, 0.0, 0.1), mode="none"))
    np.testing.assert_allclose(moving.force_device_n, (0.0, 0.0, -mu), atol=1e-12)


def test_a_held_wall_force_is_limited_to_the_continuous_rating_and_zero_restarts_it():
    s = _settings(BASE, force_limits=ForceLimitSettings(friction_n=0.0))
    ctl = AssistController(s)
    target = (0.45, 0.0, 0.12)
    above = np.asarray(s.workspace.world_to_device((0.45, 0.0, 0.2)))
    for _ in range(3000):  # boundary up over the target
        ctl.step(_inp(tuple(above), target=target, adj=False))
    deep = tuple(np.asarray(s.workspace.world_to_device((0.45 + 0.09, 0.0, 0.13))))
    avgs, mags = [], []
    for _ in range(6000):  # 6 s pushed into the wall: asks for the peak
        out = ctl.step(_inp(deep, target=target, adj=False))
        avgs.append(out.average_force_n)
        mags.append(float(np.linalg.norm(out.force_device_n)))
    cont = s.force_limits.continuous_force_n
    assert max(mags[:200]) > 2.0  # a short push gets up to the peak
    assert max(avgs) <= cont + 1e-9 and mags[-1] == pytest.approx(cont, abs=0.02)
    ctl.note_rendered((0.0, 0.0, 0.0))  # the safe state rendered zero
    assert ctl.average_force_n == 0.0
