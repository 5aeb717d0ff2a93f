"""The assist controller: one :meth:`AssistController.step` per haptic tick (1 kHz).

It composes the paper's pieces (SPEC 5-7) on plain floats:

1. stylus (device frame) -> world frame and normalized device workspace;
2. confidence ``ci`` -> scaled ``sci`` -> adjusted boundary (or the task's initial one
   with intent adjustment off) and guidance gain (1 with intent adjustment off);
3. the rendered boundary, the rendered target and the guidance gain follow what is set
   at bounded rates; a new target (or the aid switching on) starts with H = 0 and gain 0;
4. mode "guidance": ``f = gain * guidance_force_cap_n * gf`` (device axes);
   mode "boundary": the god-object proxy follows the tool inside the allowed region and
   a spring-damper pulls the stylus toward it (device-frame stiffness and damping);
5. whatever an aid held when it switches off or its target jumps is released smoothly
   (decays over ``release_time_s``), as is a contact that vanishes faster than a hand
   moves (the region sweeping past the tool) -- the *force's* offset is held and
   released, the proxy itself never leaves the allowed region;
6. the device's own limits (:mod:`app.controller.force_limits`): the stylus friction
   is added, the sum capped at the peak (``force_cap_n`` or the device's, the smaller)
   and held to the device's continuous rating on its moving average; its change per
   tick is bounded by ``force_rate_n_per_s * dt`` (a last resort; the steps above keep
   the change per tick far smaller), so neither a target nor a confidence jump kicks
   the hand.

Boundary mode keeps the proxy, and the robot command, in the region allowed by the
*rendered* parameters on every tick (SPEC 6: "always allowed and moves continuously"):

- Engagement rule: the rendered H leaves 0 (a new target, the boundary switching on, the
  confidence asking for H > 0 again) only once what the old boundary held is released and
  both the tool and the robot command are allowed under the boundary it would render
  that tick. Until then H stays 0 (everything allowed, nothing felt), so a region never
  appears around the tool (e.g. a tool below a new target's bottom plane waits until it
  is above it).
- Once engaged the region's surface moves at bounded speed (S, H, theta and the target
  are rate-limited), so a region that tightens onto the proxy puts it on its nearest
  allowed point, at most :func:`~app.controller.boundary.region_step_bound_m` away:
  ``dt * (v_target + max(v_H, v_S + H * w_theta / sin^2 theta))``, about 0.3 mm per tick
  for grasping's defaults (H <= 10 cm, theta >= 60 deg, target 0.1 m/s). The force
  follows from it, so its change per tick is at most the device stiffness times that
  (plus the hand's own motion), and the last-resort slew limit still applies.
- The robot command chases the proxy at most ``proxy_max_speed_m_per_s`` (world) and is
  projected onto the allowed region each tick: allowed, and its step per tick is at most
  the region's step plus ``2 * proxy_max_speed_m_per_s * dt``, also where the proxy jumps
  (a tool pushed under the plane slipping into the funnel). In free motion at hand speeds
  below that the command is the proxy, i.e. the tool.

The robot target is that command in boundary mode (the mapped stylus otherwise, reached
at the same bounded speed after a boundary switches off), clamped to the world workspace
box. No target (or mode "none"): no aid force (ramped out), the
robot follows the stylus. Bad inputs raise ``ValueError``; the caller then renders
:meth:`AssistController.zero_output` (zero force, robot holds).
"""

from __future__ import annotations

import math
from dataclasses import replace

from app.controller.adjust import (
    BoundaryRateLimiter,
    adjust_boundary,
    guidance_gain,
    scaled_confidence,
)
from app.controller.assist_types import (
    MODES,
    ZERO3,
    AssistInput,
    AssistOutput,
    AssistSettings,
    Mode,
    Vec3,
    assist_target,
    safe_output,
)
from app.controller.boundary import BoundaryParams, ProxyRenderer, unit_axis
from app.controller.force_limits import ForceLimiter
from app.controller.guidance import gf_max
from app.controller.region import allowed_rh, cot_deg, to_local

__all__ = [
    "MODES",
    "AssistController",
    "AssistInput",
    "AssistOutput",
    "AssistSettings",
    "Mode",
    "assist_target",
    "safe_output",
]

# A contact offset that shrinks by more than twice the tool's step plus this (world m) in
# one tick was not the hand pulling out: the region moved or the contact vanished.
_JUMP_MARGIN_M = 1e-4


def _bp(s: float, h: float, th: float) -> BoundaryParams:
    """BoundaryParams without re-validation (values come from validated state)."""
    bp = object.__new__(BoundaryParams)
    object.__setattr__(bp, "bottom_radius_m", s)
    object.__setattr__(bp, "height_m", h)
    object.__setattr__(bp, "wall_angle_deg", th)
    return bp


