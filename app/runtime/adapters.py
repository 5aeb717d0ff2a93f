"""Adapters from the team's controller and gaze modules to the core's ports
(:class:`~app.runtime.ports.AssistPort`, :class:`~app.runtime.ports.GazePort`).

The real modules (``app.controller.assist``, ``app.controller.intent``, ``app.gaze``) are
imported lazily, so the runtime imports and its tests run without them; a missing one
gives an error that says what to pass instead.
"""

from __future__ import annotations

from typing import Any

from app.runtime.api import TunableParams
from app.runtime.ports import AssistPort, GazePort


class ComponentMissing(RuntimeError):
    """A real component the core was asked to build is not available."""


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


def make_gaze_pipeline(*, gaze_config: Any, intent_model: Any, gaze: Any, camera: Any) -> GazePort:
    """The real fixation filter + intent tracker + targeter wrapped as a GazePort."""
    from app.runtime.real_adapters import RealGazePipeline

    try:
        return RealGazePipeline(
            gaze_config=gaze_config, intent_model=intent_model, gaze=gaze, camera=camera
        )
    except ImportError as exc:
        raise ComponentMissing(
            f"the gaze pipeline is not available ({exc}); pass gaze_pipeline= to Core "
            "(app.runtime.fakes.FakeGazePipeline for tests)"
        ) from exc
