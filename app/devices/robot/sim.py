"""The simulated arm (SIMULATION): a :class:`~app.devices.base.RobotArm` over the
running simulated world (MuJoCo arm, its IK and servos)."""

from __future__ import annotations

from typing import Literal, Protocol

from app.config.base import ConfigModel
from app.devices.base import RobotCommand, RobotState
from app.devices.connection import Connection
from app.devices.entry import require_sim_world
from app.devices.reads import SyncRobotReads


class SimRobotConfig(ConfigModel):
    """The simulated arm (its controller is ``sim.arm``)."""

    type: Literal["sim"] = "sim"


class ArmWorld(Protocol):
    """What the simulated arm device needs of the world."""

    def command_robot(self, cmd: RobotCommand) -> None: ...
    def hold_robot(self) -> None: ...
    def robot_state(self) -> RobotState: ...


class SimRobot(SyncRobotReads, Connection):
    device_name = "simulated robot arm"

    def __init__(self, world: ArmWorld) -> None:
        super().__init__()
        self.world = world

    def command(self, cmd: RobotCommand) -> None:
        self.check()
        self.world.command_robot(cmd)

    def hold(self) -> None:
        self.world.hold_robot()  # always allowed, even disconnected: it is the safe state

    def reads_now(self) -> float:
        return self.world.t_s  # lockstep: stamped on the world's time

    def read_state(self) -> RobotState:
        self.check()
        return self.world.robot_state()


def build(cfg: SimRobotConfig, context) -> SimRobot:
    return SimRobot(require_sim_world("robot", context))
