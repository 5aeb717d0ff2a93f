"""The whole gaze path for the runtime's gaze loop, one sample at a time:

screen sample -> fixation filter -> (fixating long enough) video pane -> image px ->
depth -> world-frame target, plus the SPEC's tracking-loss rule.

Target rule (SPEC section 4): a target is (re)computed from the fixation centroid once
the current fixation has lasted ``min_fixation_s``, again whenever the centroid moves by
``retarget_px`` image px or a new fixation starts; when there is no valid depth there (or
a filter drops it, or the gaze is off the video pane) the previous target stays. With no
target at all the caller keeps assistance off. Pure: no clock, no I/O; the depth camera is
passed in as a ``depth_patch(u, v, radius_px)`` callable.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from app.gaze.fixation import FixationConfig, FixationEstimate, FixationFilter, TrackingLossMonitor
from app.gaze.geometry import ScreenGeometry, VideoPane
from app.gaze.target import DepthPatchFn, GazeTargeter, TargetReason


class TargetHistory:
    """Gaze history over candidate targets (SPEC section 4, beyond the paper): fixation
    time (s) spent on each candidate (world points within ``merge_radius_m`` are one
    candidate) over the last ``window_s``; :meth:`best` is the most-looked-at candidate, so
    a glance at an obstacle does not steal the target from the object being worked on."""

    def __init__(self, *, window_s: float = 2.0, merge_radius_m: float = 0.03) -> None:
        if not (math.isfinite(window_s) and window_s > 0):
            raise ValueError(f"TargetHistory.window_s must be > 0, got {window_s!r}")
        if not (math.isfinite(merge_radius_m) and merge_radius_m > 0):
            raise ValueError(f"TargetHistory.merge_radius_m must be > 0, got {merge_radius_m!r}")
        self.window_s = window_s
        self.merge_radius_m = merge_radius_m
        self._cands: list[tuple[np.ndarray, list[tuple[float, float]]]] = []

    def reset(self) -> None:
        self._cands.clear()

    def observe(self, t_s: float, p_world_m: np.ndarray, dwell_s: float) -> None:
        """Add ``dwell_s`` seconds of fixation on ``p_world_m`` (world, m) at time ``t_s``."""
        p = np.asarray(p_world_m, dtype=float).reshape(3)
        self._prune(t_s)
        best_i, best_d = -1, math.inf
        for i, (c, _) in enumerate(self._cands):
            d = float(np.linalg.norm(c - p))
            if d < best_d:
                best_i, best_d = i, d
        if best_i >= 0 and best_d <= self.merge_radius_m:
            self._cands[best_i][1].append((t_s, dwell_s))
        else:
            self._cands.append((p.copy(), [(t_s, dwell_s)]))

    def dwell(self, t_s: float) -> list[tuple[np.ndarray, float]]:
        """Candidates and their fixation time (s) within the window, most first."""
        self._prune(t_s)
        out = [(c.copy(), sum(d for _, d in obs)) for c, obs in self._cands]
        return sorted(out, key=lambda cd: -cd[1])

    def best(self, t_s: float) -> np.ndarray | None:
        ranked = self.dwell(t_s)
        return ranked[0][0] if ranked else None

    def _prune(self, t_s: float) -> None:
        lo = t_s - self.window_s
        kept = []
        for c, obs in self._cands:
            obs = [o for o in obs if o[0] > lo]
            if obs:
                kept.append((c, obs))
        self._cands = kept


@dataclass(frozen=True, slots=True, kw_only=True)
class PipelineConfig:
    """When a fixation sets a target: after ``min_fixation_s`` (s) of fixation; again when
    its centroid moves ``retarget_px`` (image px). ``max_untracked_s``: SPEC's 0.75 s.
    ``history_window_s``: when set, the target is the candidate with the most fixation
    time over that window (:class:`TargetHistory`), else the latest fixation's."""

    min_fixation_s: float = 0.1
    retarget_px: float = 2.0
    max_untracked_s: float = 0.75
    history_window_s: float | None = None
    history_merge_radius_m: float = 0.03

    def __post_init__(self) -> None:
        if self.history_window_s is not None and not (
            math.isfinite(self.history_window_s) and self.history_window_s > 0
        ):
            raise ValueError(
                "PipelineConfig.history_window_s must be > 0 or None, "
                f"got {self.history_window_s!r}"
            )
        for name in ("min_fixation_s", "retarget_px"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"PipelineConfig.{name} must be >= 0, got {v!r}")
        if not (math.isfinite(self.max_untracked_s) and self.max_untracked_s > 0):
            raise ValueError(
                f"PipelineConfig.max_untracked_s must be > 0, got {self.max_untracked_s!r}"
            )


