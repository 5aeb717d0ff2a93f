"""Safety boundary (forbidden-region virtual fixture), SPEC section 6.

The boundary is axisymmetric about an approach axis ``a`` (a unit vector, world frame)
through the assist target ``t``. For a point ``p`` (world frame, metres) let
``h = (p - t) . a`` be its height above the target along the axis and ``r`` its distance
from the axis. With ``S = bottom_radius_m``, ``H = height_m``, ``theta = wall_angle_deg``:

- ``H == 0``: the boundary is off, everything is allowed;
- allowed if ``h >= H`` (on or above the upper plane), or if ``0 <= h < H`` and
  ``r <= S + h / tan(theta)`` (inside the funnel: flat bottom of radius S at the target,
  wall rising at angle theta from the bottom plane);
- everything else is forbidden.

The allowed region is the union of two convex pieces: the half-space ``h >= H`` and the
frustum ``K = {0 <= h <= H, r <= S + h cot(theta)}``. :class:`ProxyRenderer` uses this:
the proxy (god-object) only ever moves inside one convex piece at a time, so its path is
always allowed; and while the tool is in the forbidden region the proxy keeps to the piece
it touched ("sticky contact"), so it cannot pop through the thin wedge of forbidden
material at the rim -- neither from the wall onto the plane nor from under the plane's
edge down into the funnel.

The hot path is plain floats (a numpy call on a 3-vector costs about 1 us); the public
functions accept any 3-sequence.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

Vec3 = tuple[float, float, float]

# Projection targets lie this far inside the allowed region, so that floating-point
# round-off never leaves a resting proxy a hair inside the forbidden region.
_INSET_M = 1e-9


@dataclass(frozen=True, slots=True, kw_only=True)
class BoundaryParams:
    """Boundary shape in SI units: bottom radius S (m), height H (m), wall angle theta
    (deg, from the bottom plane). A larger H, a larger theta and a smaller S are tighter.

    Physically valid shapes only (S >= 0, H >= 0, 0 < theta <= 90); the paper's working
    ranges (S 1-7 cm, H 0-15 cm, theta 5-85 deg) are enforced by the adjustment and the
    config, not here.
    """

    bottom_radius_m: float
    height_m: float
    wall_angle_deg: float

    def __post_init__(self) -> None:
        for name in ("bottom_radius_m", "height_m", "wall_angle_deg"):
            value = getattr(self, name)
            if not isinstance(value, int | float) or not math.isfinite(value):
                raise ValueError(f"BoundaryParams.{name} = {value!r}: must be a finite number")
        if self.bottom_radius_m < 0.0:
            raise ValueError(
                f"BoundaryParams.bottom_radius_m = {self.bottom_radius_m!r}: must be >= 0"
            )
        if self.height_m < 0.0:
            raise ValueError(f"BoundaryParams.height_m = {self.height_m!r}: must be >= 0")
        if not 0.0 < self.wall_angle_deg <= 90.0:
            raise ValueError(
                f"BoundaryParams.wall_angle_deg = {self.wall_angle_deg!r}: "
                "must be in (0, 90] degrees"
            )

    @property
    def rim_radius_m(self) -> float:
        """Radius of the funnel's opening at the upper plane (m)."""
        return self.bottom_radius_m + self.height_m * _cot_deg(self.wall_angle_deg)

    def as_tuple(self) -> tuple[float, float, float]:
        """(bottom_radius_m, height_m, wall_angle_deg)."""
        return (self.bottom_radius_m, self.height_m, self.wall_angle_deg)


def _cot_deg(theta_deg: float) -> float:
    return math.cos(math.radians(theta_deg)) / math.sin(math.radians(theta_deg))


def unit_axis(axis: Sequence[float]) -> Vec3:
    """Normalise an approach axis; a zero or non-finite axis is refused."""
    ax, ay, az = (float(axis[0]), float(axis[1]), float(axis[2]))
    n = math.sqrt(ax * ax + ay * ay + az * az)
    if not math.isfinite(n) or n < 1e-12:
        raise ValueError(f"approach axis {tuple(axis)!r}: must be a finite non-zero 3-vector")
    return (ax / n, ay / n, az / n)


