"""Settings of the real eye-tracker adapters (no SDK import here: the registry reads
these to validate ``devices.gaze`` before anything is built)."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from app.config.base import ConfigModel


class ScreenSettings(ConfigModel):
    """The operator's screen the tracker reports on (px, origin top-left)."""

    screen_width_px: int = Field(1920, gt=0, le=16384)
    screen_height_px: int = Field(1080, gt=0, le=16384)


class LslGazeConfig(ScreenSettings):
    """A Lab Streaming Layer gaze inlet: Tobii, Pupil Labs, EyeLink, SR Research,
    SMI, ... through their LSL apps. The stream is chosen by ``stream_name`` when
    given, else by ``stream_type``. Channels are chosen by label (case-insensitive)
    or index; with none named, a stream with labels ``x``/``y`` (or the usual
    ``gaze_x``/``gaze_y`` spellings) gives those, else channels 0 and 1. Without a
    ``valid_channel`` a NaN coordinate means lost."""

    type: Literal["lsl"] = "lsl"
    stream_name: str | None = None
    stream_type: str = "Gaze"
    x_channel: str | int | None = None
    y_channel: str | int | None = None
    valid_channel: str | int | None = None  # > 0.5 means valid
    units: Literal["px", "normalized"] = "px"  # normalized: [0, 1] of the screen
    resolve_timeout_s: float = Field(5.0, gt=0.0, le=120.0)
    rate_hz: float = Field(60.0, gt=0.0, le=5000.0)  # used when the stream's rate is irregular
    max_buffer_s: int = Field(10, ge=1, le=360)

    @model_validator(mode="after")
    def _named(self) -> LslGazeConfig:
        if (self.stream_name is None or not self.stream_name.strip()) and not self.stream_type:
            raise ValueError("stream_name or stream_type must be given")
        return self


class TobiiGazeConfig(ScreenSettings):
    """The Tobii Pro SDK (``tobii_research``): the first tracker found, or the one
    at ``address`` (e.g. ``tet-tcp://172.28.195.1``)."""

    type: Literal["tobii"] = "tobii"
    address: str | None = None
    rate_hz: float | None = Field(None, gt=0.0, le=2000.0)  # None: the tracker's current


class PupilGazeConfig(ScreenSettings):
    """Pupil Labs Neon / Invisible through the Realtime API. Gaze arrives in scene-camera
    px; ``scene_to_screen`` (a 3x3 homography, e.g. from the screen's AprilTag markers
    found by Pupil's surface tracker) maps it onto the screen. Without it the scene
    image is taken to be the screen (scaled)."""

    type: Literal["pupil"] = "pupil"
    address: str | None = None  # None: discover on the network
    port: int = Field(8080, gt=0, lt=65536)
    discover_timeout_s: float = Field(10.0, gt=0.0, le=120.0)
    scene_width_px: int = Field(1600, gt=0)
    scene_height_px: int = Field(1200, gt=0)
    scene_to_screen: tuple[tuple[float, float, float], ...] | None = None
    rate_hz: float = Field(200.0, gt=0.0, le=2000.0)

    @model_validator(mode="after")
    def _homography(self) -> PupilGazeConfig:
        h = self.scene_to_screen
        if h is not None and (len(h) != 3 or any(len(r) != 3 for r in h)):
            raise ValueError("scene_to_screen must be a 3x3 matrix")
        return self


class BrowserGazeConfig(ScreenSettings):
    """The operator page's mouse as the eye tracker (screen = the operator's screen the
    video pane is placed on, as for a real tracker)."""

    type: Literal["browser"] = "browser"
    rate_hz: float = Field(60.0, ge=1.0, le=1000.0)
    gaze_timeout_s: float = Field(0.25, gt=0.0, le=10.0)
    max_samples_per_read: int = Field(2000, ge=1, le=100_000)  # a long pause emits no flood