def _finite3(v: Vec3, name: str) -> tuple[float, float, float]:
    x, y, z = v
    if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(z)):
        raise ValueError(f"AssistInput.{name} = {v!r}: must be finite")
    return float(x), float(y), float(z)


class AssistController:
    """The haptic-rate assist step. Holds the proxy, the rate limiters and the
    previous force; everything else comes in per call. Not thread-safe: one loop owns it."""

    def __init__(self, settings: AssistSettings | None = None) -> None:
        self._limiter = BoundaryRateLimiter()
        self._proxy = ProxyRenderer()
        self._forces = ForceLimiter()
        self.update_settings(settings if settings is not None else AssistSettings())
        self.reset(self.settings.workspace.device_center_m)

    # ---- configuration ------------------------------------------------------------

    def update_settings(self, settings: AssistSettings) -> None:
        """Use new settings from the next tick on (call at a tick boundary). Rendered
        state (proxy, boundary, gain, force) carries over and keeps its rate limits."""
        self.settings = settings
        ws = settings.workspace
        self._m = ws._m
        self._minv = ws._minv
        self._rot = tuple(v for row in ws.R_world_device for v in row)
        self._cdev = ws.device_center_m
        self._cw = ws.world_center_m
        he = ws.device_half_extent_m
        self._inv_box = (0.5 / he[0], 0.5 / he[1], 0.5 / he[2])
        self._he = he
        self._wlo = ws.world_min_m
        self._whi = ws.world_max_m
        s = settings.sigma
        self._inv_s2 = (1.0 / (s[0] * s[0]), 1.0 / (s[1] * s[1]), 1.0 / (s[2] * s[2]))
        self._d = tuple(float(v) for v in settings.d)
        self._gfmax = gf_max(settings.sigma, settings.d)
        self._axis = unit_axis(settings.approach_axis_world)
        self._limiter.rates = settings.rates
        self._proxy.max_speed_m_per_s = settings.proxy_max_speed_m_per_s
        fl = settings.force_limits
        peak = min(settings.force_cap_n, fl.peak_force_n)
        self._forces.update_settings(
            replace(fl, peak_force_n=peak, continuous_force_n=min(fl.continuous_force_n, peak))
        )
        ib = settings.initial_boundary
        self._initial_bp = ib
        self._set_cache: tuple[float, bool, BoundaryParams] | None = None

    # ---- state --------------------------------------------------------------------

    def reset(self, stylus_pos_device_m: Vec3 | None = None) -> None:
        """Forget targets and ramps; proxy to the stylus; force history to zero."""
        if stylus_pos_device_m is None:
            stylus_pos_device_m = self.settings.workspace.device_center_m
        self._proxy.reset(self.settings.workspace.device_to_world(stylus_pos_device_m))
        self._limiter.reset()
        self._target: Vec3 | None = None  # rendered target (world m)
        self._boundary_active = False
        self._guidance_active = False
        self._gain_r = 0.0
        self._f_prev = ZERO3
        self._forces.reset()
        self._offset = ZERO3  # proxy - tool (world m), released when the boundary is off
        self._releasing = False
        self._jump_release = False
        self._tool_prev = self._proxy.position_world_m
        self._g_release = ZERO3  # guidance force being released (device N)
        self._fg_prev = ZERO3
        self._rendered_cache: BoundaryParams | None = None

    def note_rendered(self, force_device_n: Vec3) -> None:
        """Tell the controller what the device actually rendered this tick (device N).

        The per-tick force-change limit starts from the previous force; when the caller
        renders something else (zero in its safe state) the next step must ramp from
        that, not from the force this controller last computed. Non-finite -> zero. A
        zero force (the safe state) also restarts the force's moving average at zero."""
        f = tuple(float(v) for v in force_device_n)
        self._f_prev = f if len(f) == 3 and all(math.isfinite(v) for v in f) else ZERO3
        if self._f_prev == ZERO3:
            self._forces.note_zero()

    @property
    def average_force_n(self) -> float:
        """Moving average of the rendered force's magnitude (N, device's window)."""
        return self._forces.average_force_n

    @property
    def proxy_world_m(self) -> Vec3:
        """The proxy (god-object) the force is computed from, world m."""
        return self._proxy.position_world_m

    @property
    def command_world_m(self) -> Vec3:
        """The robot command before the workspace clamp, world m (chases the proxy)."""
        return self._proxy.command_world_m

    def zero_output(self, stylus_pos_device_m: Vec3 | None = None) -> AssistOutput:
        """The safe state: zero force, robot target = the current proxy (hold)."""
        return safe_output(self.settings, self._proxy.position_world_m, stylus_pos_device_m)

    # ---- the tick -----------------------------------------------------------------

    def step(self, inp: AssistInput) -> AssistOutput:
        """One haptic tick; see the module docstring for the composition."""
        st = self.settings
        dt = inp.dt_s
        if not (math.isfinite(dt) and 0.0 < dt <= 1.0):
            raise ValueError(f"AssistInput.dt_s = {dt!r}: must be in (0, 1] s")
        ci = inp.confidence
        if not (math.isfinite(ci) and 0.0 <= ci <= 1.0):
            raise ValueError(f"AssistInput.confidence = {ci!r}: must be in [0, 1]")
        mode = inp.mode
        if mode not in MODES:
            raise ValueError(f"AssistInput.mode = {mode!r}: must be one of {MODES}")
        px, py, pz = _finite3(inp.stylus_pos_device_m, "stylus_pos_device_m")
        vx, vy, vz = _finite3(inp.stylus_vel_device_m_s, "stylus_vel_device_m_s")
        tgt = inp.target_world_m
        if tgt is not None:
            tgt = _finite3(tgt, "target_world_m")

        m = self._m
        cd = self._cdev
        cw = self._cw
        dx, dy, dz = px - cd[0], py - cd[1], pz - cd[2]
        wx = m[0] * dx + m[1] * dy + m[2] * dz + cw[0]
        wy = m[3] * dx + m[4] * dy + m[5] * dz + cw[1]
        wz = m[6] * dx + m[7] * dy + m[8] * dz + cw[2]

        # ---- confidence -> set boundary and gain --------------------------------
        sci = scaled_confidence(ci, st.threshold)
        adjusted = bool(inp.intent_adjusted)
        cache = self._set_cache
        if cache is not None and cache[0] == sci and cache[1] == adjusted:
            bset = cache[2]  # ci changes at gaze rate, not per tick
        else:
            bset = (
                adjust_boundary(self._initial_bp, sci, max_adjust=st.max_adjust, ranges=st.ranges)
                if adjusted
                else self._initial_bp
            )
            self._set_cache = (sci, adjusted, bset)
        gain_set = guidance_gain(sci) if adjusted else 1.0

        # ---- target (rendered, rate-limited) -------------------------------------
        lim = self._limiter
        want_boundary = mode == "boundary" and tgt is not None
        want_guidance = mode == "guidance" and tgt is not None
        # guidance switching off, or its target jumping (switching on ramps the gain)
        g_event = self._guidance_active and not want_guidance
        if tgt is None:
            self._target = None
        else:
            cur = self._target
            if cur is None:
                self._target = tgt
                lim.new_target()
                self._gain_r = 0.0
            else:
                ex, ey, ez = tgt[0] - cur[0], tgt[1] - cur[1], tgt[2] - cur[2]
                dist = math.sqrt(ex * ex + ey * ey + ez * ez)
                if dist > st.new_target_distance_m:
                    self._target = tgt
                    lim.new_target()
                    self._gain_r = 0.0
                    g_event = g_event or self._guidance_active
                elif dist > 0.0:
                    step = st.target_rate_m_per_s * dt
                    if dist <= step:
                        self._target = tgt
                    else:
                        k = step / dist
                        self._target = (cur[0] + k * ex, cur[1] + k * ey, cur[2] + k * ez)
        if want_boundary and not self._boundary_active:
            lim.new_target()  # the boundary switches on: H rises from 0
        if lim.height_m == 0.0 and self._offset != ZERO3:
            # A new target or a boundary switching on: first release what the old
            # boundary held (see below), then let the new one take the proxy.
            self._releasing = True
        if want_guidance and not self._guidance_active:
            self._gain_r = 0.0
        self._boundary_active = want_boundary
        self._guidance_active = want_guidance

        # ---- rendered boundary ------------------------------------------------------
        tr0 = self._target
        if want_boundary:
            h_before = lim.height_m
            lim.step_raw(bset.bottom_radius_m, bset.height_m, bset.wall_angle_deg, dt)
            if h_before == 0.0 and lim.height_m > 0.0:
                # Engagement rule: H leaves 0 only once what the old boundary held is
                # released and the tool (= the proxy, with H = 0) is allowed under the
                # boundary it would render now, so a region never appears around the tool.
                engage = not self._releasing and self._offset == ZERO3 and tr0 is not None
                if engage:
                    ax, ay, az = self._axis
                    bs, bh, bc = lim.bottom_radius_m, lim.height_m, cot_deg(lim.wall_angle_deg)
                    prox = self._proxy
                    # the tool, and the robot command (which may lag it a little)
                    for qx, qy, qz in ((wx, wy, wz), (prox.cx, prox.cy, prox.cz)):
                        qh, qr, _, _, _ = to_local(qx, qy, qz, tr0[0], tr0[1], tr0[2], ax, ay, az)
                        if not allowed_rh(qr, qh, bs, bh, bc):
                            engage = False
                            break
                if not engage:
                    lim.height_m = 0.0
        else:
            lim.step_raw(bset.bottom_radius_m, 0.0, bset.wall_angle_deg, dt)
            lim.height_m = 0.0
        rs, rh, rth = lim.bottom_radius_m, lim.height_m, lim.wall_angle_deg
        rc = self._rendered_cache
        if rc is None or (rc.bottom_radius_m, rc.height_m, rc.wall_angle_deg) != (rs, rh, rth):
            rc = _bp(rs, rh, rth)
            self._rendered_cache = rc

        # ---- guidance ---------------------------------------------------------------
        gstep = st.guidance_gain_rate_per_s * dt
        goal_gain = gain_set if want_guidance else 0.0
        g = self._gain_r
        if goal_gain - g > gstep:
            g += gstep
        elif g - goal_gain > gstep:
            g -= gstep
        else:
            g = goal_gain
        self._gain_r = g
        fgx = fgy = fgz = 0.0
        tr = self._target
        if want_guidance and tr is not None and self._gfmax > 0.0:
            mi = self._minv
            ib2 = self._inv_box
            he = self._he
            ex, ey, ez = tr[0] - cw[0], tr[1] - cw[1], tr[2] - cw[2]
            # target: world -> device -> normalized; stylus: device -> normalized
            gx = ((mi[0] * ex + mi[1] * ey + mi[2] * ez) + he[0]) * ib2[0]
            gy = ((mi[3] * ex + mi[4] * ey + mi[5] * ez) + he[1]) * ib2[1]
            gz = ((mi[6] * ex + mi[7] * ey + mi[8] * ez) + he[2]) * ib2[2]
            jx = (dx + he[0]) * ib2[0]
            jy = (dy + he[1]) * ib2[1]
            jz = (dz + he[2]) * ib2[2]
            qx, qy, qz = jx - gx, jy - gy, jz - gz
            s2 = self._inv_s2
            w = math.exp(-0.5 * (qx * qx * s2[0] + qy * qy * s2[1] + qz * qz * s2[2]))
            d = self._d
            # c - p_j = W d (p_g - p_j); scaled to force
            k = g * st.guidance_force_cap_n * w / self._gfmax
            fgx = -k * d[0] * qx
            fgy = -k * d[1] * qy
            fgz = -k * d[2] * qz

        # The field jumps when the target jumps or guidance switches on or off: the
        # difference to last tick's force is released smoothly (decays over
        # ~release_time_s) so the hand feels no step.
        rlx, rly, rlz = self._g_release
        if g_event:
            p0 = self._fg_prev
            rlx, rly, rlz = p0[0] - fgx, p0[1] - fgy, p0[2] - fgz
        if rlx != 0.0 or rly != 0.0 or rlz != 0.0:
            fgx, fgy, fgz = fgx + rlx, fgy + rly, fgz + rlz
            k = 1.0 - dt / st.release_time_s
            if k <= 0.0 or (rlx * rlx + rly * rly + rlz * rlz) * k * k < 1e-12:
                k = 0.0
            self._g_release = (k * rlx, k * rly, k * rlz)
        self._fg_prev = (fgx, fgy, fgz)

        # ---- boundary ---------------------------------------------------------------
        fbx = fby = fbz = 0.0
        prox = self._proxy
        if want_boundary and tr is not None and rh > 0.0 and not self._releasing:
            ax, ay, az = self._axis
            ox, oy, oz = prox.update_raw(
                wx, wy, wz, tr[0], tr[1], tr[2], rs, rh, cot_deg(rth), ax, ay, az, dt
            )
            ex, ey, ez = ox - wx, oy - wy, oz - wz
            n2 = ex * ex + ey * ey + ez * ez
            qx, qy, qz = self._offset
            q2 = qx * qx + qy * qy + qz * qz
            tp = self._tool_prev
            moved = math.sqrt((wx - tp[0]) ** 2 + (wy - tp[1]) ** 2 + (wz - tp[2]) ** 2)
            # Projection onto a convex piece is 1-Lipschitz: hand motion alone changes the
            # offset by at most twice the tool's own step.
            if self._jump_release or (
                q2 > n2 and math.sqrt(q2) - math.sqrt(n2) > 2.0 * moved + _JUMP_MARGIN_M
            ):
                # The contact vanished faster than any hand moves (the region swept past
                # the tool, or the tool slipped out of the wedge at the rim): release the
                # held offset smoothly instead of dropping the force in one tick.
                k = 1.0 - dt / st.release_time_s
                k = k if k > 0.0 else 0.0
                d2 = q2 * k * k
                if n2 >= d2 or d2 < 1e-12:
                    self._jump_release = False
                else:
                    # the force's offset is held and released; the proxy (and the robot
                    # command chasing it) stays where the region allows it
                    self._jump_release = True
                    ex, ey, ez = k * qx, k * qy, k * qz
            self._offset = (ex, ey, ez)
        else:
            # Boundary off: a proxy that was held away from the tool (the boundary just
            # vanished: a new target, a mode switch) is released smoothly, not at once, so
            # the force decays over ~release_time_s instead of dropping in one tick. In
            # free motion the offset is zero and the proxy is the tool.
            ex, ey, ez = self._offset
            if ex != 0.0 or ey != 0.0 or ez != 0.0:
                k = 1.0 - dt / st.release_time_s
                # below 1 um (world) the rest is released at once (~1e-4 N)
                if k <= 0.0 or (ex * ex + ey * ey + ez * ez) * k * k < 1e-12:
                    k = 0.0
                ex, ey, ez = k * ex, k * ey, k * ez
                self._offset = (ex, ey, ez)
            else:
                self._releasing = False
            ox, oy, oz = wx + ex, wy + ey, wz + ez
            prox.follow_free(ox, oy, oz, dt)  # rendered H is 0 here: everything allowed
        # (ex, ey, ez): the force's offset, proxy - tool unless a release holds it
        pen = math.sqrt((ox - wx) ** 2 + (oy - wy) ** 2 + (oz - wz) ** 2)
        if ex != 0.0 or ey != 0.0 or ez != 0.0:
            mi = self._minv
            # penetration in the device frame, spring-damper along it
            ux = mi[0] * ex + mi[1] * ey + mi[2] * ez
            uy = mi[3] * ex + mi[4] * ey + mi[5] * ez
            uz = mi[6] * ex + mi[7] * ey + mi[8] * ez
            pd = math.sqrt(ux * ux + uy * uy + uz * uz)
            ux, uy, uz = ux / pd, uy / pd, uz / pd
            mag = st.boundary_stiffness_n_per_m * pd - st.boundary_damping_n_s_per_m * (
                vx * ux + vy * uy + vz * uz
            )
            if mag > 0.0:  # a fixture pushes, never pulls the tool into the wall
                fbx, fby, fbz = mag * ux, mag * uy, mag * uz

        # ---- total: friction, device caps, then bounded change per tick --------------
        flim = self._forces
        fx, fy, fz = flim.limit(fgx + fbx, fgy + fby, fgz + fbz, vx, vy, vz)
        p0 = self._f_prev
        ex, ey, ez = fx - p0[0], fy - p0[1], fz - p0[2]
        dmax = st.force_rate_n_per_s * dt
        dn2 = ex * ex + ey * ey + ez * ez
        if dn2 > dmax * dmax:
            k = dmax / math.sqrt(dn2)
            fx, fy, fz = p0[0] + k * ex, p0[1] + k * ey, p0[2] + k * ez
        force = flim.render(fx, fy, fz)
        self._f_prev = force
        self._tool_prev = (wx, wy, wz)

        # ---- robot target -----------------------------------------------------------
        lo = self._wlo
        hi = self._whi
        cx, cy, cz = prox.cx, prox.cy, prox.cz
        rx = lo[0] if cx < lo[0] else hi[0] if cx > hi[0] else cx
        ry = lo[1] if cy < lo[1] else hi[1] if cy > hi[1] else cy
        rz = lo[2] if cz < lo[2] else hi[2] if cz > hi[2] else cz

        r = self._rot
        return AssistOutput(
            force,
            (rx, ry, rz),
            (wx, wy, wz),
            (ox, oy, oz),
            (
                r[0] * fgx + r[1] * fgy + r[2] * fgz,
                r[3] * fgx + r[4] * fgy + r[5] * fgz,
                r[6] * fgx + r[7] * fgy + r[8] * fgz,
            ),
            (
                r[0] * fbx + r[1] * fby + r[2] * fbz,
                r[3] * fbx + r[4] * fby + r[5] * fbz,
                r[6] * fbx + r[7] * fby + r[8] * fbz,
            ),
            bset,
            rc,
            sci,
            g,
            pen,
            tr,
            flim.average_force_n,
        )
