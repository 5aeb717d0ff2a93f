"""The two seams the core drives: the assist step (controller) and the gaze pipeline
(fixation filter -> intent tracker -> targeting). The core depends only on these small
Protocols; :mod:`app.runtime.adapters` wraps the team's real controller and gaze modules
into them, and :mod:`app.runtime.fakes` gives simple stand-ins for tests.

Everything here is plain floats and tuples: the haptic path runs 1000 times a second and
numpy on 3-vectors costs about 1 us per call.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

from app.devices.base import DepthCamera, GazeSample, StylusSample
from app.runtime.api import TunableParams

Vec3 = tuple[float, float, float]
ZERO3: Vec3 = (0.0, 0.0, 0.0)


@dataclass(frozen=True, slots=True)
class AssistResult:
    """One haptic step's output.

    ``force_device_n``: force to render, device frame (N). ``robot_target_world_m``: where
    the robot should go (the proxy, always allowed), world frame. Boundary parameters as
    (bottom_radius_m, height_m, wall_angle_deg).
    """

    force_device_n: Vec3
    robot_target_world_m: Vec3
    stylus_world_m: Vec3
    proxy_world_m: Vec3
    guidance_force_world_n: Vec3
    scaled_confidence: float
    guidance_gain: float
    boundary_set: tuple[float, float, float]
    boundary_rendered: tuple[float, float, float]
    approach_axis_world: Vec3
    # the target the rendered boundary is centred on (it follows small target moves at a
    # bounded speed); None when no boundary is rendered
    target_rendered_world_m: Vec3 | None = None
    # moving average of the rendered force's magnitude (N; the device's continuous rating)
    average_force_n: float = 0.0


class AssistPort(Protocol):
    """The haptic controller as the core sees it (wraps ``AssistController``)."""

    def step(
        self,
        *,
        t_s: float,
        dt_s: float,
        stylus: StylusSample,
        target_world_m: Vec3 | None,
        confidence: float,
    ) -> AssistResult: ...

    def set_params(self, params: TunableParams) -> None: ...

    def reset(self) -> None: ...

    def device_to_world(self, p_device_m: Vec3) -> Vec3: ...

    def note_rendered(self, force_device_n: Vec3) -> None:
        """The force really rendered this tick (zero in the safe state), so the
        controller's force-change limit starts from it."""
        ...

    def assist_target(self, surface_world_m: Vec3, *, camera_world_m: Vec3 | None = None) -> Vec3:
        """The gazed surface point moved by the task's offset (grasping: about the ball's
        radius deeper; cutting: none), along the approach axis or, per the task preset,
        along the view ray from ``camera_world_m`` (the camera position). World, m."""
        ...


@dataclass(frozen=True, slots=True)
class GazeResult:
    """One gaze sample after the target-acquisition path and the intent tracker.

    ``image_px``: the gaze on the camera image (None if lost / off the video pane).
    ``target_world_m``: the current target, the gazed surface point (world m), None
    before the first; ``target_changed``: it changed with this sample (the core moves
    its assist target); ``target_missed``: a fixation long enough to target found no
    valid depth (reported once per fixation).
    """

    image_px: tuple[float, float] | None
    fixating: bool
    fixation_image_px: tuple[float, float] | None
    p_intent: float
    confidence: float
    features: tuple[float, float, float] | None
    tracking_lost: bool
    target_world_m: Vec3 | None = None
    target_changed: bool = False
    target_missed: bool = False


class GazePort(Protocol):
    """The gaze path as the core sees it: fixation filter, target acquisition (depth
    under the fixation from ``camera``) and the intent tracker.

    ``tracking_lost(now_s)`` is SPEC 3's rule (the intent tracker's, one implementation:
    :class:`app.controller.intent.TrackingLoss`) asked at the core's clock, so a tracker
    that stops sending counts as lost too; ``tracking_loss_s`` is its limit."""

    tracking_loss_s: float

    def tracking_lost(self, now_s: float) -> bool: ...

    def push(
        self,
        sample: GazeSample,
        *,
        camera: DepthCamera,
        end_effector_px: tuple[float, float] | None = None,
    ) -> GazeResult: ...

    def reset(self) -> None: ...

    def intent_model_info(self) -> dict:
        """The active intent model (``IntentModel.describe()`` plus ``name``; empty
        values when there is none) and ``gaze_rate_hz``/``gaze_unit``: what the tracker
        is fed."""
        ...

    def set_intent_model(self, model_json: str) -> dict:
        """Make a model file the active model (the window refills from empty) and return
        the new :meth:`intent_model_info`; raise ``ValueError`` (the old model stays) if
        it is invalid or not for this gaze rate and unit."""
        ...


class RecordSink(Protocol):
    """Where the core puts its records. Must never block: implementations buffer and
    hand full batches to a writer outside the real-time path, dropping (and counting)
    when that writer falls behind."""

    def haptic(self, row: tuple) -> None: ...
    def gaze(self, row: tuple) -> None: ...
    def robot(self, row: tuple) -> None: ...
    def scene(self, row: tuple) -> None: ...  # (t_s, qpos list): the simulation's state
    def event(self, t_s: float, kind: str, who: str, detail: str) -> None: ...
    def trial_started(self, t_s: float, trial_number: int, info: dict) -> None: ...
    def trial_closed(
        self,
        t_s: float,
        trial_number: int,
        outcome: str,
        *,
        reason: str | None = None,
        elapsed_s: float | None = None,
    ) -> None: ...  # ``elapsed_s``: the trial's time, paused time left out
    def trial_relabeled(
        self, t_s: float, trial_number: int, outcome: str, *, reason: str | None = None
    ) -> None: ...  # the supervisor's verdict on the closed trial ``trial_number``
    def poll(self, now_s: float) -> None: ...  # called once per tick: flush when due
