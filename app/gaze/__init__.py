"""The gaze pipeline (SPEC sections 2-4): screen geometry, the online adaptive-window
fixation filter and its batch twin, the tracking-loss rule, gaze-to-3D targeting and
the one target-acquisition path (:class:`GazePipeline`)."""

from app.gaze.fixation import (
    FIXATION,
    LABEL_NAMES,
    LOST,
    SACCADE,
    BatchResult,
    FixationConfig,
    FixationEstimate,
    FixationFilter,
    filter_recording,
    final_labels_of,
    label_recording,
)
from app.gaze.geometry import ScreenGeometry, VideoPane
from app.gaze.pipeline import GazeOutput, GazePipeline, PipelineConfig, TargetHistory
from app.gaze.target import GazeTargeter, TargetConfig, TargetResult, depth_patch_from_image

__all__ = [
    "FIXATION",
    "LABEL_NAMES",
    "LOST",
    "SACCADE",
    "BatchResult",
    "FixationConfig",
    "FixationEstimate",
    "FixationFilter",
    "GazeOutput",
    "GazePipeline",
    "GazeTargeter",
    "PipelineConfig",
    "ScreenGeometry",
    "TargetConfig",
    "TargetHistory",
    "TargetResult",
    "VideoPane",
    "depth_patch_from_image",
    "filter_recording",
    "final_labels_of",
    "label_recording",
]
