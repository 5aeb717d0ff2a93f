"""A fake of pyspacemouse: ``open(device=..., nonblocking=True)`` returns a device whose
``read()`` gives a ``SpaceMouseState`` (t, x, y, z, roll, pitch, yaw in [-1, 1],
buttons) set by the test; ``open`` returns None when nothing is plugged in, as
pyspacemouse does."""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass
class SpaceMouseState:
    t: float = -1.0
    x: float = 0.0
    y: float = 0.0
    z: float = 0.0
    roll: float = 0.0
    pitch: float = 0.0
    yaw: float = 0.0
    buttons: list = field(default_factory=lambda: [0, 0])


class FakeSpaceMouse:
    def __init__(self, *, plugged_in: bool = True) -> None:
        self.plugged_in = plugged_in
        self.state = SpaceMouseState()
        self.closed = False
        self.reads = 0

    def open(self, device=None, nonblocking=True, **kw):
        if not self.plugged_in:
            return None
        fake = self

        class SpaceMouseDevice:
            def read(self):
                fake.reads += 1
                return fake.state

            def close(self):
                fake.closed = True

        return SpaceMouseDevice()