# ---- scalar geometry in the (r, h) half-plane -----------------------------------------


def _allowed_rh(r: float, h: float, s: float, hh: float, c: float) -> bool:
    if hh <= 0.0 or h >= hh:
        return True
    return h >= 0.0 and r <= s + h * c


def _closest_on_segment(
    r: float, h: float, r0: float, h0: float, r1: float, h1: float
) -> tuple[float, float, float]:
    """Closest point on segment (r0,h0)-(r1,h1) to (r,h); returns (r', h', dist^2)."""
    dr = r1 - r0
    dh = h1 - h0
    ll = dr * dr + dh * dh
    u = 0.0 if ll <= 0.0 else ((r - r0) * dr + (h - h0) * dh) / ll
    if u < 0.0:
        u = 0.0
    elif u > 1.0:
        u = 1.0
    pr = r0 + u * dr
    ph = h0 + u * dh
    er = r - pr
    eh = h - ph
    return pr, ph, er * er + eh * eh


def _project_frustum_rh(
    r: float, h: float, s: float, hh: float, c: float
) -> tuple[float, float, float]:
    """Closest point of the closed trapezoid K (r >= 0) to (r, h), nudged _INSET_M inside
    the funnel's wall and bottom (not the open top); returns (r', h', dist^2)."""
    if 0.0 <= h <= hh and r <= s + h * c:
        return r, h, 0.0
    rim = s + hh * c
    best = _closest_on_segment(r, h, 0.0, 0.0, s, 0.0)  # bottom
    cand = _closest_on_segment(r, h, s, 0.0, rim, hh)  # wall
    if cand[2] < best[2]:
        best = cand
    cand = _closest_on_segment(r, h, rim, hh, 0.0, hh)  # top (open to the half-space)
    if cand[2] < best[2]:
        best = cand
    pr, ph, d2 = best
    # Move the point slightly inside along the inward directions of bottom and wall.
    if ph < _INSET_M:
        ph = _INSET_M if hh > _INSET_M else ph
    wall_r = s + ph * c
    if pr > wall_r - _INSET_M:
        pr = max(0.0, wall_r - _INSET_M)
    return pr, ph, d2


def _closest_allowed_rh(
    r: float, h: float, s: float, hh: float, c: float
) -> tuple[float, float, float]:
    """Closest allowed (r', h') to (r, h) and the squared distance (0 if allowed)."""
    if _allowed_rh(r, h, s, hh, c):
        return r, h, 0.0
    pr, ph, d2 = _project_frustum_rh(r, h, s, hh, c)
    dp = hh - h  # distance straight up to the plane
    if dp * dp <= d2:
        return r, hh + _INSET_M, dp * dp
    return pr, ph, d2


def _local(
    px: float,
    py: float,
    pz: float,
    tx: float,
    ty: float,
    tz: float,
    ax: float,
    ay: float,
    az: float,
) -> tuple[float, float, float, float, float]:
    """(h, r, qx, qy, qz): height along the axis, distance from it, radial vector."""
    vx = px - tx
    vy = py - ty
    vz = pz - tz
    h = vx * ax + vy * ay + vz * az
    qx = vx - h * ax
    qy = vy - h * ay
    qz = vz - h * az
    return h, math.sqrt(qx * qx + qy * qy + qz * qz), qx, qy, qz


def _from_local(
    h: float,
    r_new: float,
    r_old: float,
    qx: float,
    qy: float,
    qz: float,
    tx: float,
    ty: float,
    tz: float,
    ax: float,
    ay: float,
    az: float,
) -> Vec3:
    if r_old > 0.0:
        k = r_new / r_old
        return (tx + h * ax + k * qx, ty + h * ay + k * qy, tz + h * az + k * qz)
    # On the axis: r_new is 0 in every case that reaches here (projections keep r = 0).
    return (tx + h * ax, ty + h * ay, tz + h * az)


