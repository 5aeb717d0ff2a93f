"""The shared-memory link between the core and the device process.

Four regions, each with one writer and its own seqlock (``seq`` odd while the writer is
inside; readers copy and retry when it changed), float64 throughout:

- ``force``   (core's haptic loop): ``t_s`` of the command on ``time.monotonic()``,
  the force (device frame, N);
- ``motion``  (core's robot loop): ``t_s``, tool position (world, m), gripper, a
  command counter and a hold counter;
- ``stylus``  (device servo callback): the stylus sample and the force output;
- ``robot``   (device loop): the arm's state and the watchdog counters.
"""

from __future__ import annotations

import contextlib
import math
from multiprocessing import shared_memory

import numpy as np

FORCE_FIELDS = ("t_s", "fx", "fy", "fz")
MOTION_FIELDS = ("t_s", "x", "y", "z", "gripper", "count", "holds")
STYLUS_FIELDS = (
    "t_s", "px", "py", "pz", "vx", "vy", "vz", "button",
    "out_fx", "out_fy", "out_fz", "ticks", "force_trips",
)  # fmt: skip
ROBOT_FIELDS = ("t_s", "x", "y", "z", "gripper", "holding", "robot_trips", "status")

STATUS_STARTING, STATUS_RUNNING, STATUS_FAILED, STATUS_STOPPED = 0.0, 1.0, 2.0, 3.0

_REGIONS = (
    ("force", FORCE_FIELDS),
    ("motion", MOTION_FIELDS),
    ("stylus", STYLUS_FIELDS),
    ("robot", ROBOT_FIELDS),
)


class Region:
    """One seqlocked region: ``arr[0]`` is the sequence, the fields follow."""

    def __init__(self, arr: np.ndarray, fields: tuple[str, ...]) -> None:
        self._arr = arr
        self.fields = fields
        self._index = {n: i + 1 for i, n in enumerate(fields)}

    def write(self, **values: float) -> None:
        a, ix = self._arr, self._index
        a[0] += 1.0
        for name, v in values.items():
            a[ix[name]] = v
        a[0] += 1.0

    def read(self) -> dict[str, float]:
        a = self._arr
        for _ in range(1000):
            s1 = a[0]
            copy = a[1:].copy()
            if s1 == a[0] and int(s1) % 2 == 0:
                return dict(zip(self.fields, copy.tolist(), strict=True))
        raise RuntimeError("device link: writer stuck inside its seqlock")

    def get(self, name: str) -> float:
        return float(self._arr[self._index[name]])


class DeviceLink:
    """The block. ``create()`` in the core (which unlinks it at close), ``attach(name)``
    in the device process."""

    def __init__(self, shm: shared_memory.SharedMemory, *, owner: bool) -> None:
        self._shm = shm
        self._owner = owner
        n = sum(len(f) + 1 for _, f in _REGIONS)
        buf = np.ndarray((n,), dtype=np.float64, buffer=shm.buf)
        o = 0
        for name, fields in _REGIONS:
            setattr(self, name, Region(buf[o : o + len(fields) + 1], fields))
            o += len(fields) + 1
        self._buf = buf

    @classmethod
    def create(cls) -> DeviceLink:
        n = sum(len(f) + 1 for _, f in _REGIONS)
        shm = shared_memory.SharedMemory(create=True, size=8 * n)
        link = cls(shm, owner=True)
        link._buf[:] = 0.0
        link.force.write(t_s=-math.inf)  # no command yet: stale
        link.motion.write(t_s=-math.inf)
        return link

    @classmethod
    def attach(cls, name: str) -> DeviceLink:
        # A process started by multiprocessing shares the core's resource tracker, so
        # this registers nothing new; the core unlinks the block (or, when it was
        # killed, the tracker does once the device process has gone too).
        shm = shared_memory.SharedMemory(name=name)
        return cls(shm, owner=False)

    @property
    def name(self) -> str:
        return self._shm.name

    def close(self) -> None:
        shm, self._shm = self._shm, None
        if shm is None:
            return
        for name, _ in _REGIONS:
            setattr(self, name, None)
        self._buf = None
        with contextlib.suppress(BufferError):
            shm.close()
        if self._owner:
            with contextlib.suppress(FileNotFoundError):
                shm.unlink()
