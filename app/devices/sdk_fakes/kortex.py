"""A fake of the Kortex API surface the adapter uses: ``TCPTransport``,
``RouterClient``, ``SessionManager``, ``BaseClient`` (``SendTwistCommand``,
``ExecuteAction``, ``SendGripperCommand``, ``Stop``), ``BaseCyclicClient``
(``RefreshFeedback().base.tool_pose_*``), and ``Base_pb2`` / ``Session_pb2``
message classes with the fields set. The fake arm integrates the twist (m/s, base
frame) between calls and jumps to reach-pose targets; it logs every call."""

from __future__ import annotations

import threading
import time
from types import SimpleNamespace

from app.devices.sdk_fakes.eventlog import EventLog


class _Msg(SimpleNamespace):
    pass


class _Repeated(list):
    def add(self):
        m = _Msg(finger_identifier=0, value=0.0)
        self.append(m)
        return m


def _twist_command():
    return _Msg(
        reference_frame=0,
        duration=0,
        twist=_Msg(linear_x=0.0, linear_y=0.0, linear_z=0.0,
                   angular_x=0.0, angular_y=0.0, angular_z=0.0),
    )  # fmt: skip


def _action():
    pose = _Msg(x=0.0, y=0.0, z=0.0, theta_x=0.0, theta_y=0.0, theta_z=0.0)
    speed = _Msg(translation=0.0, orientation=0.0)
    return _Msg(name="", reach_pose=_Msg(target_pose=pose, constraint=_Msg(speed=speed)))


Base_pb2 = SimpleNamespace(
    TwistCommand=_twist_command,
    Action=_action,
    GripperCommand=lambda: _Msg(mode=0, gripper=_Msg(finger=_Repeated())),
    CARTESIAN_REFERENCE_FRAME_BASE=3,
    GRIPPER_POSITION=3,
)
Session_pb2 = SimpleNamespace(
    CreateSessionInfo=lambda: _Msg(
        username="", password="", session_inactivity_timeout=0, connection_inactivity_timeout=0
    )
)


class FakeKortex:
    """One fake arm. Attributes named as the Kortex modules the adapter imports."""

    def __init__(
        self,
        *,
        tool_pose_m: tuple[float, float, float] = (0.45, 0.0, 0.3),
        refuse_connect: bool = False,
        log_path: str | None = None,
    ) -> None:
        self.tool = list(tool_pose_m)
        self.twist = [0.0, 0.0, 0.0]
        self.gripper = 0.0
        self.connected = False
        self.session_open = False
        self.refuse_connect = refuse_connect
        self.log = EventLog(log_path)
        self._t = time.monotonic()
        self._lock = threading.Lock()
        self.Base_pb2, self.Session_pb2 = Base_pb2, Session_pb2
        self.TCPTransport = self._transport_class()
        self.RouterClient = self._router_class()
        self.SessionManager = self._session_class()
        self.BaseClient = self._base_class()
        self.BaseCyclicClient = self._cyclic_class()

    def _advance(self) -> None:
        now = time.monotonic()
        dt, self._t = now - self._t, now
        for i in range(3):
            self.tool[i] += self.twist[i] * dt

    def _transport_class(self):
        fake = self

        class TCPTransport:
            def connect(self, ip, port):
                if fake.refuse_connect:
                    raise ConnectionRefusedError(f"fake Kortex: nothing at {ip}:{port}")
                fake.connected = True
                fake.log.add("connect", ip, port)

            def disconnect(self):
                fake.connected = False
                fake.log.add("disconnect")

        return TCPTransport

    def _router_class(self):
        class RouterClient:
            @staticmethod
            def basicErrorCallback(exc):
                pass

            def __init__(self, transport, error_callback):
                self.transport = transport

        return RouterClient

    def _session_class(self):
        fake = self

        class SessionManager:
            def __init__(self, router):
                pass

            def CreateSession(self, info):
                fake.session_open = True
                fake.log.add("session", info.connection_inactivity_timeout)

            def CloseSession(self):
                fake.session_open = False
                fake.log.add("session_close")

        return SessionManager

    def _base_class(self):
        fake = self

        class BaseClient:
            def __init__(self, router):
                pass

            def SendTwistCommand(self, cmd):
                with fake._lock:
                    fake._advance()
                    t = cmd.twist
                    fake.twist = [t.linear_x, t.linear_y, t.linear_z]
                fake.log.add("twist", t.linear_x, t.linear_y, t.linear_z)

            def ExecuteAction(self, action):
                p = action.reach_pose.target_pose
                with fake._lock:
                    fake._advance()
                    fake.twist = [0.0, 0.0, 0.0]
                    fake.tool = [p.x, p.y, p.z]
                fake.log.add("reach", p.x, p.y, p.z, action.reach_pose.constraint.speed.translation)

            def SendGripperCommand(self, cmd):
                fake.gripper = cmd.gripper.finger[0].value
                fake.log.add("gripper", fake.gripper)

            def Stop(self):
                with fake._lock:
                    fake._advance()
                    fake.twist = [0.0, 0.0, 0.0]
                fake.log.add("stop")

        return BaseClient

    def _cyclic_class(self):
        fake = self

        class BaseCyclicClient:
            def __init__(self, router):
                pass

            def RefreshFeedback(self):
                with fake._lock:
                    fake._advance()
                    x, y, z = fake.tool
                base = _Msg(
                    tool_pose_x=x, tool_pose_y=y, tool_pose_z=z,
                    tool_pose_theta_x=180.0, tool_pose_theta_y=0.0, tool_pose_theta_z=90.0,
                )  # fmt: skip
                return _Msg(base=base, interconnect=_Msg(gripper_feedback=None))

        return BaseCyclicClient
