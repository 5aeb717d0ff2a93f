"""The core's gaze task (at the tracker's rate): each new sample through the gaze path
(fixation filter, target acquisition with its dwell / follow / retarget-distance rules,
intent tracker); when its target changes, the assist target follows, moved by the task's
offset along the approach axis or the view ray. Whether the eyes count as lost is the
pipeline's (the intent tracker's SPEC 3 rule, asked with the core's clock so a tracker
that goes silent counts too).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from app.devices.base import DeviceSet, GazeSample
from app.gaze.target import project_world_to_image
from app.runtime.columns import gaze_row
from app.runtime.ports import AssistPort, GazePort, GazeResult, RecordSink
from app.runtime.robot_task import finite3

EventFn = Callable[[float, str, str, str], None]


class GazeTask:
    """Owns the gaze state the core publishes: the last pipeline result, whether gaze
    is stale, the target, and the counters."""

    def __init__(
        self,
        pipeline: GazePort,
        devices: DeviceSet,
        assist: AssistPort,
        *,
        recorder: RecordSink | None,
        event: EventFn,
    ) -> None:
        self._pipe = pipeline
        self._devices = devices
        self._assist = assist
        self._recorder = recorder
        self._event = event
        self._samples = 0  # processed so far (the publisher writes on a change)
        self._last_result: GazeResult | None = None
        self._stale = True
        self._target: tuple[float, float, float] | None = None
        self._no_depth_count = 0
        self._last_t_s = -math.inf  # the newest sample pushed (or the source switch)
        self._dropped_old = 0

    @property
    def samples_processed(self) -> int:
        return self._samples

    @property
    def stale(self) -> bool:
        """Eyes not tracked for more than the tracking-loss limit (or never yet)."""
        return self._stale

    @property
    def tracking_loss_s(self) -> float:
        return self._pipe.tracking_loss_s

    @property
    def target_world_m(self) -> tuple[float, float, float] | None:
        return self._target

    @property
    def no_depth_count(self) -> int:
        """Fixations with no valid depth under them (SPEC 4: no new target)."""
        return self._no_depth_count

    @property
    def confidence(self) -> float:
        """The confidence the assist step uses: 0 while gaze is stale or absent."""
        g = self._last_result
        if g is None or self._stale:
            return 0.0
        return g.confidence

    @property
    def dropped_old_samples(self) -> int:
        """Samples older than the newest one pushed (or than a source switch): dropped,
        never pushed (the filters need time order)."""
        return self._dropped_old

    def snapshot_fields(self) -> dict:
        """The gaze part of a :class:`~app.runtime.api.Snapshot`: nothing while stale;
        the published confidence is 0 without a target."""
        g, stale, target = self._last_result, self._stale, self._target
        live = g is not None and not stale
        return {
            "gaze_px": g.image_px if live else None,
            "gaze_valid": live and g.image_px is not None,
            "fixating": bool(g.fixating) if live else False,
            "p_intent": g.p_intent if live else 0.0,
            "confidence": g.confidence if (live and target is not None) else 0.0,
            "target_world_m": target,
        }

    def reset(self) -> None:
        """A new scene or trial reset: the pipeline starts afresh, no target."""
        self._pipe.reset()
        self._target = None
        self._last_result = None
        self._last_t_s = -math.inf

    def switch_source(self, now_s: float) -> None:
        """Another source of gaze from now on (a hand-over between the simulated eye and
        a person): the filters and the gaze clock start afresh at ``now_s``; a sample of
        the old source stamped before the switch is dropped. The target stays (the same
        scene) until the new source fixates somewhere."""
        self._pipe.reset()
        self._last_result = None
        self._last_t_s = now_s

    def step(self, now_s: float, *, tool_world_m: tuple | None) -> None:
        samples = self._devices.gaze.read_new()
        for s in sorted(samples, key=lambda g: g.t_s):
            if not s.t_s >= self._last_t_s:  # older (or NaN): the filters need order
                self._dropped_old += 1
                continue
            self._last_t_s = s.t_s
            self._push(s, tool_world_m)
        self._stale = self._pipe.tracking_lost(now_s)

    def _push(self, s: GazeSample, tool_world_m: tuple | None) -> None:
        r = self._pipe.push(
            s,
            camera=self._devices.camera,
            end_effector_px=self._end_effector_px(tool_world_m),
        )
        self._samples += 1
        self._last_result = r
        if s.valid:
            self._last_valid_t_s = s.t_s
        # The gaze path owns the target rules (dwell, follow, retarget distance); this
        # task moves the assist target when that path's target changes.
        if r.target_changed and r.target_world_m is not None and finite3(r.target_world_m):
            self._set_target(tuple(float(x) for x in r.target_world_m), s.t_s)
        if r.target_missed:
            # SPEC 4: no valid depth under a fixation -> no new target (counted).
            self._no_depth_count += 1
        if self._recorder is not None:
            self._recorder.gaze(gaze_row(s, r, self._target))

    def _set_target(self, surface_world_m: tuple, t_s: float) -> None:
        # The gaze lands on the surface; the tool works deeper by the task's offset, along
        # the approach axis or the view ray from the camera (the controller config owns it).
        p = self._assist.assist_target(surface_world_m, camera_world_m=self._camera_world_m())
        new = (float(p[0]), float(p[1]), float(p[2]))
        if new != self._target:
            self._target = new
            self._event(
                t_s, "target", "gaze", "target_world_m=({:.4f}, {:.4f}, {:.4f})".format(*new)
            )

    def _camera_world_m(self) -> tuple[float, float, float] | None:
        """The camera's position (world m, translation of T_world_camera); None if unknown."""
        try:
            T = np.asarray(self._devices.camera.T_world_camera, dtype=float)
            p = (float(T[0, 3]), float(T[1, 3]), float(T[2, 3]))
        except Exception:  # noqa: BLE001 - optional: the offset falls back to the axis
            return None
        return p if all(math.isfinite(v) for v in p) else None

    def _end_effector_px(self, tool_world_m: tuple | None) -> tuple[float, float] | None:
        """The tool point projected into the camera image (px), for the targeter's
        end-effector filter; None if unknown or behind the camera."""
        if tool_world_m is None:
            return None
        cam = self._devices.camera
        try:
            return project_world_to_image(tool_world_m, cam.intrinsics, cam.T_world_camera)
        except Exception:  # noqa: BLE001 - an optional filter input, not a fault
            return None
