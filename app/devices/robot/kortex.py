"""Kinova arms through the Kortex API.

Kinova publishes the Python API as a wheel on its own site/GitHub releases, not on the
package index, so no pip extra can install it. Install it by hand into the same
environment::

    # from https://github.com/Kinovarobotics/kortex (Releases: kortex_api-2.x.y-py3-none-any.whl)
    .venv/bin/pip install ./kortex_api-2.6.0.post3-py3-none-any.whl
    .venv/bin/pip install "protobuf==3.20.*"   # the wheel's generated code needs protobuf 3

then check with ``gazeguide devices check --robot kortex``.

The adapter keeps the tool's orientation as found at connect and moves its position:
``mode: velocity`` servos a Cartesian twist (base frame) toward the commanded position
on a thread of its own at ``servo_rate_hz``; ``mode: position`` sends one reach-pose
action per command. Speeds are capped at the runtime's ``robot_max_speed_m_s`` (or the
adapter's lower ``max_speed_m_s``); the core already limits each command's step.
``hold()`` sends ``Stop``. The session's connection-inactivity timeout makes the arm
stop by itself should this process die.
"""

from __future__ import annotations

import importlib
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from app.devices.base import DeviceDisconnected, DeviceUnavailable, RobotCommand, RobotState
from app.devices.reads import check_age, poll_fresh
from app.devices.robot.config import KortexRobotConfig

INSTALL_HINT = (
    "the Kortex API is not on the package index: download kortex_api-2.x-py3-none-any.whl "
    "from Kinova's kortex GitHub releases, `pip install` it and protobuf 3.20 into this "
    "environment (see app/devices/robot/kortex.py)"
)

SDK_MODULE = "kortex_api"  # the SDK `gazeguide devices list` checks


@dataclass(frozen=True)
class KortexSdk:
    TCPTransport: Any
    RouterClient: Any
    SessionManager: Any
    BaseClient: Any
    BaseCyclicClient: Any
    Base_pb2: Any
    Session_pb2: Any


def import_kortex() -> KortexSdk:
    try:
        m = importlib.import_module
        return KortexSdk(
            TCPTransport=m("kortex_api.TCPTransport").TCPTransport,
            RouterClient=m("kortex_api.RouterClient").RouterClient,
            SessionManager=m("kortex_api.SessionManager").SessionManager,
            BaseClient=m("kortex_api.autogen.client_stubs.BaseClientRpc").BaseClient,
            BaseCyclicClient=m(
                "kortex_api.autogen.client_stubs.BaseCyclicClientRpc"
            ).BaseCyclicClient,
            Base_pb2=m("kortex_api.autogen.messages.Base_pb2"),
            Session_pb2=m("kortex_api.autogen.messages.Session_pb2"),
        )
    except ImportError as exc:
        raise DeviceUnavailable(f"Kinova arm: {INSTALL_HINT} ({exc})") from exc


