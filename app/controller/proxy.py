"""The god-object proxy of the safety boundary (SPEC 6): :class:`ProxyRenderer` keeps a
proxy on the allowed region that follows the tool, and a robot command that chases the
proxy at bounded speed. See :mod:`app.controller.boundary` for the region itself.

The allowed region is the union of two convex pieces: the half-space ``h >= H`` and the
frustum ``K = {0 <= h <= H, r <= S + h cot(theta)}``. The proxy only ever moves inside
one convex piece at a time, so its path is always allowed; and while the tool is in the
forbidden region the proxy keeps to the piece it touched ("sticky contact"), so it
cannot pop through the thin wedge of forbidden material at the rim -- neither from the
wall onto the plane nor from under the plane's edge down into the funnel.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from app.controller.region import (
    INSET_M,
    BoundaryParams,
    Vec3,
    allowed_rh,
    closest_allowed_rh,
    cot_deg,
    from_local,
    project_frustum_rh,
    to_local,
)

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
        return r, (hh + INSET_M if h < hh + INSET_M else h)
    pr, ph, _ = project_frustum_rh(r, h, s, hh, c)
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


def _nearest_allowed(
    x: float,
    y: float,
    z: float,
    tx: float,
    ty: float,
    tz: float,
    s: float,
    hh: float,
    c: float,
    ax: float,
    ay: float,
    az: float,
) -> Vec3:
    """(x, y, z) if allowed by the region (target t, axis a, ``c`` = cot(theta)), else
    the nearest allowed point (world m)."""
    h, r, qx, qy, qz = to_local(x, y, z, tx, ty, tz, ax, ay, az)
    if allowed_rh(r, h, s, hh, c):
        return (x, y, z)
    r2, h2, _ = closest_allowed_rh(r, h, s, hh, c)
    return from_local(h2, r2, r, qx, qy, qz, tx, ty, tz, ax, ay, az)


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
            cx, cy, cz = _nearest_allowed(cx, cy, cz, tx, ty, tz, s, hh, c, ax, ay, az)
        ex, ey, ez = self.x - cx, self.y - cy, self.z - cz
        d2 = ex * ex + ey * ey + ez * ez
        step = self.max_speed_m_per_s * dt_s
        if d2 <= step * step:
            cx, cy, cz = self.x, self.y, self.z  # the proxy is allowed: nothing to check
        else:
            k = step / math.sqrt(d2)
            cx, cy, cz = cx + k * ex, cy + k * ey, cz + k * ez
            if on:
                cx, cy, cz = _nearest_allowed(cx, cy, cz, tx, ty, tz, s, hh, c, ax, ay, az)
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
            cot_deg(params.wall_angle_deg),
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
        xh, xr, xqx, xqy, xqz = to_local(xx, xy, xz, tx, ty, tz, ax, ay, az)
        tool_allowed = allowed_rh(xr, xh, s, hh, c)
        piece = self._piece
        if not tool_allowed and piece != _FREE:
            # Sticky contact: while the tool is inside the forbidden region the proxy stays
            # in the convex piece it touched, so it cannot go round the rim (or over the
            # plane's edge into the funnel) to the far side of the forbidden material. The
            # piece's nearest point moves only as fast as the tool and the (rate-limited)
            # boundary do, also when the boundary changes under the proxy.
            gr, gh = _project_piece(piece, xr, xh, s, hh, c)
            px, py, pz = from_local(gh, gr, xr, xqx, xqy, xqz, tx, ty, tz, ax, ay, az)
        else:
            px, py, pz = self.x, self.y, self.z
            h, r, qx, qy, qz = to_local(px, py, pz, tx, ty, tz, ax, ay, az)
            if not allowed_rh(r, h, s, hh, c):
                # The region moved under a free proxy (it tightened, a new boundary rose,
                # the target moved): put the proxy on the nearest allowed point. The old
                # proxy was allowed under last tick's region, whose surface moved by at
                # most region_step_bound_m, so this moves the proxy no further than that;
                # then walk on toward the tool from there, as usual.
                r2, h2, _ = closest_allowed_rh(r, h, s, hh, c)
                px, py, pz = from_local(h2, r2, r, qx, qy, qz, tx, ty, tz, ax, ay, az)
                h, r, qx, qy, qz = to_local(px, py, pz, tx, ty, tz, ax, ay, az)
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
                px, py, pz = from_local(gh, gr, xr, xqx, xqy, xqz, tx, ty, tz, ax, ay, az)
                h, r, qx, qy, qz = to_local(px, py, pz, tx, ty, tz, ax, ay, az)
                if not tool_allowed:
                    break  # in contact: the proxy rests on the piece, nearest the tool
                # The tool is allowed but the straight way was blocked: walk on from here.
        h, r, qx, qy, qz = to_local(px, py, pz, tx, ty, tz, ax, ay, az)
        if not allowed_rh(r, h, s, hh, c):  # round-off safety net
            r2, h2, _ = closest_allowed_rh(r, h, s, hh, c)
            px, py, pz = from_local(h2, r2, r, qx, qy, qz, tx, ty, tz, ax, ay, az)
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
            if not allowed_rh(math.sqrt(mx * mx + my * my + mz * mz), mh, s, hh, c):
                return prev, last_mid
            last_mid = m
            prev = u
        if not end_allowed:
            return prev, last_mid
        return -1.0, -1.0