# ---- public functions -----------------------------------------------------------------


def is_allowed(
    point: Sequence[float],
    target: Sequence[float],
    params: BoundaryParams,
    axis: Sequence[float] = (0.0, 0.0, 1.0),
) -> bool:
    """Whether ``point`` (world, m) is allowed by the boundary at ``target`` (world, m)
    with approach ``axis`` (world, need not be unit length). Exactly SPEC section 6."""
    ax, ay, az = unit_axis(axis)
    h, r, _, _, _ = _local(
        float(point[0]),
        float(point[1]),
        float(point[2]),
        float(target[0]),
        float(target[1]),
        float(target[2]),
        ax,
        ay,
        az,
    )
    return _allowed_rh(
        r, h, params.bottom_radius_m, params.height_m, _cot_deg(params.wall_angle_deg)
    )


def closest_allowed_point(
    point: Sequence[float],
    target: Sequence[float],
    params: BoundaryParams,
    axis: Sequence[float] = (0.0, 0.0, 1.0),
) -> Vec3:
    """The allowed point nearest to ``point`` (world, m); ``point`` itself if allowed.

    Forbidden points go either straight up the axis to the upper plane or onto the
    funnel (bottom, wall), whichever is nearer; the result lies 1 nm inside the allowed
    region so that it tests allowed despite round-off.
    """
    ax, ay, az = unit_axis(axis)
    tx, ty, tz = float(target[0]), float(target[1]), float(target[2])
    px, py, pz = float(point[0]), float(point[1]), float(point[2])
    h, r, qx, qy, qz = _local(px, py, pz, tx, ty, tz, ax, ay, az)
    s, hh, c = params.bottom_radius_m, params.height_m, _cot_deg(params.wall_angle_deg)
    if _allowed_rh(r, h, s, hh, c):
        return (px, py, pz)
    r2, h2, _ = _closest_allowed_rh(r, h, s, hh, c)
    return _from_local(h2, r2, r, qx, qy, qz, tx, ty, tz, ax, ay, az)


def penetration_depth(
    point: Sequence[float],
    target: Sequence[float],
    params: BoundaryParams,
    axis: Sequence[float] = (0.0, 0.0, 1.0),
) -> float:
    """Distance (m) from ``point`` to the allowed region; 0 when allowed."""
    q = closest_allowed_point(point, target, params, axis)
    return math.dist(q, (float(point[0]), float(point[1]), float(point[2])))


def boundary_force(
    penetration_m: Sequence[float],
    velocity_m_s: Sequence[float],
    *,
    stiffness_n_per_m: float,
    damping_n_s_per_m: float,
    cap_n: float,
) -> Vec3:
    """Spring-damper force of the fixture, in one frame (the assist uses the device frame).

    ``penetration_m`` is proxy minus tool; the force acts along it: ``k |e| - b (v . n)``
    with ``n = e / |e|`` and ``v`` the tool's velocity, never negative (a fixture pushes,
    it never pulls the tool in), and capped at ``cap_n`` in magnitude.
    """
    ex, ey, ez = (float(penetration_m[0]), float(penetration_m[1]), float(penetration_m[2]))
    pd = math.sqrt(ex * ex + ey * ey + ez * ez)
    if pd == 0.0:
        return (0.0, 0.0, 0.0)
    ux, uy, uz = ex / pd, ey / pd, ez / pd
    vn = float(velocity_m_s[0]) * ux + float(velocity_m_s[1]) * uy + float(velocity_m_s[2]) * uz
    mag = stiffness_n_per_m * pd - damping_n_s_per_m * vn
    if mag <= 0.0:
        return (0.0, 0.0, 0.0)
    mag = min(mag, cap_n)
    return (mag * ux, mag * uy, mag * uz)