class KortexArm:
    """:class:`~app.devices.base.RobotArm` for a Kinova arm."""

    def __init__(
        self,
        config: KortexRobotConfig,
        *,
        max_speed_m_s: float,
        sdk: KortexSdk | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.config = config
        self._clock = clock
        self.max_speed_m_s = float(
            min(max_speed_m_s, config.max_speed_m_s) if config.max_speed_m_s else max_speed_m_s
        )
        self._sdk = sdk
        T = np.asarray(config.T_world_base, dtype=float)
        self._T_world_base = T
        self._T_base_world = np.linalg.inv(T)
        self._transport = self._session = self._base = self._cyclic = None
        self._lock = threading.Lock()  # one RPC at a time
        self._target_base: np.ndarray | None = None
        self._gripper: bool | None = None
        self._holding = True
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._error: BaseException | None = None
        self._last_fresh_t: float | None = None

    # ---- lifecycle ----
    def connect(self) -> None:
        if self._base is not None:
            return
        sdk = self._sdk or import_kortex()
        self._sdk = sdk
        cfg = self.config
        transport = sdk.TCPTransport()
        router = sdk.RouterClient(transport, sdk.RouterClient.basicErrorCallback)
        try:
            transport.connect(cfg.ip, cfg.port)
        except Exception as exc:
            raise DeviceDisconnected(
                f"Kinova arm at {cfg.ip}:{cfg.port} did not answer ({exc}); check the "
                "Ethernet link (the arm's default is 192.168.1.10, give this host an "
                "address on 192.168.1.x) and that its web app opens"
            ) from exc
        info = sdk.Session_pb2.CreateSessionInfo()
        info.username, info.password = cfg.username, cfg.password
        info.session_inactivity_timeout = cfg.session_inactivity_timeout_ms
        info.connection_inactivity_timeout = cfg.connection_inactivity_timeout_ms
        session = sdk.SessionManager(router)
        session.CreateSession(info)
        self._transport, self._session = transport, session
        self._base, self._cyclic = sdk.BaseClient(router), sdk.BaseCyclicClient(router)
        fb = self._cyclic.RefreshFeedback().base
        self._theta_deg = (fb.tool_pose_theta_x, fb.tool_pose_theta_y, fb.tool_pose_theta_z)
        self._error = None
        self._holding = True
        if cfg.mode == "velocity":
            self._stop.clear()
            self._thread = threading.Thread(target=self._servo, name="kortex-servo", daemon=True)
            self._thread.start()

    def close(self) -> None:
        if self._base is None:
            return
        self._stop.set()
        t, self._thread = self._thread, None
        if t is not None:
            t.join(timeout=2.0)
        try:
            self.hold()
            self._session.CloseSession()
        finally:
            self._transport.disconnect()
            self._base = self._cyclic = self._session = self._transport = None

    @property
    def is_connected(self) -> bool:
        return self._base is not None and self._error is None

    # ---- RobotArm ----
    def _check(self) -> None:
        if self._base is None:
            raise DeviceDisconnected("Kinova arm not connected")
        if self._error is not None:
            raise DeviceDisconnected(f"Kinova arm failed: {self._error!r}")

    def command(self, cmd: RobotCommand) -> None:
        self._check()
        p = np.array([*cmd.tool_pos_world_m, 1.0], dtype=float)
        if not np.all(np.isfinite(p)):
            self.hold()
            raise ValueError(f"robot command must be finite, got {cmd.tool_pos_world_m!r}")
        target = (self._T_base_world @ p)[:3]
        with self._lock:
            if self.config.gripper and cmd.gripper_closed != self._gripper:
                self._gripper = cmd.gripper_closed
                g = self._sdk.Base_pb2.GripperCommand()
                g.mode = self._sdk.Base_pb2.GRIPPER_POSITION
                finger = g.gripper.finger.add()
                finger.finger_identifier, finger.value = 1, 1.0 if cmd.gripper_closed else 0.0
                self._base.SendGripperCommand(g)
            self._target_base = target
            self._holding = False
            if self.config.mode == "position":
                self._reach(target)

    def hold(self) -> None:
        """Stop where it is (allowed in any state but closed)."""
        base = self._base
        if base is None:
            return
        with self._lock:
            self._target_base = None
            self._holding = True
            base.Stop()

    def read_state(self) -> RobotState:
        self._check()
        with self._lock:
            fb = self._cyclic.RefreshFeedback().base
        t = self._clock()
        p = self._T_world_base @ np.array([fb.tool_pose_x, fb.tool_pose_y, fb.tool_pose_z, 1.0])
        return RobotState(
            t_s=t,
            tool_pos_world_m=(float(p[0]), float(p[1]), float(p[2])),
            gripper_closed=bool(self._gripper),
            holding=self._holding,
        )

    def read_fresh(self, timeout_s: float) -> RobotState:
        s = poll_fresh(self.read_state, lambda x: x.t_s, self._last_fresh_t, timeout_s, "arm")
        self._last_fresh_t = s.t_s
        return s

    def read_latest(self, max_age_s: float) -> RobotState:
        s = self.read_state()  # a feedback round trip is the latest there is
        check_age(s.t_s, self._clock(), max_age_s, "Kinova arm")
        return s

    # ---- motion ----
    def _reach(self, target: np.ndarray) -> None:
        a = self._sdk.Base_pb2.Action()
        pose = a.reach_pose.target_pose
        pose.x, pose.y, pose.z = (float(v) for v in target)
        pose.theta_x, pose.theta_y, pose.theta_z = self._theta_deg
        a.reach_pose.constraint.speed.translation = self.max_speed_m_s
        self._base.ExecuteAction(a)

    def twist_toward(self, target: np.ndarray, tool: np.ndarray) -> np.ndarray:
        """The capped proportional twist (base frame, m/s); zero inside tolerance."""
        err = target - tool
        if float(np.linalg.norm(err)) <= self.config.tolerance_m:
            return np.zeros(3)
        v = self.config.gain_per_s * err
        speed = float(np.linalg.norm(v))
        if speed > self.max_speed_m_s:
            v *= self.max_speed_m_s / speed
        return v

    def _servo(self) -> None:
        period = 1.0 / self.config.servo_rate_hz
        B = self._sdk.Base_pb2
        try:
            while not self._stop.wait(period):
                with self._lock:
                    target = self._target_base
                    if target is None:
                        continue
                    fb = self._cyclic.RefreshFeedback().base
                    tool = np.array([fb.tool_pose_x, fb.tool_pose_y, fb.tool_pose_z])
                    v = self.twist_toward(target, tool)
                    cmd = B.TwistCommand()
                    cmd.reference_frame = B.CARTESIAN_REFERENCE_FRAME_BASE
                    cmd.duration = 0
                    tw = cmd.twist
                    tw.linear_x, tw.linear_y, tw.linear_z = (float(x) for x in v)
                    tw.angular_x = tw.angular_y = tw.angular_z = 0.0
                    self._base.SendTwistCommand(cmd)
        except Exception as exc:
            self._error = exc
            base = self._base
            if base is not None:
                base.Stop()


def build(config: KortexRobotConfig, context: Any = None) -> KortexArm:
    return KortexArm(
        config,
        max_speed_m_s=runtime_max_speed(config, context),
        clock=getattr(context, "clock", time.monotonic),
    )


def runtime_max_speed(config: KortexRobotConfig, context: Any) -> float:
    """The runtime's ``robot_max_speed_m_s`` (the context carries the runtime config);
    without one, the adapter's own ``max_speed_m_s``, which must then be set."""
    runtime = getattr(context, "runtime", None)
    if runtime is not None:
        return float(runtime.robot_max_speed_m_s)
    if config.max_speed_m_s is None:
        raise ValueError(
            "Kinova arm: no runtime config to take the speed limit from; set max_speed_m_s"
        )
    return float(config.max_speed_m_s)
