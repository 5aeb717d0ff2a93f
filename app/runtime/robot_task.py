"""The core's robot task (~20 Hz): command the proxy position, step- and speed-limited
and kept on the region the rendered boundary allows; hold in the safe state.

Between two robot periods the rendered boundary may keep tightening onto the command
the robot holds; :meth:`RobotTask.keep_held_command_allowed` (called from the haptic
tick) then sends the nearest allowed point at once.
"""

from __future__ import annotations

import functools
import math
from typing import Any

from app.controller.boundary import BoundaryParams, closest_allowed_point
from app.devices.base import RobotArm, RobotCommand, RobotState, StylusSample
from app.runtime.columns import robot_row
from app.runtime.config import RuntimeConfig
from app.runtime.ports import AssistResult, RecordSink


def limit_step(frm: tuple, to: tuple, max_step_m: float) -> tuple[float, float, float]:
    """``to``, or the point ``max_step_m`` from ``frm`` toward it when it is farther."""
    dx, dy, dz = to[0] - frm[0], to[1] - frm[1], to[2] - frm[2]
    dist = math.sqrt(dx * dx + dy * dy + dz * dz)
    if dist <= max_step_m or dist == 0.0:
        return (float(to[0]), float(to[1]), float(to[2]))
    k = max_step_m / dist
    return (frm[0] + dx * k, frm[1] + dy * k, frm[2] + dz * k)


def finite3(p: Any) -> bool:
    """A 3-vector whose components are all finite."""
    if p is None or len(p) != 3:
        return False
    x, y, z = p  # on the haptic path: no generator per call
    return math.isfinite(float(x)) and math.isfinite(float(y)) and math.isfinite(float(z))


@functools.lru_cache(maxsize=64)
def _boundary_params(rendered: tuple[float, float, float]) -> BoundaryParams:
    """The (validated) BoundaryParams of a rendered (S, H, theta): the same set is
    rendered for many ticks, and this is checked on every haptic tick."""
    s_m, h_m, theta_deg = rendered
    return BoundaryParams(bottom_radius_m=s_m, height_m=h_m, wall_angle_deg=theta_deg)


class RobotTask:
    """Owns the robot command state: the last command (the step limiter's start), its
    time and gripper, and the last measured :class:`RobotState`."""

    def __init__(self, robot: RobotArm, cfg: RuntimeConfig, recorder: RecordSink | None) -> None:
        self._robot = robot
        self._cfg = cfg
        self._recorder = recorder
        self._state: RobotState | None = None
        self._last_cmd: tuple[float, float, float] | None = None
        self._last_gripper = False
        self._last_boundary_update_s = -math.inf
        self._last_cmd_t_s: float | None = None
        self.boundary_updates = 0  # extra commands sent because the region moved

    @property
    def limits(self) -> dict[str, float]:
        """The command limits this task applies (world m, m/s; s between extra commands)."""
        c = self._cfg
        return {
            "robot_max_step_m": c.robot_max_step_m,
            "robot_max_speed_m_s": c.robot_max_speed_m_s,
            "robot_boundary_update_min_s": c.robot_boundary_update_min_s,
            "robot_rate_hz": c.robot_rate_hz,
        }

    @property
    def state(self) -> RobotState | None:
        """The last measured robot state (None before the first robot period)."""
        return self._state

    def restart_limiter(self) -> None:
        """Forget the last command: the next one starts from the measured tool (re-arm,
        new scene), so the robot never jumps toward a stale command."""
        self._last_cmd = None

    def step(
        self,
        now_s: float,
        *,
        holding: bool,
        result: AssistResult | None,
        stylus: StylusSample | None,
        mode: str,
    ) -> None:
        robot = self._robot
        st = robot.read_state()
        self._state = st
        if not finite3(st.tool_pos_world_m):
            # The limiter starts from the measured tool: a NaN there would become a NaN
            # command. Hold now (the fault latches; the safe state holds it from then on).
            robot.hold()
            raise ValueError(f"measured tool position not finite {st.tool_pos_world_m!r}")
        if holding or result is None:
            robot.hold()
            # Restart the limiter from where the arm is, so a re-arm never jumps.
            self._last_cmd = tuple(st.tool_pos_world_m)
            self._last_cmd_t_s = now_s
            cmd_pos, gripper = self._last_cmd, st.gripper_closed
        else:
            if self._last_cmd is None:
                self._last_cmd = tuple(st.tool_pos_world_m)
                self._last_cmd_t_s = now_s
            desired = result.robot_target_world_m
            if not finite3(desired):
                raise ValueError(f"controller produced a non-finite robot target {desired!r}")
            dt = now_s - (self._last_cmd_t_s if self._last_cmd_t_s is not None else now_s)
            dt = min(max(dt, 0.0), 2.0 / self._cfg.robot_rate_hz)
            max_step = min(self._cfg.robot_max_step_m, self._cfg.robot_max_speed_m_s * dt)
            # The straight step toward an allowed target may cut through the forbidden
            # region (the allowed region is not convex): move it back onto the region.
            cmd_pos = self.allowed_command(
                limit_step(self._last_cmd, desired, max_step), result, mode
            )
            if not finite3(cmd_pos):  # never command NaN, whatever produced it
                robot.hold()
                raise ValueError(f"robot command not finite {cmd_pos!r}")
            gripper = bool(stylus.button_close) if stylus is not None else False
            robot.command(RobotCommand(tool_pos_world_m=cmd_pos, gripper_closed=gripper))
            self._last_cmd, self._last_cmd_t_s = cmd_pos, now_s
            self._last_gripper = gripper
        if self._recorder is not None:
            self._recorder.robot(robot_row(now_s, cmd_pos, st, gripper, holding))

    @staticmethod
    def allowed_command(p: tuple, result: AssistResult | None, mode: str) -> tuple:
        """``p`` (world, m) moved onto the region the rendered boundary allows; ``p``
        itself when it is allowed or when no boundary is rendered."""
        r = result
        if r is None or mode != "boundary" or r.target_rendered_world_m is None:
            return p
        rendered = r.boundary_rendered
        if rendered[1] <= 0.0:
            return p
        q = closest_allowed_point(
            p, r.target_rendered_world_m, _boundary_params(rendered), r.approach_axis_world
        )
        return p if q == tuple(p) else q

    def keep_held_command_allowed(self, now_s: float, result: AssistResult, mode: str) -> None:
        """The robot holds its last command for a whole robot period (50 ms at 20 Hz)
        while the rendered boundary may keep tightening (rising confidence: S shrinks,
        H and theta grow). When it moves onto the held command, send the nearest allowed
        point at once (at most every ``robot_boundary_update_min_s``), so the robot is
        never commanded into the forbidden region; the region moves at bounded speed, so
        this command moves continuously too."""
        held = self._last_cmd
        if (
            held is None
            or now_s - self._last_boundary_update_s < self._cfg.robot_boundary_update_min_s
        ):
            return
        safe = self.allowed_command(held, result, mode)
        if safe is held:
            return
        self._last_boundary_update_s = now_s
        self._robot.command(RobotCommand(tool_pos_world_m=safe, gripper_closed=self._last_gripper))
        self._last_cmd = safe
        self.boundary_updates += 1
