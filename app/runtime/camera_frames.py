"""The camera's colour image of a snapshot, rendered in the process that asks for it.

The core process never renders (25-30 ms a frame here, against its 1 ms tick): the
console renders from the qpos of the latest snapshot with its own model copy, so the
cost falls on the console's time and never on the haptic loop's. Frames are cached by
the snapshot's time, so several viewers of one snapshot cost one render.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from typing import Any

import numpy as np

from app.runtime.api import Snapshot


class SnapshotFrames:
    """Renders snapshots with ``renderer_factory()`` (an object with ``render(qpos,
    scene_seed=) -> HxWx3 uint8``), built at the first frame asked for. Thread-safe."""

    def __init__(self, renderer_factory: Callable[[], Any]) -> None:
        self._factory = renderer_factory
        self._renderer: Any = None
        self._lock = threading.Lock()
        self._cached: tuple[float, np.ndarray] | None = None

    def frame(self, snap: Snapshot) -> tuple[float, np.ndarray] | None:
        """``(t_s, image)`` of ``snap`` (None when it carries no qpos)."""
        if snap.qpos is None:
            return None
        with self._lock:
            if self._cached is not None and self._cached[0] == snap.t_s:
                return self._cached
            if self._renderer is None:
                self._renderer = self._factory()
            # StartTrial(seed) rebuilds the world with a new layout: the renderer follows
            scene_seed = (snap.extra or {}).get("scene_seed")
            self._cached = (snap.t_s, self._renderer.render(snap.qpos, scene_seed=scene_seed))
            return self._cached
