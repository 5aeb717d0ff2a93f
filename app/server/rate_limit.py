"""A token bucket: at most ``rate_per_s`` events a second on average, bursts of
``burst``. Shared by the telemetry WebSocket (messages in per connection), the viser
connection gate (frames in per browser, :mod:`app.server.viser_gate`) and the console's
panels (GUI events per browser), so no one client can flood the core's queue or the
server's loop (issue #12). Thread-safe (viser runs GUI callbacks in a pool).
:class:`BucketsByKey` keeps one bucket per client (address, connection) in bounded
memory, for the request guard's write limit and the viser gate's connection cap."""

from __future__ import annotations

import threading
import time


class TokenBucket:
    def __init__(self, rate_per_s: float, burst: int) -> None:
        if rate_per_s <= 0 or burst < 1:
            raise ValueError(f"rate_per_s and burst must be positive: {rate_per_s}, {burst}")
        self.rate_per_s = float(rate_per_s)
        self.burst = float(burst)
        self._tokens = float(burst)
        self._t = time.monotonic()
        self._lock = threading.Lock()
        self.dropped = 0

    def _refill(self) -> float:
        now = time.monotonic()
        self._tokens = min(self.burst, self._tokens + (now - self._t) * self.rate_per_s)
        self._t = now
        return self._tokens

    def wait_s(self) -> float:
        """Seconds until :meth:`take` would succeed (0: now). Takes nothing."""
        with self._lock:
            return max(0.0, (1.0 - self._refill()) / self.rate_per_s)

    def take(self) -> bool:
        """True: the event may go on; False: over the rate, drop it (counted)."""
        with self._lock:
            if self._refill() < 1.0:
                self.dropped += 1
                return False
            self._tokens -= 1.0
            return True


class BucketsByKey:
    """One :class:`TokenBucket` per key, made on first use; at most ``max_keys`` kept
    (the oldest forgotten first), so memory stays bounded whatever the number of
    clients. A forgotten key starts again with a full bucket."""

    def __init__(self, rate_per_s: float, burst: int, *, max_keys: int) -> None:
        if max_keys < 1:
            raise ValueError(f"max_keys must be positive: {max_keys}")
        self._rate = (rate_per_s, burst)
        self._max_keys = max_keys
        self._buckets: dict = {}

    def __len__(self) -> int:
        return len(self._buckets)

    def bucket(self, key) -> TokenBucket:
        found = self._buckets.get(key)
        if found is None:
            if len(self._buckets) >= self._max_keys:
                self._buckets.pop(next(iter(self._buckets)))  # the oldest
            found = self._buckets[key] = TokenBucket(*self._rate)
        return found