@dataclass(frozen=True, slots=True)
class GazeOutput:
    """Result of one sample. ``image_px``: the fixation centroid on the camera image (None
    when not fixating or off the pane); ``target_world_m``: the current target (world
    frame, metres; it persists across samples) or None if there never was one;
    ``target_updated``: True on the sample that set a new target; ``reason``: why the
    last target attempt gave no target (None if it did or none was tried);
    ``tracking_lost``: SPEC rule, confidence must be 0 while True."""

    estimate: FixationEstimate
    image_px: tuple[float, float] | None
    target_world_m: np.ndarray | None
    target_updated: bool
    reason: TargetReason | None
    tracking_lost: bool


class GazePipeline:
    """Fixation filter + tracking-loss monitor + video pane + targeter (see module doc)."""

    def __init__(
        self,
        *,
        targeter: GazeTargeter,
        pane: VideoPane,
        fixation: FixationConfig | None = None,
        geometry: ScreenGeometry | None = None,
        config: PipelineConfig | None = None,
    ) -> None:
        self.config = config if config is not None else PipelineConfig()
        self.filter = FixationFilter(fixation, geometry=geometry)
        self.monitor = TrackingLossMonitor(max_untracked_s=self.config.max_untracked_s)
        self.targeter = targeter
        self.pane = pane
        c = self.config
        self.history = (
            None
            if c.history_window_s is None
            else TargetHistory(window_s=c.history_window_s, merge_radius_m=c.history_merge_radius_m)
        )
        self.reset()

    def reset(self) -> None:
        """Forget the fixation state and the target."""
        self.filter.reset()
        self.monitor.reset()
        self.target_world_m: np.ndarray | None = None
        self._last_uv: tuple[float, float] | None = None
        self._last_start_s = math.nan
        self._fix_target: np.ndarray | None = None  # the current fixation's own target
        self._t_prev = math.nan
        if self.history is not None:
            self.history.reset()

    def push(
        self,
        t_s: float,
        x_px: float,
        y_px: float,
        valid: bool,
        depth_patch: DepthPatchFn,
        *,
        end_effector_px: tuple[float, float] | None = None,
    ) -> GazeOutput:
        """One tracker sample (s, screen px, validity); ``depth_patch`` reads the depth
        camera; ``end_effector_px`` is the end effector's projected image pixel, if known."""
        est = self.filter.push(t_s, x_px, y_px, valid)
        lost = self.monitor.update(t_s, est.label != "lost")
        uv = None
        updated = False
        reason: TargetReason | None = None
        dt = 0.0 if math.isnan(self._t_prev) else t_s - self._t_prev
        self._t_prev = t_s
        if not est.fixating:
            self._fix_target = None
        if est.fixating:
            uv = self.pane.screen_to_image(est.x_px, est.y_px)
            if uv is not None and est.duration_s >= self.config.min_fixation_s:
                start_s = t_s - est.duration_s
                moved = (
                    self._last_uv is None
                    or math.hypot(uv[0] - self._last_uv[0], uv[1] - self._last_uv[1])
                    >= self.config.retarget_px
                )
                new_window = (
                    math.isnan(self._last_start_s) or abs(start_s - self._last_start_s) > 1e-6
                )
                if new_window:
                    self._fix_target = None
                if moved or new_window:
                    self._last_uv = uv
                    self._last_start_s = start_s
                    res = self.targeter.target_with_reason(
                        uv[0], uv[1], depth_patch, end_effector_px=end_effector_px
                    )
                    if res.p_world_m is not None:
                        self._fix_target = res.p_world_m
                        if self.history is None:
                            self.target_world_m = res.p_world_m
                            updated = True
                    else:
                        reason = res.reason
            elif uv is None:
                reason = "outside_image"
        if self.history is not None and self._fix_target is not None:
            self.history.observe(t_s, self._fix_target, dt)
            best = self.history.best(t_s)
            if best is not None and (
                self.target_world_m is None or not np.array_equal(best, self.target_world_m)
            ):
                self.target_world_m = best
                updated = True
        return GazeOutput(est, uv, self.target_world_m, updated, reason, lost)
