"""``app.controller.assist.AssistController`` behind the core's AssistPort.

Settings come from the controller config and the live TunableParams
(``ControllerConfig.assist_settings(task, **params)``), rebuilt on every SetParams and
applied at the tick edge. The task's target offset (gazed surface -> working point, along
the approach axis) is the controller config's, through ``assist_target``.
"""

from __future__ import annotations

from typing import Any

from app.controller.assist import AssistController, AssistInput, AssistSettings, assist_target
from app.devices.base import StylusSample
from app.runtime.api import TunableParams
from app.runtime.ports import AssistResult, Vec3

_NOT_SETTINGS = {"task", "mode", "intent_adjusted"}


def _b3(bp) -> tuple[float, float, float]:
    return (bp.bottom_radius_m, bp.height_m, bp.wall_angle_deg)


class ControllerAssist:
    """The paper's controller as an AssistPort (plain floats on the haptic path)."""

    def __init__(
        self, *, controller_config: Any = None, params: TunableParams, T_world_camera: Any = None
    ) -> None:
        if controller_config is None:
            from app.config.controller import default_controller_config

            controller_config = default_controller_config()
        self._cc = controller_config
        # the camera the operator watches: the camera-aligned workspace mapping follows it
        self._T_world_camera = T_world_camera
        self._ctl: AssistController | None = None
        self._bset_obj = self._brend_obj = None  # see step
        self._bset = self._brend = (0.0, 0.0, 0.0)
        self.set_params(params)

    def set_params(self, params: TunableParams) -> None:
        kw = params.model_dump(exclude=_NOT_SETTINGS)
        settings = self._cc.assist_settings(params.task, T_world_camera=self._T_world_camera, **kw)
        if self._ctl is None:
            self._ctl = AssistController(settings)
        else:
            self._ctl.update_settings(settings)
        self._settings = settings
        self._mode = params.mode
        self._adjusted = params.intent_adjusted
        self._axis = tuple(float(v) for v in settings.approach_axis_world)

    def reset(self) -> None:
        self._ctl.reset()

    @property
    def settings(self) -> AssistSettings:
        """The controller settings in use (rebuilt on every SetParams)."""
        return self._settings

    def device_to_world(self, p_device_m: Vec3) -> Vec3:
        return self._settings.workspace.device_to_world(p_device_m)

    def assist_target(self, surface_world_m: Vec3, *, camera_world_m: Vec3 | None = None) -> Vec3:
        return assist_target(surface_world_m, self._settings, camera_world_m=camera_world_m)

    def step(
        self,
        *,
        t_s: float,
        dt_s: float,
        stylus: StylusSample,
        target_world_m: Vec3 | None,
        confidence: float,
    ) -> AssistResult:
        o = self._ctl.step(
            AssistInput(
                stylus.pos_device_m,
                stylus.vel_device_m_s,
                target_world_m,
                confidence,
                self._mode,
                self._adjusted,
                dt_s,
            )
        )
        # the controller hands back the same BoundaryParams objects while they do not
        # change (most ticks): their tuples are kept with them
        bs, br = o.boundary_set, o.boundary_rendered
        if bs is not self._bset_obj:
            self._bset_obj, self._bset = bs, _b3(bs)
        if br is not self._brend_obj:
            self._brend_obj, self._brend = br, _b3(br)
        return AssistResult(
            force_device_n=o.force_device_n,
            robot_target_world_m=o.robot_target_world_m,
            stylus_world_m=o.stylus_world_m,
            proxy_world_m=o.proxy_world_m,
            guidance_force_world_n=o.guidance_force_world_n,
            scaled_confidence=o.scaled_confidence,
            guidance_gain=o.guidance_gain,
            boundary_set=self._bset,
            boundary_rendered=self._brend,
            approach_axis_world=self._axis,
            target_rendered_world_m=o.target_rendered_world_m,
            average_force_n=o.average_force_n,
        )

    def note_rendered(self, force_device_n: Vec3) -> None:
        """Tell the controller what was really rendered (zero in the safe state), so its
        force-change limit ramps from there."""
        self._ctl.note_rendered(force_device_n)
