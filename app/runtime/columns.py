"""The rows the core hands to its :class:`~app.runtime.ports.RecordSink` (one tuple per
haptic tick, gaze sample and robot command) and their column names, side by side so
the order cannot drift; the recorder names the columns with these.

Plain tuples of floats: the haptic row is built 1000 times a second.
"""

from __future__ import annotations

from app.devices.base import GazeSample, RobotState, StylusSample
from app.runtime.ports import AssistResult, GazeResult

NAN = float("nan")
NAN3 = (NAN, NAN, NAN)

HAPTIC_COLUMNS = (
    "t_s",
    "stylus_x_device_m",
    "stylus_y_device_m",
    "stylus_z_device_m",
    "stylus_x_world_m",
    "stylus_y_world_m",
    "stylus_z_world_m",
    "proxy_x_world_m",
    "proxy_y_world_m",
    "proxy_z_world_m",
    "force_x_device_n",
    "force_y_device_n",
    "force_z_device_n",
    "bottom_radius_m",
    "height_m",
    "wall_angle_deg",
    "guidance_gain",
    "mode",
    "hold",
    "button_close",
)
GAZE_COLUMNS = (
    "t_s",
    "raw_x_px",
    "raw_y_px",
    "valid",
    "image_x_px",
    "image_y_px",
    "fixating",
    "fixation_x_px",
    "fixation_y_px",
    "g1",
    "g2",
    "g3",
    "p_intent",
    "confidence",
    "target_x_world_m",
    "target_y_world_m",
    "target_z_world_m",
)
ROBOT_COLUMNS = (
    "t_s",
    "cmd_x_world_m",
    "cmd_y_world_m",
    "cmd_z_world_m",
    "tool_x_world_m",
    "tool_y_world_m",
    "tool_z_world_m",
    "gripper_cmd_closed",
    "gripper_closed",
    "holding",
)


def haptic_row(
    t_s: float,
    stylus: StylusSample,
    r: AssistResult,
    force_device_n: tuple,
    holding: bool,
    mode: str,
) -> tuple:
    p, sw, px, f, b = (
        stylus.pos_device_m,
        r.stylus_world_m,
        r.proxy_world_m,
        force_device_n,
        r.boundary_rendered,
    )
    return (
        t_s,
        p[0],
        p[1],
        p[2],
        sw[0],
        sw[1],
        sw[2],
        px[0],
        px[1],
        px[2],
        f[0],
        f[1],
        f[2],
        b[0],
        b[1],
        b[2],
        0.0 if holding else r.guidance_gain,
        mode,
        holding,
        stylus.button_close,
    )


def gaze_row(s: GazeSample, r: GazeResult, target_world_m: tuple | None) -> tuple:
    ip = r.image_px or (NAN, NAN)
    fp = r.fixation_image_px or (NAN, NAN)
    ft = r.features or NAN3
    t = target_world_m or NAN3
    return (
        s.t_s,
        s.x_px,
        s.y_px,
        s.valid,
        ip[0],
        ip[1],
        r.fixating,
        fp[0],
        fp[1],
        ft[0],
        ft[1],
        ft[2],
        r.p_intent,
        r.confidence,
        t[0],
        t[1],
        t[2],
    )


def robot_row(
    t_s: float, cmd_pos: tuple, st: RobotState, gripper_cmd: bool, holding: bool
) -> tuple:
    tp = st.tool_pos_world_m
    return (
        t_s,
        cmd_pos[0],
        cmd_pos[1],
        cmd_pos[2],
        tp[0],
        tp[1],
        tp[2],
        gripper_cmd,
        st.gripper_closed,
        holding,
    )
