"""The assist controller as the runtime core's ``AssistPort``, for headless trials.

Used by :mod:`app.sim.trial` only when the runtime's own adapter
(``app.runtime.real_adapters.RealAssist``) cannot be built; it wraps
``app.controller.assist.AssistController`` the same way (device frame in, world frame
out, plain floats). It also records the largest boundary penetration it rendered, which
the tests of the boundary mechanism read.
"""

from __future__ import annotations

from typing import Any

from app.runtime.api import TunableParams
from app.runtime.ports import AssistResult, Vec3


class SimAssistPort:
    """``AssistController`` behind the core's ``AssistPort`` protocol."""

    def __init__(self, *, controller_config: Any = None, params: TunableParams) -> None:
        from app.config.controller import ControllerConfig

        self._cfg = controller_config if controller_config is not None else ControllerConfig()
        self._params = params
        self._ctl = None
        self.max_penetration_m = 0.0
        self.set_params(params)

    def _settings(self, params: TunableParams):
        kw = params.model_dump(exclude={"task", "mode", "intent_adjusted"})
        return self._cfg.assist_settings(params.task, **kw)

    def set_params(self, params: TunableParams) -> None:
        from app.controller.assist import AssistController

        self._params = params
        settings = self._settings(params)
        if self._ctl is None:
            self._ctl = AssistController(settings)
        else:
            self._ctl.update_settings(settings)

    def reset(self) -> None:
        self._ctl.reset()

    def device_to_world(self, p_device_m: Vec3) -> Vec3:
        return self._ctl.settings.workspace.device_to_world(p_device_m)

    def step(self, *, t_s, dt_s, stylus, target_world_m, confidence) -> AssistResult:
        from app.controller.assist import AssistInput

        p = self._params
        out = self._ctl.step(
            AssistInput(
                stylus_pos_device_m=stylus.pos_device_m,
                stylus_vel_device_m_s=stylus.vel_device_m_s,
                target_world_m=target_world_m,
                confidence=float(confidence),
                mode=p.mode,
                intent_adjusted=p.intent_adjusted,
                dt_s=dt_s,
            )
        )
        if out.penetration_m > self.max_penetration_m:
            self.max_penetration_m = out.penetration_m
        bs, br = out.boundary_set, out.boundary_rendered
        return AssistResult(
            force_device_n=out.force_device_n,
            robot_target_world_m=out.robot_target_world_m,
            stylus_world_m=out.stylus_world_m,
            proxy_world_m=out.proxy_world_m,
            guidance_force_world_n=out.guidance_force_world_n,
            scaled_confidence=out.scaled_confidence,
            guidance_gain=out.guidance_gain,
            boundary_set=(bs.bottom_radius_m, bs.height_m, bs.wall_angle_deg),
            boundary_rendered=(br.bottom_radius_m, br.height_m, br.wall_angle_deg),
            approach_axis_world=self._ctl.settings.approach_axis_world,
        )
