"""The console's e-stop station (:mod:`app.server.estop_station`): started before the
rest of the console (it listens while viser and the API start), in the status, in the
printed addresses, and its page in each supervisor's panel (:mod:`app.server.estop_page`)."""

from __future__ import annotations

from app.runtime.api import RuntimeHandle
from app.server.console_config import ConsoleConfig
from app.server.estop_page import page_url


class ConsoleStation:
    """Off (``station`` None) without a port (``estop_port`` None) or without a line to
    the core (a replay runtime)."""

    def __init__(self, config: ConsoleConfig, runtime: RuntimeHandle, token: str) -> None:
        self._config = config
        self._runtime = runtime
        self._token = token
        self.station = None  # EStopStation, once started

    def start(self) -> None:
        from app.server.estop_station import EStopStation

        line = self._runtime.station_line()
        if self._config.estop_port is None or line is None:
            return
        self.station = EStopStation(
            line,
            host=self._config.host,
            port=self._config.estop_port,
            token=self._token,
            fifo_priority=self._config.estop_fifo_priority,
        ).start()

    def wait_listening(self) -> None:
        """Until it listens; RuntimeError when it cannot (its port busy)."""
        if self.station is not None:
            self.station.wait_listening()

    def info(self) -> dict:
        """For the status: where, whether it runs, whether real-time (or why it is off)."""
        if self.station is None:
            why = "no port" if self._config.estop_port is None else "no core to stop"
            return {"url": None, "alive": False, "sched_fifo": False, "off": why}
        return self.station.info()

    def page_url(self, host_header: str | None = None) -> str | None:
        """Its page with the token, as a browser that sent ``host_header`` reaches it."""
        if self.station is None or self.station.port <= 0:
            return None
        return page_url(self._config.host, self.station.port, self._token, host_header=host_header)

    def close(self) -> None:
        if self.station is not None:
            self.station.close()