def region_step_bound_m(
    old: BoundaryParams, new: BoundaryParams, *, target_moved_m: float = 0.0
) -> float:
    """How far (m) any point allowed under ``old`` can be from the region allowed under
    ``new`` (same approach axis; the target moved by ``target_moved_m``): the largest
    step the proxy needs to stay allowed when the rendered boundary changes.

    A point on or above the old plane is at most ``max(0, H1 - H0)`` below the new one; a
    point in the old funnel at height ``h <= H0`` is at most ``max(0, S0 - S1) +
    H0 * max(0, cot(theta0) - cot(theta1))`` outside the new wall, radially; a moving
    target adds its displacement. With the rendered parameters rate-limited (S, H at
    ``v`` m/s, theta at ``w`` rad/s) that is ``dt * (v_target + max(v, v + H w /
    sin^2(theta_min)))`` per tick (``|d cot(theta)| <= d theta / sin^2 theta``). A boundary
    that appears (``H0 == 0 < H1``) has no bound (``inf``): the assist controller only
    lets H rise from 0 once the tool is allowed under it.
    """
    if new.height_m <= 0.0:
        return 0.0
    if old.height_m <= 0.0:
        return math.inf
    dh = max(0.0, new.height_m - old.height_m)
    dc = max(0.0, _cot_deg(old.wall_angle_deg) - _cot_deg(new.wall_angle_deg))
    dr = max(0.0, old.bottom_radius_m - new.bottom_radius_m) + old.height_m * dc
    return float(target_moved_m) + max(dh, dr) + 2.0 * _INSET_M


# ---- the proxy (god-object) -----------------------------------------------------------

_FREE = 0  # not in contact
_PLANE = 1  # the half-space h >= H
_FUNNEL = 2  # the frustum K


def _piece_of(r: float, h: float, s: float, hh: float, c: float) -> int:
    """The convex allowed piece a (nearly) allowed point lies in; the funnel wins ties."""
    eps = 1e-9
    if -eps <= h <= hh + eps and r <= s + max(h, 0.0) * c + eps:
        return _FUNNEL
    return _PLANE


def _project_piece(
    piece: int, r: float, h: float, s: float, hh: float, c: float
) -> tuple[float, float]:
    """Closest point (r', h') of one convex piece to (r, h), slightly inside it."""
    if piece == _PLANE:
        return r, (hh + _INSET_M if h < hh + _INSET_M else h)
    pr, ph, _ = _project_frustum_rh(r, h, s, hh, c)
    return pr, ph


def _roots_unit(a: float, b: float, c: float, out: list[float]) -> None:
    """Append the real roots of a s^2 + b s + c in (0, 1)."""
    if abs(a) < 1e-18:
        if abs(b) > 1e-18:
            s = -c / b
            if 0.0 < s < 1.0:
                out.append(s)
        return
    disc = b * b - 4.0 * a * c
    if disc < 0.0:
        return
    sq = math.sqrt(disc)
    # Numerically stable pair of roots.
    q = -0.5 * (b + math.copysign(sq, b))
    for s in (q / a, (c / q) if q != 0.0 else -b / (2.0 * a)):
        if 0.0 < s < 1.0:
            out.append(s)


