"""Screen geometry (px <-> degrees of visual angle) and the video pane (screen px <-> image px).

Frames and units:

- Screen: the operator's screen as the eye tracker reports it, px, origin top-left,
  x right, y down. The eye is assumed on the perpendicular through the screen centre at
  ``distance_cm``.
- Visual angle: degrees, measured from the line of sight to the screen centre, per axis
  (``x_deg = atan(x_cm / distance_cm)``), x right, y down.
- Image: the camera's colour/depth image shown in the video pane, px, u right, v down,
  OpenCV convention (pixel centres at integer coordinates), as :mod:`app.gaze.target`.

The fixation filter needs a *local* scale (how many degrees one px subtends at a given
screen point) rather than the full conversion; :meth:`ScreenGeometry.deg_per_px_at` gives it
with arithmetic and a square root only, so the online filter and its vectorized batch twin
compute bit-identical values (``atan`` differs by an ulp between libm and numpy's SIMD).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

_RAD_TO_DEG = 180.0 / math.pi


@dataclass(frozen=True, slots=True, kw_only=True)
class ScreenGeometry:
    """The operator's screen: resolution (px), physical size (cm), eye distance (cm)."""

    width_px: int
    height_px: int
    width_cm: float
    height_cm: float
    distance_cm: float

    def __post_init__(self) -> None:
        for name in ("width_px", "height_px", "width_cm", "height_cm", "distance_cm"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise ValueError(
                    f"ScreenGeometry.{name} must be a finite number > 0, got {value!r}"
                )

    @property
    def cm_per_px_x(self) -> float:
        return self.width_cm / self.width_px

    @property
    def cm_per_px_y(self) -> float:
        return self.height_cm / self.height_px

    def px_to_deg(self, x_px, y_px):
        """Screen px -> visual angle (deg) per axis from the screen centre. Scalars or arrays."""
        x_cm = (np.asarray(x_px, dtype=float) - self.width_px / 2.0) * self.cm_per_px_x
        y_cm = (np.asarray(y_px, dtype=float) - self.height_px / 2.0) * self.cm_per_px_y
        x_deg = np.degrees(np.arctan2(x_cm, self.distance_cm))
        y_deg = np.degrees(np.arctan2(y_cm, self.distance_cm))
        if x_deg.ndim == 0:
            return float(x_deg), float(y_deg)
        return x_deg, y_deg

    def deg_to_px(self, x_deg, y_deg):
        """Visual angle (deg) per axis from the screen centre -> screen px. Inverse of
        :meth:`px_to_deg`."""
        x_cm = np.tan(np.radians(np.asarray(x_deg, dtype=float))) * self.distance_cm
        y_cm = np.tan(np.radians(np.asarray(y_deg, dtype=float))) * self.distance_cm
        x_px = x_cm / self.cm_per_px_x + self.width_px / 2.0
        y_px = y_cm / self.cm_per_px_y + self.height_px / 2.0
        if x_px.ndim == 0:
            return float(x_px), float(y_px)
        return x_px, y_px

    @property
    def deg_per_px_center(self) -> float:
        """Degrees subtended by one px at the screen centre (mean of the two axes)."""
        cm_per_px = 0.5 * (self.cm_per_px_x + self.cm_per_px_y)
        return _RAD_TO_DEG * cm_per_px / self.distance_cm

    def deg_per_px_at(self, x_px: float, y_px: float) -> float:
        """Local scale (deg per px) of a small displacement at screen point (x, y):
        ``cm_per_px / L`` with ``L`` the eye-to-point distance (cm). Plain arithmetic and
        ``sqrt`` only, so scalar and array code agree bit for bit (see module docstring)."""
        cm_per_px = 0.5 * (self.cm_per_px_x + self.cm_per_px_y)
        x_cm = (x_px - self.width_px / 2.0) * self.cm_per_px_x
        y_cm = (y_px - self.height_px / 2.0) * self.cm_per_px_y
        dist_cm = math.sqrt(self.distance_cm * self.distance_cm + x_cm * x_cm + y_cm * y_cm)
        return _RAD_TO_DEG * cm_per_px / dist_cm

    def px_to_deg_distance(self, x1_px, y1_px, x2_px, y2_px):
        """Angle (deg) between the lines of sight to two screen points (exact, any size)."""
        cx, cy = self.width_px / 2.0, self.height_px / 2.0

        def ray(x, y):
            xc = (np.asarray(x, dtype=float) - cx) * self.cm_per_px_x
            yc = (np.asarray(y, dtype=float) - cy) * self.cm_per_px_y
            return np.stack(np.broadcast_arrays(xc, yc, np.full_like(xc, self.distance_cm)))

        a, b = ray(x1_px, y1_px), ray(x2_px, y2_px)
        cos = np.sum(a * b, axis=0) / (np.linalg.norm(a, axis=0) * np.linalg.norm(b, axis=0))
        out = np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))
        return float(out) if out.ndim == 0 else out


@dataclass(frozen=True, slots=True, kw_only=True)
class VideoPane:
    """Where the camera image is drawn on the operator's screen.

    ``x_px, y_px``: the pane's top-left corner on the screen (screen px); ``width_px,
    height_px``: its size on the screen; ``image_width_px, image_height_px``: the camera
    image's resolution. The image is stretched to fill the pane (scale per axis).
    """

    x_px: float
    y_px: float
    width_px: float
    height_px: float
    image_width_px: int
    image_height_px: int

    def __post_init__(self) -> None:
        for name in ("width_px", "height_px", "image_width_px", "image_height_px"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"VideoPane.{name} must be a finite number > 0, got {value!r}")
        for name in ("x_px", "y_px"):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"VideoPane.{name} must be finite, got {getattr(self, name)!r}")

    def screen_to_image(self, x_px: float, y_px: float) -> tuple[float, float] | None:
        """Screen px -> image px (u right, v down; OpenCV convention, pixel centres at
        integers, so the pane's left edge is u = -0.5), or None if outside the pane or not
        finite."""
        if not (math.isfinite(x_px) and math.isfinite(y_px)):
            return None
        fx = (x_px - self.x_px) / self.width_px
        fy = (y_px - self.y_px) / self.height_px
        if not (0.0 <= fx < 1.0 and 0.0 <= fy < 1.0):
            return None
        return fx * self.image_width_px - 0.5, fy * self.image_height_px - 0.5

    def image_to_screen(self, u_px: float, v_px: float) -> tuple[float, float] | None:
        """Image px (OpenCV convention) -> screen px, or None if outside the image or not
        finite."""
        if not (math.isfinite(u_px) and math.isfinite(v_px)):
            return None
        fu = (u_px + 0.5) / self.image_width_px
        fv = (v_px + 0.5) / self.image_height_px
        if not (0.0 <= fu < 1.0 and 0.0 <= fv < 1.0):
            return None
        return self.x_px + fu * self.width_px, self.y_px + fv * self.height_px
