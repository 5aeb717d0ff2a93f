"""``Connection``: the connect/close/is_connected part every stand-in device shares."""

from __future__ import annotations

from app.devices.base import DeviceDisconnected


class Connection:
    """``connect()``/``close()`` (idempotent) and ``is_connected``; ``check()`` raises
    :class:`DeviceDisconnected` naming the device when it is not connected."""

    device_name = "device"

    def __init__(self) -> None:
        self._connected = False

    def connect(self) -> None:
        self._connected = True

    def close(self) -> None:
        self._connected = False

    @property
    def is_connected(self) -> bool:
        return self._connected

    def check(self) -> None:
        if not self._connected:
            raise DeviceDisconnected(f"{self.device_name} is not connected")