class ProxyRenderer:
    """God-object proxy for the safety boundary, world frame, plain floats.

    The proxy is constrained to the allowed region and follows the tool: each tick it
    moves along the straight segment toward the tool until it would enter the forbidden
    region, then it slides within the convex piece it is in (half-space above the plane
    or funnel frustum) to the point of that piece nearest the tool, and repeats a few
    times (so it can slide over the rim from the wall onto the plane). Every move lies
    inside one convex allowed piece, so the proxy's path never crosses forbidden space:
    a tool pushed through a wall, the rim, the plane edge or the bottom drags the proxy
    along the surface, never through to the other side.

    If the allowed region itself moves under the proxy (the rendered boundary changes, the
    rendered target moves), the proxy is first put on the nearest allowed point of the new
    region -- at most :func:`region_step_bound_m` away, since the region's surface moves
    at bounded speed -- and then walks toward the tool as usual. So the proxy is allowed
    under the parameters of every tick, never only "on its way back".

    The robot command (:attr:`command_world_m`) chases this proxy at most
    ``max_speed_m_per_s`` fast and is projected onto the allowed region every tick: it is
    allowed too, and its step per tick is at most ``region step + 2 * max_speed * dt``
    (the step toward the proxy, then a projection no longer than that step plus the
    region's own move), even where the proxy itself jumps (a tool that was pushed under
    the plane slipping into the funnel takes the proxy from the plane down to the tool in
    one tick). The force is computed from the proxy (no lag in free motion).
    """

    __slots__ = ("x", "y", "z", "cx", "cy", "cz", "max_speed_m_per_s", "max_iterations",
                 "_piece")  # fmt: skip

    def __init__(
        self,
        *,
        start_world_m: Sequence[float] = (0.0, 0.0, 0.0),
        max_speed_m_per_s: float = 1.0,
        max_iterations: int = 4,
    ) -> None:
        if not (math.isfinite(max_speed_m_per_s) and max_speed_m_per_s > 0.0):
            raise ValueError(f"max_speed_m_per_s = {max_speed_m_per_s!r}: must be > 0")
        self.x, self.y, self.z = (float(start_world_m[0]), float(start_world_m[1]),
                                  float(start_world_m[2]))  # fmt: skip
        self.cx, self.cy, self.cz = self.x, self.y, self.z
        self.max_speed_m_per_s = float(max_speed_m_per_s)
        self.max_iterations = int(max_iterations)
        self._piece = _FREE

    @property
    def position_world_m(self) -> Vec3:
        """The proxy (god-object), world m: what the force is computed from."""
        return (self.x, self.y, self.z)

    @property
    def command_world_m(self) -> Vec3:
        """The robot command, world m: chases the proxy at bounded speed, always allowed."""
        return (self.cx, self.cy, self.cz)

    def follow_free(self, x: float, y: float, z: float, dt_s: float) -> None:
        """Boundary off (everything allowed): the proxy is put at (x, y, z) (world m) and
        the command chases it at ``max_speed_m_per_s``."""
        self.x, self.y, self.z = x, y, z
        self._piece = _FREE
        self._chase(False, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, dt_s)

    def _chase(
        self,
        on: bool,
        tx: float,
        ty: float,
        tz: float,
        s: float,
        hh: float,
        c: float,
        ax: float,
        ay: float,
        az: float,
        dt_s: float,
    ) -> None:
        """Move the command toward the proxy by at most max_speed * dt; with the region
        ``on``, keep it allowed (nearest allowed point before and after the move)."""
        cx, cy, cz = self.cx, self.cy, self.cz
        if on:
            h, r, qx, qy, qz = _local(cx, cy, cz, tx, ty, tz, ax, ay, az)
            if not _allowed_rh(r, h, s, hh, c):
                r2, h2, _ = _closest_allowed_rh(r, h, s, hh, c)
                cx, cy, cz = _from_local(h2, r2, r, qx, qy, qz, tx, ty, tz, ax, ay, az)
        ex, ey, ez = self.x - cx, self.y - cy, self.z - cz
        d2 = ex * ex + ey * ey + ez * ez
        step = self.max_speed_m_per_s * dt_s
        if d2 <= step * step:
            cx, cy, cz = self.x, self.y, self.z  # the proxy is allowed: nothing to check
        else:
            k = step / math.sqrt(d2)
            cx, cy, cz = cx + k * ex, cy + k * ey, cz + k * ez
            if on:
                h, r, qx, qy, qz = _local(cx, cy, cz, tx, ty, tz, ax, ay, az)
                if not _allowed_rh(r, h, s, hh, c):
                    r2, h2, _ = _closest_allowed_rh(r, h, s, hh, c)
                    cx, cy, cz = _from_local(h2, r2, r, qx, qy, qz, tx, ty, tz, ax, ay, az)
        self.cx, self.cy, self.cz = cx, cy, cz

    def reset(self, position_world_m: Sequence[float]) -> None:
        """Put the proxy at ``position_world_m`` (the caller makes sure it is allowed, e.g.
        with :func:`closest_allowed_point`)."""
        self.x, self.y, self.z = (float(position_world_m[0]), float(position_world_m[1]),
                                  float(position_world_m[2]))  # fmt: skip
        self.cx, self.cy, self.cz = self.x, self.y, self.z
        self._piece = _FREE

    def update(
        self,
        tool_world_m: Sequence[float],
        target_world_m: Sequence[float] | None,
        params: BoundaryParams | None,
        axis_unit: Vec3 = (0.0, 0.0, 1.0),
        dt_s: float = 0.001,
    ) -> Vec3:
        """Advance one tick toward the tool; returns the new proxy position (world, m).

        ``axis_unit`` must already be unit length (see :func:`unit_axis`). With no
        target or no params, or ``height_m == 0``, the boundary is off and the proxy is
        the tool.
        """
        xx, xy, xz = float(tool_world_m[0]), float(tool_world_m[1]), float(tool_world_m[2])
        if target_world_m is None or params is None or params.height_m <= 0.0:
            self.follow_free(xx, xy, xz, dt_s)
            return (xx, xy, xz)
        return self.update_raw(
            xx,
            xy,
            xz,
            float(target_world_m[0]),
            float(target_world_m[1]),
            float(target_world_m[2]),
            params.bottom_radius_m,
            params.height_m,
            _cot_deg(params.wall_angle_deg),
            axis_unit[0],
            axis_unit[1],
            axis_unit[2],
            dt_s,
        )

    def update_raw(
        self,
        xx: float,
        xy: float,
        xz: float,
        tx: float,
        ty: float,
        tz: float,
        s: float,
        hh: float,
        c: float,
        ax: float,
        ay: float,
        az: float,
        dt_s: float,
    ) -> Vec3:
        """:meth:`update` on plain floats (``c`` = cot(theta)); the haptic hot path."""
        if hh <= 0.0:
            self.follow_free(xx, xy, xz, dt_s)
            return (xx, xy, xz)
        # Tool local coordinates (fixed for this tick).
        xh, xr, xqx, xqy, xqz = _local(xx, xy, xz, tx, ty, tz, ax, ay, az)
        tool_allowed = _allowed_rh(xr, xh, s, hh, c)
        piece = self._piece
        if not tool_allowed and piece != _FREE:
            # Sticky contact: while the tool is inside the forbidden region the proxy stays
            # in the convex piece it touched, so it cannot go round the rim (or over the
            # plane's edge into the funnel) to the far side of the forbidden material. The
            # piece's nearest point moves only as fast as the tool and the (rate-limited)
            # boundary do, also when the boundary changes under the proxy.
            gr, gh = _project_piece(piece, xr, xh, s, hh, c)
            px, py, pz = _from_local(gh, gr, xr, xqx, xqy, xqz, tx, ty, tz, ax, ay, az)
        else:
            px, py, pz = self.x, self.y, self.z
            h, r, qx, qy, qz = _local(px, py, pz, tx, ty, tz, ax, ay, az)
            if not _allowed_rh(r, h, s, hh, c):
                # The region moved under a free proxy (it tightened, a new boundary rose,
                # the target moved): put the proxy on the nearest allowed point. The old
                # proxy was allowed under last tick's region, whose surface moved by at
                # most region_step_bound_m, so this moves the proxy no further than that;
                # then walk on toward the tool from there, as usual.
                r2, h2, _ = _closest_allowed_rh(r, h, s, hh, c)
                px, py, pz = _from_local(h2, r2, r, qx, qy, qz, tx, ty, tz, ax, ay, az)
                h, r, qx, qy, qz = _local(px, py, pz, tx, ty, tz, ax, ay, az)
            piece = _FREE
            for _ in range(self.max_iterations):
                s_hit, s_mid = self._first_entry(
                    h, qx, qy, qz, xh, xqx, xqy, xqz, s, hh, c, tool_allowed
                )
                if s_hit < 0.0:  # the whole segment is allowed
                    px, py, pz = xx, xy, xz
                    piece = _FREE
                    break
                # The piece the proxy was travelling in just before it hit the surface.
                if s_mid >= 0.0:
                    mh = h + s_mid * (xh - h)
                    mx = qx + s_mid * (xqx - qx)
                    my = qy + s_mid * (xqy - qy)
                    mz = qz + s_mid * (xqz - qz)
                    piece = _piece_of(math.sqrt(mx * mx + my * my + mz * mz), mh, s, hh, c)
                else:
                    piece = _piece_of(r, h, s, hh, c)
                gr, gh = _project_piece(piece, xr, xh, s, hh, c)
                px, py, pz = _from_local(gh, gr, xr, xqx, xqy, xqz, tx, ty, tz, ax, ay, az)
                h, r, qx, qy, qz = _local(px, py, pz, tx, ty, tz, ax, ay, az)
                if not tool_allowed:
                    break  # in contact: the proxy rests on the piece, nearest the tool
                # The tool is allowed but the straight way was blocked: walk on from here.
        h, r, qx, qy, qz = _local(px, py, pz, tx, ty, tz, ax, ay, az)
        if not _allowed_rh(r, h, s, hh, c):  # round-off safety net
            r2, h2, _ = _closest_allowed_rh(r, h, s, hh, c)
            px, py, pz = _from_local(h2, r2, r, qx, qy, qz, tx, ty, tz, ax, ay, az)
        self._piece = piece
        self.x, self.y, self.z = px, py, pz
        self._chase(True, tx, ty, tz, s, hh, c, ax, ay, az, dt_s)
        return (px, py, pz)

    @staticmethod
    def _first_entry(
        h0: float,
        q0x: float,
        q0y: float,
        q0z: float,
        h1: float,
        q1x: float,
        q1y: float,
        q1z: float,
        s: float,
        hh: float,
        c: float,
        end_allowed: bool,
    ) -> tuple[float, float]:
        """(s_hit, s_mid): the smallest segment parameter in [0, 1] where the segment
        from an allowed start enters the forbidden region (-1 if it stays allowed
        throughout), and a parameter inside the allowed stretch just before it (-1 if
        the segment is forbidden from its start)."""
        r0 = math.sqrt(q0x * q0x + q0y * q0y + q0z * q0z)
        in_k0 = 0.0 <= h0 <= hh and r0 <= s + h0 * c
        if end_allowed:
            # Both ends in the same convex piece: the segment stays allowed.
            if h0 >= hh and h1 >= hh:
                return -1.0, -1.0
            r1 = math.sqrt(q1x * q1x + q1y * q1y + q1z * q1z)
            if in_k0 and 0.0 <= h1 <= hh and r1 <= s + h1 * c:
                return -1.0, -1.0
        dh = h1 - h0
        dqx = q1x - q0x
        dqy = q1y - q0y
        dqz = q1z - q0z
        crit = [0.0, 1.0]
        if dh != 0.0:
            for level in (hh, 0.0):
                u = (level - h0) / dh
                if 0.0 < u < 1.0:
                    crit.append(u)
        # r(u)^2 - (S + c h(u))^2 = A u^2 + B u + C
        w0 = s + c * h0
        wd = c * dh
        qa = dqx * dqx + dqy * dqy + dqz * dqz - wd * wd
        qb = 2.0 * (q0x * dqx + q0y * dqy + q0z * dqz) - 2.0 * wd * w0
        qc = q0x * q0x + q0y * q0y + q0z * q0z - w0 * w0
        _roots_unit(qa, qb, qc, crit)
        crit.sort()
        prev = 0.0
        last_mid = -1.0
        for u in crit[1:]:
            if u - prev <= 0.0:
                continue
            m = 0.5 * (prev + u)
            mh = h0 + m * dh
            mx = q0x + m * dqx
            my = q0y + m * dqy
            mz = q0z + m * dqz
            if not _allowed_rh(math.sqrt(mx * mx + my * my + mz * mz), mh, s, hh, c):
                return prev, last_mid
            last_mid = m
            prev = u
        if not end_allowed:
            return prev, last_mid
        return -1.0, -1.0
