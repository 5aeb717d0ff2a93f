"""The one target-acquisition path (SPEC section 4), one gaze sample at a time:

screen sample -> fixation filter -> video pane -> image px -> depth -> world-frame target.
The runtime's gaze loop (``app.runtime.real_adapters.RealGazePipeline``) runs exactly this,
with the intent tracker beside it for the confidence.

Target rules (their defaults in ``configs/gaze.yaml``, :class:`PipelineConfig`):

1. A place. Each fixating sample with valid depth gives a point (world m) under the
   filter's running centroid (the depth patch's median there). Points within
   ``retarget_distance_m`` of the running mean of the current place, with gaps (a
   saccade the filter saw in noise, a blink) no longer than ``dwell_max_gap_s``, are the
   same place: the filter's windows may break within one fixation, the place does not.
2. Dwell. A place counts only once the gaze has stayed on it ``dwell_s``. Shorter ones --
   a glance at an obstacle or at the hand during the reach, a scanning fixation -- never
   set or move the target (the default, 0.8 s, is longer than the simulated eye's
   glances, <= 0.39 s, and its scanning fixations, <= 0.6 s).
3. The target follows the fixation as it goes on: while the gaze stays on the place that
   set the target, the target is that place's running mean, refined sample by sample.
4. Retarget distance. Another place past the dwell moves the target only when it lies
   farther than ``retarget_distance_m`` from the current target; closer, it is the same
   object (a refixation after a glance) and the target stays. Only such a move is a new
   target (the controller restarts the boundary's H at 0 for jumps beyond its
   ``new_target_distance_m``).
5. No valid depth (or a filter drops the point, or the gaze is off the pane): no point;
   the previous target stays. With no target at all the caller keeps assistance off.
6. Optional history (``history_window_s``, beyond the paper): the target is the
   candidate with the most fixation time over that window (:class:`TargetHistory`).

Pure: no clock, no I/O; the depth camera is passed in as a ``depth_patch(u, v,
radius_px)`` callable. The confidence's tracking-loss rule (0.75 s) is the intent
tracker's, not this path's.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from app.gaze.fixation import FixationConfig, FixationEstimate, FixationFilter
from app.gaze.geometry import ScreenGeometry, VideoPane
from app.gaze.target import DepthPatchFn, GazeTargeter, TargetReason

# Two window starts closer than this (s) are the same fixation (the filter reports a
# duration, so the start is recomputed per sample with rounding noise).
_SAME_START_S = 1e-6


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
    """Target-acquisition rules (module docstring): ``dwell_s`` (s) the gaze must stay on a
    place before it may set or move the target; ``retarget_distance_m`` (world m): the
    size of a place, and how far another place must lie from the current target to move
    it; ``dwell_max_gap_s`` (s): the longest gap without a point within one place;
    ``history_window_s``
    (s): when set, the target is the candidate with the most fixation time over that
    window (points within ``history_merge_radius_m`` are one candidate)."""

    dwell_s: float = 0.8
    retarget_distance_m: float = 0.03
    dwell_max_gap_s: float = 0.3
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
        for name in ("dwell_s", "retarget_distance_m", "dwell_max_gap_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"PipelineConfig.{name} must be >= 0, got {v!r}")
        if not (math.isfinite(self.history_merge_radius_m) and self.history_merge_radius_m > 0):
            raise ValueError(
                "PipelineConfig.history_merge_radius_m must be > 0, "
                f"got {self.history_merge_radius_m!r}"
            )


@dataclass(frozen=True, slots=True)
class GazeOutput:
    """Result of one sample.

    ``image_px``: the fixation centroid on the camera image (None when not fixating or
    off the pane). ``target_world_m``: the current target, the gazed surface point (world
    frame, m; it persists across samples), or None if there never was one.
    ``target_updated``: the target changed with this sample (a refinement of rule 2 or a
    new target); ``new_target``: it is a new one (the first, or a move of rule 3).
    ``reason``: why this sample's target attempt gave no target (None if it did or none
    was tried); ``missed``: True once per fixation, on the first sample past the dwell
    whose attempt gave no target (the caller counts fixations with no depth)."""

    estimate: FixationEstimate
    image_px: tuple[float, float] | None
    target_world_m: np.ndarray | None
    target_updated: bool
    new_target: bool
    reason: TargetReason | None
    missed: bool = False


class GazePipeline:
    """Fixation filter + video pane + targeter + the target rules (module docstring)."""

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
        self.target_world_m: np.ndarray | None = None
        self.new_targets = 0  # targets set so far (the first and every move of rule 4)
        self._place_sum = np.zeros(3)  # points of the current place (rule 1)
        self._place_n = 0
        self._place_start_s = math.nan
        self._place_last_s = math.nan
        self._place_id = 0
        self._owner_id = -1  # the place that set the target
        self._missed_start_s = math.nan  # fixation window already reported as missed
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
        dt = 0.0 if math.isnan(self._t_prev) else t_s - self._t_prev
        self._t_prev = t_s
        uv = None
        updated = new = missed = False
        reason: TargetReason | None = None
        point: np.ndarray | None = None
        if est.fixating:
            uv = self.pane.screen_to_image(est.x_px, est.y_px)
            if uv is None:
                reason = "outside_image"
            else:
                res = self.targeter.target_with_reason(
                    uv[0], uv[1], depth_patch, end_effector_px=end_effector_px
                )
                point, reason = res.p_world_m, (None if res.p_world_m is not None else res.reason)
                start_s = t_s - est.duration_s
                if point is None and not abs(start_s - self._missed_start_s) <= _SAME_START_S:
                    self._missed_start_s = start_s
                    missed = True
        if point is not None:
            self._add_to_place(t_s, point)
        if self.history is not None:
            if point is not None:
                self.history.observe(t_s, point, dt)
            best = self.history.best(t_s)
            if best is not None and self._dwelled(t_s):
                updated, new = self._consider(best, follow=False)
        elif point is not None and self._dwelled(t_s):
            updated, new = self._consider(self._place_sum / self._place_n, follow=True)
        return GazeOutput(est, uv, self.target_world_m, updated, new, reason, missed)

    def _add_to_place(self, t_s: float, p: np.ndarray) -> None:
        c = self.config
        same = (
            self._place_n > 0
            and t_s - self._place_last_s <= c.dwell_max_gap_s
            and float(np.linalg.norm(p - self._place_sum / self._place_n)) <= c.retarget_distance_m
        )
        if not same:
            self._place_sum = np.zeros(3)
            self._place_n = 0
            self._place_start_s = t_s
            self._place_id += 1
        self._place_sum += p
        self._place_n += 1
        self._place_last_s = t_s

    def _dwelled(self, t_s: float) -> bool:
        return self._place_n > 0 and t_s - self._place_start_s >= self.config.dwell_s

    def _consider(self, p: np.ndarray, *, follow: bool) -> tuple[bool, bool]:
        """Apply rules 3 and 4 to the point ``p`` (world m) of the current place; returns
        (target changed, it is a new target)."""
        cur = self.target_world_m
        if cur is None:
            self._set(p)
            return True, True
        if follow and self._owner_id == self._place_id:
            if np.array_equal(p, cur):
                return False, False
            self.target_world_m = np.array(p, dtype=float)
            return True, False
        if float(np.linalg.norm(p - cur)) > self.config.retarget_distance_m:
            self._set(p)
            return True, True
        return False, False

    def _set(self, p: np.ndarray) -> None:
        self.target_world_m = np.array(p, dtype=float)
        self._owner_id = self._place_id
        self.new_targets += 1
