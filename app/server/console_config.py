"""Where the console listens and how often it refreshes (:class:`ConsoleConfig`)."""

from __future__ import annotations

from dataclasses import dataclass

from app.server.estop_station import ESTOP_PORT, STATION_FIFO_PRIORITY
from app.server.guard import is_loopback_host, token_problem
from app.server.priority import CONSOLE_NICE, NICE_RANGE
from app.server.viser_gate import MESSAGE_BURST, MESSAGES_PER_S


@dataclass(frozen=True)
class ConsoleConfig:
    """Where the console listens and how often it refreshes.

    ``host`` is 127.0.0.1 by default; any other address needs an explicit ``token``.
    """

    host: str = "127.0.0.1"
    viser_port: int = 8080
    api_port: int = 8000
    token: str | None = None
    operator_token: str | None = None  # the operator screen's (default: random)
    publish_hz: float = 30.0
    poll_hz: float = 250.0
    gaze_scene_hz: float = 60.0  # gaze-only scene batches between frames; 0: with frames
    panel_hz: float = 5.0
    camera_hz: float = 4.0
    camera_render_size_px: tuple[int, int] = (320, 240)
    force_plot_max_n: float = 3.3  # the force plot's top: the haptic device's peak force
    # frames a second (and burst) one browser may send viser (app.server.viser_gate)
    viser_messages_per_s: float = MESSAGES_PER_S
    viser_message_burst: int = MESSAGE_BURST
    # the console process's nice value while it runs (app.server.priority; refused
    # without the permission, and said so in the status); None: left as it is
    nice: int | None = CONSOLE_NICE
    # the e-stop station's port (app.server.estop_station: a process of its own, which
    # no load on the console delays); 0: a free port; None: no station
    estop_port: int | None = ESTOP_PORT
    # its SCHED_FIFO priority, below the core's (runtime.realtime.priority, 50 by
    # default); None: normal priority
    estop_fifo_priority: int | None = STATION_FIFO_PRIORITY

    def __post_init__(self) -> None:
        if not is_loopback_host(self.host) and not self.token:
            raise ValueError(
                f"host {self.host!r} is not a loopback address: binding it requires a "
                "supervisor token (--token)"
            )
        for flag, value in (("--token", self.token), ("--operator-token", self.operator_token)):
            if value is not None and (problem := token_problem(value)):
                raise ValueError(f"{flag} refused: {problem}")
        for name in ("viser_port", "api_port", "estop_port"):
            port = getattr(self, name)
            if port is not None and not (0 <= port <= 65535):
                raise ValueError(f"{name} = {port}: must be in 0..65535")
        if self.estop_port and self.estop_port in (self.viser_port, self.api_port):
            raise ValueError(f"estop_port {self.estop_port} must differ from the other ports")
        p = self.estop_fifo_priority
        if p is not None and not (1 <= p <= 98):
            raise ValueError(f"estop_fifo_priority = {p}: must be in 1..98")
        if self.token and self.operator_token == self.token:
            raise ValueError("the operator token must differ from the supervisor token")
        if self.viser_port == self.api_port and self.viser_port != 0:
            raise ValueError(f"viser_port and api_port must differ (both {self.api_port})")
        if not (1.0 <= self.publish_hz <= 120.0):
            raise ValueError(f"publish_hz = {self.publish_hz}: must be in 1..120")
        if not (self.publish_hz <= self.poll_hz <= 1000.0):
            raise ValueError(f"poll_hz = {self.poll_hz}: must be in publish_hz..1000")
        if self.nice is not None and self.nice not in NICE_RANGE:
            raise ValueError(f"nice = {self.nice}: must be in -20..19")
        if not (self.viser_messages_per_s > 0 and self.viser_message_burst >= 1):
            raise ValueError("viser_messages_per_s and viser_message_burst must be positive")
