"""The team's real components behind the core's ports.

- :class:`RealGazePipeline`: the one target-acquisition path, ``app.gaze.GazePipeline``
  (adaptive-window fixation filter, video pane screen px -> image px, depth under the
  fixation, the dwell / follow / retarget-distance rules), and beside it
  ``app.controller.intent.IntentTracker`` (features G1-G3, naive Bayes, ci, the 0.75 s
  rule). Screen px go to the tracker as px, or as degrees of visual angle when the gaze
  config has a screen geometry (the model's unit must match; the tracker refuses
  otherwise).
"""

from __future__ import annotations

import logging
import math
from typing import Any

from app.controller.intent import IntentTracker, TrackingLoss
from app.devices.base import DepthCamera, GazeSample, GazeSource
from app.runtime.ports import GazeResult

log = logging.getLogger("app.runtime.real_adapters")


class RealGazePipeline:
    """``GazePipeline`` + ``IntentTracker`` as a GazePort.

    With ``intent_model=None`` there is no confidence (ci = 0, so assistance stays at its
    low-confidence setting) and :attr:`has_model` is False.
    """

    def __init__(
        self,
        *,
        gaze_config: Any,
        intent_model: Any,
        gaze: GazeSource,
        camera: DepthCamera,
        intent_settings: Any = None,
    ) -> None:
        from app.gaze.config import GazeConfig

        cfg = gaze_config if gaze_config is not None else GazeConfig()
        self._geometry = cfg.geometry()
        self._pipe = cfg.build_pipeline(
            intrinsics=camera.intrinsics, T_world_camera=camera.T_world_camera
        )
        self._pane = self._pipe.pane
        self.pane = self._pane  # screen px -> image px (the gaze config's video pane)
        if intent_settings is None:
            from app.config.controller import IntentSettings

            intent_settings = IntentSettings()
        self._tracker = None
        self.has_model = intent_model is not None
        self.tracking_loss_s = float(intent_settings.tracking_loss_s)
        # SPEC 3's tracking-loss rule, one implementation: the intent tracker's (without a
        # model, the same rule on its own)
        self._loss = TrackingLoss(self.tracking_loss_s)
        if intent_model is not None:
            unit = "deg" if self._geometry is not None else "px"
            self._tracker = IntentTracker(
                intent_model,
                rate_hz=float(gaze.rate_hz),
                window_s=intent_settings.window_s,
                tracking_loss_s=intent_settings.tracking_loss_s,
                restart_after_loss=intent_settings.restart_after_loss,
                unit=unit,
            )
            self._loss = self._tracker.loss

    def reset(self) -> None:
        self._pipe.reset()
        if self._tracker is not None:
            self._tracker.reset()
        self._loss.reset()

    @property
    def new_targets(self) -> int:
        """Targets acquired since the last reset (the first and every retarget)."""
        return self._pipe.new_targets

    @property
    def tracker(self) -> IntentTracker | None:
        """The intent tracker (None without a model)."""
        return self._tracker

    @property
    def fixation_config(self):
        """The fixation filter's rule parameters (``gaze.fixation``)."""
        return self._pipe.filter.config

    @property
    def acquisition_config(self):
        """The target-acquisition rules (``gaze.dwell_s``, ``retarget_distance_m``, ...)."""
        return self._pipe.config

    @property
    def geometry(self):
        """The screen geometry thresholds in degrees use (``gaze.screen``; None: px)."""
        return self._geometry

    @property
    def target_config(self):
        """The gaze-to-3D targeter's filters (``gaze.target``, sim trial filters)."""
        return self._pipe.targeter.config

    def tracking_lost(self, now_s: float) -> bool:
        return self._loss.lost_at(now_s)

    def push(
        self,
        s: GazeSample,
        *,
        camera: DepthCamera,
        end_effector_px: tuple[float, float] | None = None,
    ) -> GazeResult:
        valid = s.valid
        out = self._pipe.push(
            s.t_s, s.x_px, s.y_px, valid, camera.depth_patch, end_effector_px=end_effector_px
        )
        fe = out.estimate
        p_intent, ci, feats = 0.0, 0.0, None
        if self._tracker is None:
            if valid:
                self._loss.valid_at(s.t_s)
            lost = self._loss.lost_at(s.t_s)
        else:
            if self._geometry is not None and valid:
                x, y = self._geometry.px_to_deg(s.x_px, s.y_px)
            else:
                x, y = s.x_px, s.y_px
            ie = self._tracker.push(s.t_s, x, y, valid)
            p_intent, ci, lost = ie.p_intent, ie.confidence, ie.tracking_lost
            if ie.features is not None:
                feats = (float(ie.features[0]), float(ie.features[1]), float(ie.features[2]))
        image_px = self._pane.screen_to_image(s.x_px, s.y_px) if valid else None
        fix_px = None
        if fe.fixating and math.isfinite(fe.x_px) and math.isfinite(fe.y_px):
            fix_px = out.image_px
        t = out.target_world_m
        return GazeResult(
            image_px=image_px,
            fixating=bool(fe.fixating),
            fixation_image_px=fix_px,
            p_intent=float(p_intent),
            confidence=float(ci),
            features=feats,
            tracking_lost=bool(lost),
            target_world_m=None if t is None else (float(t[0]), float(t[1]), float(t[2])),
            target_changed=out.target_updated,
            target_missed=out.missed,
        )
