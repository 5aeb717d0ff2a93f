"""The allowed region of the safety boundary (SPEC 6) as scalar geometry: its shape
(:class:`BoundaryParams`), points in the (r, h) half-plane about the approach axis, and
how far the region can move when its parameters change. :mod:`app.controller.boundary`
(the public functions) and :mod:`app.controller.proxy` (the god-object) are built on it.

Plain floats throughout: this is the 1 kHz path.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

Vec3 = tuple[float, float, float]

# Projection targets lie this far inside the allowed region, so that floating-point
# round-off never leaves a resting proxy a hair inside the forbidden region.
INSET_M = 1e-9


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
        return self.bottom_radius_m + self.height_m * cot_deg(self.wall_angle_deg)

    def as_tuple(self) -> tuple[float, float, float]:
        """(bottom_radius_m, height_m, wall_angle_deg)."""
        return (self.bottom_radius_m, self.height_m, self.wall_angle_deg)


def cot_deg(theta_deg: float) -> float:
    return math.cos(math.radians(theta_deg)) / math.sin(math.radians(theta_deg))


def unit_axis(axis: Sequence[float]) -> Vec3:
    """Normalise an approach axis; a zero or non-finite axis is refused."""
    ax, ay, az = (float(axis[0]), float(axis[1]), float(axis[2]))
    n = math.sqrt(ax * ax + ay * ay + az * az)
    if not math.isfinite(n) or n < 1e-12:
        raise ValueError(f"approach axis {tuple(axis)!r}: must be a finite non-zero 3-vector")
    return (ax / n, ay / n, az / n)


# ---- scalar geometry in the (r, h) half-plane -----------------------------------------


def allowed_rh(r: float, h: float, s: float, hh: float, c: float) -> bool:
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


def project_frustum_rh(
    r: float, h: float, s: float, hh: float, c: float
) -> tuple[float, float, float]:
    """Closest point of the closed trapezoid K (r >= 0) to (r, h), nudged INSET_M inside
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
    if ph < INSET_M:
        ph = INSET_M if hh > INSET_M else ph
    wall_r = s + ph * c
    if pr > wall_r - INSET_M:
        pr = max(0.0, wall_r - INSET_M)
    return pr, ph, d2


def closest_allowed_rh(
    r: float, h: float, s: float, hh: float, c: float
) -> tuple[float, float, float]:
    """Closest allowed (r', h') to (r, h) and the squared distance (0 if allowed)."""
    if allowed_rh(r, h, s, hh, c):
        return r, h, 0.0
    pr, ph, d2 = project_frustum_rh(r, h, s, hh, c)
    dp = hh - h  # distance straight up to the plane
    if dp * dp <= d2:
        return r, hh + INSET_M, dp * dp
    return pr, ph, d2


def to_local(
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


def from_local(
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
    dc = max(0.0, cot_deg(old.wall_angle_deg) - cot_deg(new.wall_angle_deg))
    dr = max(0.0, old.bottom_radius_m - new.bottom_radius_m) + old.height_m * dc
    return float(target_moved_m) + max(dh, dr) + 2.0 * INSET_M
