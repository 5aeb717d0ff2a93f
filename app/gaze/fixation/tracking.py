"""The SPEC's tracking-loss rule."""

from __future__ import annotations

import math


class TrackingLossMonitor:
    """The SPEC's tracking-loss rule: the eyes count as lost once no valid sample came for
    more than ``max_untracked_s`` (0.75 s); confidence must then be 0 until a valid sample
    returns. Before the first valid sample, tracking is lost."""

    __slots__ = ("max_untracked_s", "_t_valid")

    def __init__(self, *, max_untracked_s: float = 0.75) -> None:
        if not (math.isfinite(max_untracked_s) and max_untracked_s > 0):
            raise ValueError(f"max_untracked_s must be > 0, got {max_untracked_s!r}")
        self.max_untracked_s = max_untracked_s
        self._t_valid = -math.inf

    def update(self, t_s: float, valid: bool) -> bool:
        """Record a sample; return True while tracking counts as lost."""
        if valid:
            self._t_valid = t_s
        return self.lost(t_s)

    def lost(self, t_s: float) -> bool:
        """True if more than ``max_untracked_s`` passed since the last valid sample."""
        return t_s - self._t_valid > self.max_untracked_s

    def reset(self) -> None:
        self._t_valid = -math.inf
