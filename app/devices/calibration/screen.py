"""The eye tracker's screen onto the video pane (``gaze.video_pane``).

The console shows targets at known image px inside the pane; the operator looks at
each and the tracker's mean gaze (screen px) is taken. The pane maps screen px to
image px as ``u = (x_screen - x_px) * image_width_px / width_px`` (likewise v), so per
axis screen = x_px + u * width_px / image_width_px: a straight line fitted by least
squares. The RMS residual (screen px) says how well the tracker and the pane agree.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class PaneFit:
    x_px: float
    y_px: float
    width_px: float
    height_px: float
    rms_px: float
    points: int

    def as_config(self, image_width_px: int, image_height_px: int) -> dict[str, float | int]:
        """The ``gaze.video_pane`` mapping."""
        return {
            "x_px": self.x_px,
            "y_px": self.y_px,
            "width_px": self.width_px,
            "height_px": self.height_px,
            "image_width_px": image_width_px,
            "image_height_px": image_height_px,
        }


def fit_video_pane(
    image_px: np.ndarray, screen_px: np.ndarray, *, image_width_px: int, image_height_px: int
) -> PaneFit:
    """Fit the pane from N >= 3 pairs (image px shown, screen px gazed); rows with a
    non-finite gaze (lost) are dropped. Raises ValueError when too few remain or the
    targets do not span both axes."""
    img = np.asarray(image_px, dtype=float).reshape(-1, 2)
    scr = np.asarray(screen_px, dtype=float).reshape(-1, 2)
    if img.shape != scr.shape:
        raise ValueError(f"{len(img)} targets but {len(scr)} gaze points")
    ok = np.all(np.isfinite(scr), axis=1) & np.all(np.isfinite(img), axis=1)
    img, scr = img[ok], scr[ok]
    if len(img) < 3:
        raise ValueError(f"{len(img)} valid points: need at least 3 (was the gaze tracked?)")
    params, resid = [], []
    for axis, size in ((0, image_width_px), (1, image_height_px)):
        u = img[:, axis]
        if np.ptp(u) < 0.1 * size:
            raise ValueError("the targets must span the image (at least 10 % on each axis)")
        A = np.column_stack([np.ones_like(u), u / size])
        (offset, extent), *_ = np.linalg.lstsq(A, scr[:, axis], rcond=None)
        if extent <= 0:
            raise ValueError("the fitted pane is mirrored: are the gaze points paired right?")
        params.append((float(offset), float(extent)))
        resid.append(scr[:, axis] - A @ np.array([offset, extent]))
    rms = float(np.sqrt(np.mean(resid[0] ** 2 + resid[1] ** 2)))
    (x0, w), (y0, h) = params
    return PaneFit(x0, y0, w, h, rms, len(img))
