"""Adapters from the team's controller and gaze modules to the core's ports
(:class:`~app.runtime.ports.AssistPort`, :class:`~app.runtime.ports.GazePort`).

The real modules (``app.controller.assist``, ``app.controller.intent``, ``app.gaze``) are
imported when a core is built without its ports given (tests pass fakes), so importing
the runtime stays cheap.
"""

from __future__ import annotations

from typing import Any

from app.runtime.api import TunableParams
from app.runtime.ports import AssistPort, GazePort


def make_assist(
    *, controller_config: Any, params: TunableParams, T_world_camera: Any = None
) -> AssistPort:
    """The real assist controller (``app.controller.assist``) wrapped as an AssistPort;
    ``T_world_camera``: the pose of the camera the operator watches (the camera-aligned
    workspace mapping follows it)."""
    from app.runtime.assist_adapter import ControllerAssist

    return ControllerAssist(
        controller_config=controller_config, params=params, T_world_camera=T_world_camera
    )


def make_gaze_pipeline(
    *, gaze_config: Any, intent_model: Any, gaze: Any, camera: Any, intent_settings: Any = None
) -> GazePort:
    """The real fixation filter + intent tracker + targeter wrapped as a GazePort;
    ``intent_settings``: the controller config's ``intent`` section (default: its
    defaults)."""
    from app.runtime.real_adapters import RealGazePipeline

    return RealGazePipeline(
        gaze_config=gaze_config,
        intent_model=intent_model,
        intent_settings=intent_settings,
        gaze=gaze,
        camera=camera,
    )
