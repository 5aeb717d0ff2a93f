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

The region's geometry is in :mod:`app.controller.region`, the god-object proxy that
keeps to it in :mod:`app.controller.proxy`; their public names are importable from here
too.

The hot path is plain floats (a numpy call on a 3-vector costs about 1 us); the public
functions accept any 3-sequence.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from app.controller.proxy import ProxyRenderer
from app.controller.region import (
    BoundaryParams,
    Vec3,
    allowed_rh,
    closest_allowed_rh,
    cot_deg,
    from_local,
    region_step_bound_m,
    to_local,
    unit_axis,
)

__all__ = [
    "BoundaryParams",
    "ProxyRenderer",
    "Vec3",
    "boundary_force",
    "closest_allowed_point",
    "is_allowed",
    "penetration_depth",
    "region_step_bound_m",
    "unit_axis",
]


def is_allowed(
    point: Sequence[float],
    target: Sequence[float],
    params: BoundaryParams,
    axis: Sequence[float] = (0.0, 0.0, 1.0),
) -> bool:
    """Whether ``point`` (world, m) is allowed by the boundary at ``target`` (world, m)
    with approach ``axis`` (world, need not be unit length). Exactly SPEC section 6."""
    ax, ay, az = unit_axis(axis)
    h, r, _, _, _ = to_local(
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
    return allowed_rh(r, h, params.bottom_radius_m, params.height_m, cot_deg(params.wall_angle_deg))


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
    h, r, qx, qy, qz = to_local(px, py, pz, tx, ty, tz, ax, ay, az)
    s, hh, c = params.bottom_radius_m, params.height_m, cot_deg(params.wall_angle_deg)
    if allowed_rh(r, h, s, hh, c):
        return (px, py, pz)
    r2, h2, _ = closest_allowed_rh(r, h, s, hh, c)
    return from_local(h2, r2, r, qx, qy, qz, tx, ty, tz, ax, ay, az)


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
