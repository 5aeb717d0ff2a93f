"""A fake arm that reaches each command at once; records commands and holds (tests)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Literal

from app.config.base import ConfigModel
from app.devices.base import RobotCommand, RobotState
from app.devices.connection import Connection
from app.devices.reads import SyncRobotReads

Vec3 = tuple[float, float, float]


class FakeRobotConfig(ConfigModel):
    type: Literal["fake"] = "fake"
    start_tool_world_m: tuple[float, float, float] = (0.0, 0.0, 0.3)


class FakeRobot(SyncRobotReads, Connection):
    """An arm that reaches each commanded position at once; records commands/holds."""

    device_name = "fake robot arm"

    def __init__(
        self, clock: Callable[[], float], *, start_tool_world_m: Vec3 = (0.0, 0.0, 0.3)
    ) -> None:
        super().__init__()
        self.clock = clock
        self.tool_pos_world_m: Vec3 = tuple(start_tool_world_m)
        self.gripper_closed = False
        self.holding = False
        self.commands: list[RobotCommand] = []
        self.holds = 0

    def command(self, cmd: RobotCommand) -> None:
        self.holding = False
        self.commands.append(cmd)
        self.tool_pos_world_m = tuple(cmd.tool_pos_world_m)
        self.gripper_closed = cmd.gripper_closed

    def hold(self) -> None:
        self.holding = True
        self.holds += 1

    def reads_now(self) -> float:
        return self.clock()

    def read_state(self) -> RobotState:
        return RobotState(
            t_s=self.clock(),
            tool_pos_world_m=self.tool_pos_world_m,
            gripper_closed=self.gripper_closed,
            holding=self.holding,
        )


def build(cfg: FakeRobotConfig, context) -> FakeRobot:
    return FakeRobot(context.clock, start_tool_world_m=cfg.start_tool_world_m)
