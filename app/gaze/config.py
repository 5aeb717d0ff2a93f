"""Typed config of the gaze pipeline (``configs/gaze.yaml``, section-free: the file is the
:class:`GazeConfig`). Field defaults are the embedded defaults; the YAML restates them.

Units are in the key names: thresholds in degrees of visual angle (``_deg``) apply when
``screen`` is set, those in screen px (``_px``) when it is not (see
:mod:`app.gaze.fixation`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from pydantic import Field, model_validator

from app.config.base import CONFIG_DIR, ConfigModel, load_config
from app.devices.base import CameraIntrinsics
from app.gaze.fixation import FixationConfig
from app.gaze.geometry import ScreenGeometry, VideoPane
from app.gaze.pipeline import GazePipeline, PipelineConfig
from app.gaze.target import GazeTargeter, TargetConfig

_FIX = FixationConfig()
_PIPE = PipelineConfig()


class FixationParams(ConfigModel):
    """The fixation filter (rule in :mod:`app.gaze.fixation`)."""

    speed_span_s: float = Field(_FIX.speed_span_s, gt=0, le=0.1)
    onset_span_s: float = Field(_FIX.onset_span_s, ge=0, le=0.1)
    long_span_s: float = Field(_FIX.long_span_s, ge=0, le=0.5)
    saccade_speed_k: float = Field(_FIX.saccade_speed_k, gt=0, le=50)
    saccade_speed_floor_deg_s: float = Field(_FIX.saccade_speed_floor_deg_s, gt=0, le=1000)
    saccade_speed_floor_px_s: float = Field(_FIX.saccade_speed_floor_px_s, gt=0, le=100000)
    settle_speed_k: float = Field(_FIX.settle_speed_k, gt=0, le=50)
    settle_threshold_ratio: float = Field(_FIX.settle_threshold_ratio, gt=0, le=10)
    settle_calm_s: float = Field(_FIX.settle_calm_s, ge=0, le=1)
    settle_time_s: float = Field(_FIX.settle_time_s, ge=0, le=2)
    onset_k: float = Field(_FIX.onset_k, ge=-50, le=50)
    onset_k_at_floor: float = Field(_FIX.onset_k_at_floor, ge=-50, le=50)
    onset_k_caught_late: float = Field(_FIX.onset_k_caught_late, ge=-50, le=50)
    onset_move_k: float = Field(_FIX.onset_move_k, ge=0, le=50)
    noise_init_speed_deg_s: float = Field(_FIX.noise_init_speed_deg_s, gt=0, le=1000)
    noise_init_speed_px_s: float = Field(_FIX.noise_init_speed_px_s, gt=0, le=100000)
    noise_init_scatter_deg: float = Field(_FIX.noise_init_scatter_deg, gt=0, le=10)
    noise_init_scatter_px: float = Field(_FIX.noise_init_scatter_px, gt=0, le=500)
    noise_window: int = Field(_FIX.noise_window, ge=1, le=10000)
    noise_update_every: int = Field(_FIX.noise_update_every, ge=1, le=10000)
    scatter_baseline: int = Field(_FIX.scatter_baseline, ge=1, le=1000)
    max_gap_s: float = Field(_FIX.max_gap_s, gt=0, le=5)
    decision_delay_samples: int = Field(_FIX.decision_delay_samples, ge=0, le=1)
    event_confirm_within_s: float = Field(_FIX.event_confirm_within_s, ge=0, le=1)

    def to_config(self) -> FixationConfig:
        return FixationConfig(**self.model_dump())


class ScreenParams(ConfigModel):
    """The operator's screen: resolution (px), size (cm), viewing distance (cm)."""

    width_px: int = Field(gt=0, le=20000)
    height_px: int = Field(gt=0, le=20000)
    width_cm: float = Field(gt=0, le=1000)
    height_cm: float = Field(gt=0, le=1000)
    distance_cm: float = Field(gt=0, le=1000)

    def to_geometry(self) -> ScreenGeometry:
        return ScreenGeometry(**self.model_dump())


class VideoPaneParams(ConfigModel):
    """Where the camera image is drawn on the operator's screen (screen px) and the
    image's resolution (image px)."""

    x_px: float = 320.0
    y_px: float = 60.0
    width_px: float = Field(1280.0, gt=0)
    height_px: float = Field(960.0, gt=0)
    image_width_px: int = Field(640, gt=0)
    image_height_px: int = Field(480, gt=0)

    def to_pane(self) -> VideoPane:
        return VideoPane(**self.model_dump())


class TargetParams(ConfigModel):
    """Gaze-to-3D targeting options (see :class:`app.gaze.target.TargetConfig`)."""

    neighbourhood_radius_px: int = Field(2, ge=0, le=50)
    ee_exclusion_radius_px: float | None = Field(None, ge=0)
    support_z_m: float | None = None
    min_height_m: float | None = Field(None, ge=0)

    @model_validator(mode="after")
    def _both_or_neither(self):
        if (self.support_z_m is None) != (self.min_height_m is None):
            raise ValueError("support_z_m and min_height_m must be set together (or both null)")
        return self

    def to_config(self) -> TargetConfig:
        return TargetConfig(**self.model_dump())


class GazeConfig(ConfigModel):
    """The whole gaze pipeline."""

    fixation: FixationParams = FixationParams()
    screen: ScreenParams | None = None
    video_pane: VideoPaneParams = VideoPaneParams()
    target: TargetParams = TargetParams()
    # target acquisition (rules in app.gaze.pipeline); defaults: PipelineConfig's
    dwell_s: float = Field(_PIPE.dwell_s, ge=0, le=10)
    retarget_distance_m: float = Field(_PIPE.retarget_distance_m, ge=0, le=1)
    dwell_max_gap_s: float = Field(_PIPE.dwell_max_gap_s, ge=0, le=5)
    history_window_s: float | None = Field(None, gt=0, le=60)
    history_merge_radius_m: float = Field(0.03, gt=0, le=1)

    def geometry(self) -> ScreenGeometry | None:
        return None if self.screen is None else self.screen.to_geometry()

    def build_pipeline(
        self, *, intrinsics: CameraIntrinsics, T_world_camera: np.ndarray
    ) -> GazePipeline:
        """The runtime's gaze path for a camera (intrinsics px, extrinsics 4x4)."""
        targeter = GazeTargeter(
            intrinsics=intrinsics, T_world_camera=T_world_camera, config=self.target.to_config()
        )
        return GazePipeline(
            targeter=targeter,
            pane=self.video_pane.to_pane(),
            fixation=self.fixation.to_config(),
            geometry=self.geometry(),
            config=PipelineConfig(
                dwell_s=self.dwell_s,
                retarget_distance_m=self.retarget_distance_m,
                dwell_max_gap_s=self.dwell_max_gap_s,
                history_window_s=self.history_window_s,
                history_merge_radius_m=self.history_merge_radius_m,
            ),
        )


DEFAULT_PATH: Path = CONFIG_DIR / "gaze.yaml"


def load_gaze_config(path: str | Path | None = None, overrides=()) -> GazeConfig:
    """Load :class:`GazeConfig` from ``path`` (default: embedded defaults) + overrides."""
    return load_config(GazeConfig, path, overrides)
